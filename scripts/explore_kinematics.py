"""How the arm-kinematics view was chosen: inner folds of the TRAINING subjects.

As ``scripts/explore_trajectory.py``: only the odd-numbered (training) subjects of the
usual cross-subject split are read and each is held out in turn. On the others the
stage-2 recognizer of the online pipeline (15^3x3 soft 0.6 body grid + arm grid +
motion-direction grid, PCA 70, RBF SVM C 10, trajectory view 16 steps) is fitted with
and without the kinematics view (:mod:`mhstp_ros.kinematics`), and it classifies the
held-out subject's samples twice:

* ``clips``: the whole clips (what ``mhstp eval offline`` measures);
* ``runs``: each clip cut by the neutral-pose SVM of an online model fitted on the same
  other subjects, with ``stage2_context`` (2) windows before the run and up to two after
  (what a live session decides on; fixed segmentation, see explore_trajectory).

The last lines list the most frequent confusions on the runs without and with the view.
The test subjects (even) are never read.

    python scripts/explore_kinematics.py utd-mhad:      # about 6 min
    python scripts/explore_kinematics.py kard:
"""

from __future__ import annotations

import sys
import time
from collections import Counter

import numpy as np
from _inner_folds import training_subjects
from explore_trajectory import BODY, GRIDS, SEGMENTATION, run_frames

from mhstp_ros.offline import OfflineRecognizer
from mhstp_ros.online import OnlineConfig, OnlineRecognizer

CONTEXT = OnlineConfig().stage2_context


def stage2_model(fit, kinematics: bool) -> OfflineRecognizer:
    """The default online stage 2 (batch) fitted on ``fit``, with or without the view."""
    return OfflineRecognizer(BODY, reducer='pca', n_components=70, classifier='rbf',
                             classifier_params={'C': 10.0}, extra_grids=GRIDS,
                             trajectory_steps=16, trajectory_components=40,
                             kinematics=kinematics).fit(fit)


def main(argv: list[str]) -> int:
    spec = argv[0] if argv else 'utd-mhad:'
    train, held_out = training_subjects(spec)
    t0 = time.perf_counter()
    acc = {(k, w): [] for k in (False, True) for w in ('runs', 'clips')}
    confusions = {False: Counter(), True: Counter()}
    for h in held_out:
        fit = [s for s in train if s.subject != h]
        test = [s for s in train if s.subject == h]
        online = OnlineRecognizer(SEGMENTATION).fit(fit)
        runs = [run_frames(online, s, CONTEXT) for s in test]
        clips = [s.segment().positions for s in test]
        y = np.array([s.label for s in test])
        line = [f'held out {h}:']
        for kin in (False, True):
            model = stage2_model(fit, kin)
            for what, frames in (('runs', runs), ('clips', clips)):
                pred = model.predict_features(model.featurizer_.transform_positions(frames))
                acc[(kin, what)].append(float(np.mean(pred == y)))
                if what == 'runs':
                    confusions[kin].update((a, b) for a, b in zip(y, pred, strict=True)
                                           if a != b)
            line.append(f'{"with" if kin else "without"} runs '
                        f'{100 * acc[(kin, "runs")][-1]:.1f} clips '
                        f'{100 * acc[(kin, "clips")][-1]:.1f}')
        print('  '.join(line) + f'  ({time.perf_counter() - t0:.0f} s)', flush=True)
    for kin in (False, True):
        name = 'with kinematics' if kin else 'without (previous default)'
        print(f'{name:28s} runs {100 * np.mean(acc[(kin, "runs")]):6.2f} %  clips '
              f'{100 * np.mean(acc[(kin, "clips")]):6.2f} %', flush=True)
    for kin in (False, True):
        top = ', '.join(f'{a} -> {b} {n}' for (a, b), n in confusions[kin].most_common(6))
        print(f'top run confusions {"with" if kin else "without"}: {top}')
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
