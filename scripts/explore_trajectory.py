"""How the trajectory view's settings were chosen: inner folds of the TRAINING subjects.

As ``scripts/explore_direction_grid.py``: only the odd-numbered (training) subjects of the
usual cross-subject split are read; each is held out in turn, the offline recognizer of
the online stage 2 (15^3x3 soft 0.6 body grid + arm grid 20^3x5 + motion-direction grid,
PCA 70, RBF SVM C 10) is trained on the others with and without the joint-trajectory view
(:mod:`mhstp_ros.trajectory`) of the given settings, and the mean held-out accuracy is
printed. The test subjects (even) are never read.

    python scripts/explore_trajectory.py utd-mhad:      # about 3 min
    python scripts/explore_trajectory.py kard: none '16 steps, PCA 40 (preset)'
"""

from __future__ import annotations

import sys
import time

import numpy as np

from mhstp_ros.datasets import load_dataset
from mhstp_ros.mhstp import MHSTPConfig, arm_grid, direction_grid
from mhstp_ros.offline import OfflineRecognizer

BODY = MHSTPConfig(cells=15, soft=0.6)
GRIDS = (arm_grid(BODY), direction_grid(BODY))
#: name -> (trajectory_steps, trajectory_components); 0 steps = no trajectory view
VARIANTS = {
    'none': (0, 40),
    '8 steps, PCA 40': (8, 40),
    '24 steps, PCA 40': (24, 40),
    '16 steps, PCA 25': (16, 25),
    '16 steps, PCA 70': (16, 70),
    '16 steps, PCA 40 (preset)': (16, 40),
}


def subject_number(sample) -> int:
    return int(''.join(ch for ch in str(sample.subject) if ch.isdigit()))


def main(argv: list[str]) -> int:
    spec = argv[0] if argv else 'utd-mhad:'
    names = argv[1:] or list(VARIANTS)
    ds = load_dataset(spec)
    train = [s for s in ds.samples if subject_number(s) % 2 == 1]
    held_out = sorted({s.subject for s in train}, key=str)
    print(f'{ds.name}: training subjects {", ".join(held_out)} ({len(train)} samples), '
          'each held out in turn; test subjects not used')
    t0 = time.perf_counter()
    for name in names:
        steps, dim = VARIANTS[name]
        acc = []
        for h in held_out:
            fit = [s for s in train if s.subject != h]
            model = OfflineRecognizer(BODY, reducer='pca', n_components=70, classifier='rbf',
                                      classifier_params={'C': 10.0}, extra_grids=GRIDS,
                                      trajectory_steps=steps,
                                      trajectory_components=dim).fit(fit)
            acc.append(model.score([s for s in train if s.subject == h]))
        print(f'{name:28s} {100 * np.mean(acc):6.2f} %  per held-out subject '
              f'{" ".join(f"{100 * a:.1f}" for a in acc)}  ({time.perf_counter() - t0:.0f} s)',
              flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
