"""CPU cost of the offline featurizer: ``transform_positions`` of training rows.

Usage: ``python scripts/featurize_cost.py [N] [--repeats R]`` (``MHSTP_DATASETS`` as for
the CLI). Fits the ``default`` preset's featurizer (every grid and view) on the first ``N``
KARD clips (default 60), then times ``transform_positions`` of those clips and their
augmented copies (the rows a training split featurises) ``R`` times (default 5) and prints
the best process CPU time. Process CPU, not wall time: other work on the machine inflates
it less.
"""

from __future__ import annotations

import sys
import time

from mhstp_ros.features.augmentation import augment_sequence
from mhstp_ros.features.featurizer import sample_positions
from mhstp_ros.io.datasets import load_dataset
from mhstp_ros.offline.recognizer import OfflineRecognizer


def main(argv: list[str]) -> int:
    args = [a for a in argv if not a.startswith('--')]
    repeats = 5
    if '--repeats' in argv:
        repeats = int(argv[argv.index('--repeats') + 1])
        args.remove(str(repeats))
    n = int(args[0]) if args else 60
    samples = load_dataset('kard:').samples[:n]
    featurizer = OfflineRecognizer.from_config().make_featurizer().fit(samples)
    positions = sample_positions(samples)
    rows = positions + [v for p in positions for v in augment_sequence(p)]
    best = float('inf')
    for _ in range(repeats):
        t0 = time.process_time()
        featurizer.transform_positions(rows)
        best = min(best, time.process_time() - t0)
    print(f'kard: {n} clips, {len(rows)} rows, {featurizer.n_features} columns; '
          f'best of {repeats}: {best:.2f} s CPU, {best * 1e3 / len(rows):.2f} ms per row')
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
