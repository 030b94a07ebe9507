"""Where the online model's training time goes: cProfile of ``OnlineRecognizer().fit``.

Trains the default online model on the training half the demo uses (``--split half``: the
cross-subject training subjects) or on the development split's training subjects
(``--split dev``) under cProfile and prints the phase times the model records (when the
code has them) and the cumulative time of the package functions that take the most.

    OPENBLAS_NUM_THREADS=1 .venv/bin/python scripts/profile_training.py --dataset kard:
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import time

from mhstp_ros.core.skeleton import natural_key
from mhstp_ros.evaluation.splits import alternating_subject_split, development_split
from mhstp_ros.io.datasets import load_dataset
from mhstp_ros.online.recognizer import OnlineRecognizer


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--dataset', default='kard:', metavar='SPEC')
    p.add_argument('--split', choices=('half', 'dev'), default='half')
    p.add_argument('--top', type=int, default=25, help='package functions listed')
    args = p.parse_args()
    ds = load_dataset(args.dataset)
    split = alternating_subject_split(ds.samples)[0] if args.split == 'half' \
        else development_split(ds)
    train = [ds.samples[i] for i in split.train]
    print(f'{ds.name}: {args.split} training subjects '
          f'{sorted({s.subject for s in train}, key=natural_key)}, {len(train)} samples')
    prof = cProfile.Profile()
    t0 = time.perf_counter()
    prof.enable()
    rec = OnlineRecognizer().fit(train)
    prof.disable()
    print(f'fit under cProfile: {time.perf_counter() - t0:.1f} s')
    phases = rec.train_info_.get('phase_seconds')
    if phases:
        print('phases: ' + ', '.join(f'{k} {v:.1f} s' for k, v in phases.items()))
    seg = rec.segmenter_
    print(f'chosen n_edge/confirm/min_run {seg.n_edge_}/{seg.confirm_windows_}/'
          f'{seg.min_run_windows_}, routing threshold {rec.classifier_.relative_threshold_}')
    out = io.StringIO()
    stats = pstats.Stats(prof, stream=out)
    stats.sort_stats('cumulative').print_stats('mhstp_ros', args.top)
    text = out.getvalue()
    print(text[text.index('   ncalls'):].replace(str(_root()) + '/', ''))


def _root():
    from pathlib import Path

    import mhstp_ros
    return Path(mhstp_ros.__file__).resolve().parent.parent


if __name__ == '__main__':
    main()
