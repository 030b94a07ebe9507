"""``mhstp eval early``: early warning of danger actions against the end-of-action alert.

Registered by :mod:`mhstp_ros.cli.eval` (``register(eval_subparsers)``).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from mhstp_ros.cli.online_config import add_online_config_arguments, online_config
from mhstp_ros.errors import ConfigError
from mhstp_ros.io.datasets import load_dataset
from mhstp_ros.online.streams import parse_gap


def register(eval_subparsers: argparse._SubParsersAction) -> None:
    """Add the ``early`` sub-verb of ``mhstp eval``."""
    p = eval_subparsers.add_parser(
        'early', help='early warning of danger actions: latency gain and false suspected '
                      'alerts, setting chosen on training subjects',
        description='Train on the development-train subjects, replay the development-test '
                    "subjects' streams and choose the early-warning setting there (training "
                    'subjects only); then train on the cross-subject training subjects and '
                    "report, on the test subjects' streams, the time from each danger "
                    "action's start to its first alert (suspected or end-of-action) against "
                    'the end-of-action alert alone, false suspected alerts per hour and '
                    'withdrawals.',
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument('--dataset', required=True, metavar='SPEC',
                   help='utd-mhad:PATH, kard:PATH, ... (empty PATH = default folder)')
    p.add_argument('--danger', required=True, nargs='+', metavar='LABEL',
                   help='the danger classes (model class names)')
    p.add_argument('--gap-s', type=parse_gap, default=1.0, metavar='S|LO:HI',
                   help='neutral gap between concatenated test samples')
    p.add_argument('--sweep', action='store_true',
                   help='also print every candidate on the test subjects (information only: '
                        'the setting is chosen on the development subjects)')
    add_online_config_arguments(p)
    p.set_defaults(func=run)


def _replays(cfg, samples, dataset, idx, gap_s, seed):
    from mhstp_ros.core.skeleton import Dataset
    from mhstp_ros.evaluation.early_warning import replay_stream
    from mhstp_ros.evaluation.stream_detection import build_test_streams
    from mhstp_ros.online.recognizer import OnlineRecognizer

    t0 = time.perf_counter()
    rec = OnlineRecognizer(cfg).fit([samples[i] for i in idx[0]])
    fit_s = time.perf_counter() - t0
    sub = Dataset(dataset.name, samples, dataset.recordings, dataset.nominal_fps)
    streams = build_test_streams(sub, idx[1], gap_s=gap_s, seed=seed)
    reps = [replay_stream(rec, s) for s in streams]
    return rec, reps, fit_s


def run(args: argparse.Namespace) -> int:
    """Choose the setting on the development split, then report on the test subjects."""
    from mhstp_ros.evaluation.early_warning import (
        SWEEP_HEADER,
        candidates,
        choose,
        format_outcome,
        outcome,
    )
    from mhstp_ros.evaluation.splits import alternating_subject_split, development_split

    preset, cfg = online_config(args)
    seed = args.seed if args.seed is not None else cfg.random_state
    t0 = time.perf_counter()
    ds = load_dataset(args.dataset)
    unknown = sorted(set(args.danger) - set(ds.labels))
    if unknown:
        raise ConfigError(f'--danger {unknown} are not classes of {ds.name} '
                          f'({", ".join(sorted(ds.labels))})')
    samples = ds.samples
    dev = development_split(ds)
    (cross,) = alternating_subject_split(samples)
    subj = lambda idx: ' '.join(sorted({samples[i].subject for i in idx},  # noqa: E731
                                       key=lambda s: (len(s), s)))
    print(f'{ds.name}: danger classes {" ".join(args.danger)}; preset {preset}; '
          f'gap {args.gap_s} s; seed {seed}')
    rec, dev_reps, fit_s = _replays(cfg, samples, ds, (dev.train, dev.test), args.gap_s, seed)
    min_run = rec.segmenter_.min_run_windows_
    print(f'development split: trained on subjects {subj(dev.train)} ({fit_s:.0f} s), '
          f'streams of subjects {subj(dev.test)}: '
          f'{sum(r.seconds for r in dev_reps) / 60:.1f} min; min_run_windows {min_run}')
    dev_out = [outcome(dev_reps, s, args.danger, min_run) for s in candidates(min_run)]
    best = choose(dev_out)
    print(SWEEP_HEADER)
    for o in dev_out:
        print(format_outcome(o) + ('  <- chosen' if o is best else ''))
    rec, reps, fit_s = _replays(cfg, samples, ds, (cross.train, cross.test), args.gap_s, seed)
    min_run = rec.segmenter_.min_run_windows_
    hours = sum(r.seconds for r in reps) / 3600
    print(f'\ntest: trained on subjects {subj(cross.train)} ({fit_s:.0f} s), streams of '
          f'subjects {subj(cross.test)}: {hours * 60:.1f} min; min_run_windows {min_run}')
    print(SWEEP_HEADER)
    res = outcome(reps, best.settings, args.danger, min_run)
    print(format_outcome(res) + '  (setting chosen on the development split)')
    if args.sweep:
        print('every candidate on the test subjects (information only, not used to choose):')
        for s in candidates(min_run):
            print(format_outcome(outcome(reps, s, args.danger, min_run)))
    fd, ld = np.asarray(res.final_delay), np.asarray(res.first_delay)
    if fd.size:
        print(f'danger instances alerted at the end of the action: {res.final_hits} of '
              f'{res.n_instances}; from action start to the end-of-action alert p50 '
              f'{np.median(fd):.2f} s, p95 {np.percentile(fd, 95):.2f} s; to the first alert '
              f'(suspected or end-of-action) p50 {np.median(ld):.2f} s, p95 '
              f'{np.percentile(ld, 95):.2f} s')
    print(f'suspected with the right label: {res.early_hits} of {res.n_instances}; gain over '
          f'the end-of-action alert p50 '
          f'{np.median(res.gains) if res.gains else float("nan"):.2f} s; '
          f'false suspected alerts {res.false_suspected} '
          f'({res.per_hour(res.false_suspected):.1f} per hour; end-of-action false alerts '
          f'{res.false_final}, {res.per_hour(res.false_final):.1f} per hour); withdrawn: '
          f'{res.withdrawn_false} wrong suspicions, {res.withdrawn_true} right ones')
    for scorer in sorted({k for r in reps for k in r.check_ms}):
        ms = np.concatenate([r.check_ms[scorer] for r in reps])
        print(f'cost of one check ({scorer}): p50 {np.median(ms):.2f} ms, '
              f'p95 {np.percentile(ms, 95):.2f} ms')
    print(f'took {time.perf_counter() - t0:.1f} s wall time')
    return 0
