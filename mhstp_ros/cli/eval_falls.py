"""``mhstp eval falls``: the fall rule's false alarms on real clips and SYNTHETIC falls.

Registered by :mod:`mhstp_ros.cli.eval` (``register(eval_subparsers)``).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from mhstp_ros.io.datasets import load_dataset
from mhstp_ros.io.paths import datasets_root


def register(eval_subparsers: argparse._SubParsersAction) -> None:
    """Add the ``falls`` sub-verb of ``mhstp eval``."""
    p = eval_subparsers.add_parser(
        'falls', help='fall rule: false alarms on real clips, detection of synthetic falls',
        description='Run the fall rule (no training) over every clip of real datasets (none '
                    'is a fall: any alert is a false alarm, counted per class) and over '
                    'SYNTHETIC falls of several kinds (detection and latency from reaching '
                    'the floor to the alert).',
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument('--dataset', nargs='*', metavar='SPEC',
                   help='real datasets whose recordings are replayed (default: KARD, '
                        'UTD-MHAD, MSR Action3D and the MSRC-12 skeleton-csv streams)')
    p.add_argument('--seeds', type=int, default=10,
                   help='synthetic people per fall kind')
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Print the false alarms per dataset and class, then the synthetic detections."""
    from mhstp_ros.evaluation.falls import false_alarms, synthetic_falls

    t0 = time.perf_counter()
    specs = args.dataset or ['kard:', 'utd-mhad:', 'msr3d:', str(datasets_root() / 'MSRC-12')]
    print('fall rule (mhstp_ros.online.falls, default thresholds: no training data)')
    for spec in specs:
        ds = load_dataset(spec)
        rows = false_alarms(ds.samples)
        clips = sum(r.clips for r in rows.values())
        alarms = sum(r.n_alarms for r in rows.values())
        judged = clips - sum(r.not_judged for r in rows.values())
        print(f'\n{ds.name}: {clips} real recordings ({judged} judged), {alarms} false alarms')
        for r in rows.values():
            if r.n_alarms or r.not_judged:
                kinds = ', '.join(f'{k} {n}' for k, n in sorted(r.alarms.items()))
                print(f'  {r.label:28s} {r.n_alarms:3d} of {r.clips} recordings'
                      + (f' ({kinds}; e.g. {"; ".join(r.examples)})' if r.n_alarms else '')
                      + (f', {r.not_judged} not judged' if r.not_judged else ''))
        quiet = [r.label for r in rows.values() if not r.n_alarms]
        print(f'  no alarm: {", ".join(quiet) if quiet else "-"}')
    print(f'\nSYNTHETIC falls ({args.seeds} people per kind; latency from reaching the floor '
          'to the alert)')
    for res in synthetic_falls(args.seeds):
        lat = np.asarray(res.latencies)
        kinds = sorted({e.kind for e in res.events})
        summary = (f'latency median {np.median(lat):.2f} s, max {lat.max():.2f} s'
                   if lat.size else 'no detection')
        print(f'  {res.kind:10s} detected {res.detected}/{res.scenes}  {summary}  '
              f'(alerts: {", ".join(kinds) or "-"}, {len(res.events)} in all)')
    print(f'\nwall time {time.perf_counter() - t0:.1f} s')
    return 0
