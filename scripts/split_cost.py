"""Cost of one leave-one-subject-out split of ``mhstp eval offline``, calibrated or not.

Usage: ``python scripts/split_cost.py [SPLIT] [--no-augmentation]`` (``MHSTP_DATASETS`` as
for the CLI). On the KARD slice of docs/results.md (the first seven actions in sorted
order: 210 clips, 10 subjects), fits the ``default`` preset on split ``SPLIT`` (default 0:
subject 1 held out) twice, one after the other:

* ``calibrated``: the fits a saved model gets (the SVMs' 3-fold held-out fits and the
  frame view's held-out matching, for the softmax temperatures), which is what every
  evaluation split ran before evaluations fitted without them;
* ``evaluation``: :func:`mhstp_ros.evaluation.split_runs.run_split`, what an evaluation
  split runs now.

Prints the wall and process CPU seconds of each and whether their predictions are equal.
"""

from __future__ import annotations

import sys
import time
from dataclasses import replace

import numpy as np

from mhstp_ros.evaluation.split_runs import run_split
from mhstp_ros.evaluation.splits import leave_one_subject_out
from mhstp_ros.io.datasets import load_dataset
from mhstp_ros.offline.config import AugmentationConfig, OfflineConfig
from mhstp_ros.offline.recognizer import OfflineRecognizer

#: The slice: the first seven KARD actions in sorted order.
LABELS = ('bend', 'catch_cap', 'draw_tick', 'draw_x', 'drink', 'forward_kick', 'hand_clap')


def main(argv: list[str]) -> int:
    args = [a for a in argv if not a.startswith('--')]
    cfg = OfflineConfig()
    if '--no-augmentation' in argv:
        cfg = replace(cfg, augmentation=AugmentationConfig(enabled=False))
    samples = [s for s in load_dataset('kard:').samples if s.label in LABELS]
    split = leave_one_subject_out(samples)[int(args[0]) if args else 0]
    train = [samples[i] for i in split.train]
    test = [samples[i] for i in split.test]

    def calibrated() -> np.ndarray:
        feat = OfflineRecognizer.from_config(cfg).make_featurizer().fit(train)
        x_te = feat.transform(test)
        x_tr, src = feat.transform_train(train)
        model = OfflineRecognizer.from_config(cfg)
        model.featurizer_ = feat
        model.fit_features(x_tr, np.array([s.label for s in train])[src], groups=src)
        return model.predict_features(x_te)

    def evaluation() -> np.ndarray:
        return run_split([cfg], samples, split)[0].pred

    print(f'kard slice: {len(samples)} clips, split {split.name}: {len(train)} train, '
          f'{len(test)} test; augmentation {cfg.augmentation.enabled}')
    preds = []
    for name, fit in (('calibrated', calibrated), ('evaluation', evaluation)):
        c0, t0 = time.process_time(), time.perf_counter()
        preds.append(fit())
        print(f'{name}: {time.perf_counter() - t0:.1f} s wall, '
              f'{time.process_time() - c0:.1f} s CPU', flush=True)
    print(f'same predictions: {bool(np.array_equal(preds[0], preds[1]))}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main(sys.argv[1:]))
