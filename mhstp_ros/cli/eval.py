"""``mhstp eval``: accuracy of the recognizer on a real dataset.

Sub-verbs: ``offline`` (pre-segmented samples, thesis chapter 5 protocols; this module) and
``online`` (continuous streams; registered from :mod:`mhstp_ros.cli.eval_online`).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from mhstp_ros.cli import eval_early, eval_falls, eval_online
from mhstp_ros.cli.common import add_split_by, select_samples, split_note
from mhstp_ros.configuration import add_config_arguments, config_from_args, to_dict
from mhstp_ros.errors import ConfigError
from mhstp_ros.io.datasets import load_dataset
from mhstp_ros.offline.config import PRESET_DESCRIPTIONS, PRESETS, describe


def _took(t0: float, args: argparse.Namespace, results: list) -> str:
    """The closing wall-time line of an evaluation (loading the dataset included).

    Also the CPU time of the split jobs, summed over the splits of every feature group
    (each group's splits counted once), which other work on the machine inflates less.
    """
    jobs = 'automatic' if args.jobs is None else str(args.jobs)
    cpu = {}
    for cells in results:
        for c in cells:
            for name, sec in zip(c.split_names, c.cpu_seconds, strict=False):
                cpu[(c.subset, c.test, name, sec)] = sec
    return (f'took {time.perf_counter() - t0:.1f} s wall time, {sum(cpu.values()):.1f} s CPU '
            f'in the split jobs (--jobs {jobs})')


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``eval`` verb with its ``offline`` (and ``online``) sub-verbs."""
    p = subparsers.add_parser(
        'eval', help='evaluate recognition accuracy on a dataset',
        description='Evaluate the recognizer on a real dataset.')
    sub = p.add_subparsers(dest='eval_mode', metavar='MODE', required=True)
    _register_offline(sub)
    eval_online.register(sub)
    eval_falls.register(sub)
    eval_early.register(sub)


def _register_offline(sub: argparse._SubParsersAction) -> None:
    o = sub.add_parser(
        'offline', help='pre-segmented samples: thesis Tests 1-3, cross-subject, LOSO',
        description='Offline evaluation: each split fits bone lengths, reducers and '
                    'classifiers on its training samples and classifies its test samples. '
                    'Without configuration options it runs the strongest documented '
                    'recognizer (--preset default); --preset thesis reproduces the thesis.',
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    o.add_argument('--dataset', required=True, metavar='SPEC',
                   help='msr3d:PATH, msr3d-all:PATH, utd-mhad:PATH, kard:PATH (empty PATH = '
                        'default folder) or a skeleton-csv folder')
    o.add_argument('--protocol', choices=('thesis', 'cross-subject', 'loso'), default='thesis')
    o.add_argument('--repeats', type=int, default=10, help='repeats of the random protocols')
    o.add_argument('--seed', type=int, default=0, help='seed of the random splits')
    add_split_by(o)
    o.add_argument('--subsets', nargs='+', metavar='NAME',
                   help='only these subsets (MSR: all AS1 AS2 AS3)')
    o.add_argument('--tests', nargs='+', metavar='NAME',
                   help="only these tests, e.g. 'Test 1' 'Test 3'")
    o.add_argument('--labels-only', nargs='+', metavar='LABEL',
                   help='evaluate only the samples of these actions (e.g. a smaller slice '
                        'of a dataset)')
    o.add_argument('--exclude-labels', nargs='+', metavar='LABEL', default=[],
                   help='drop the samples of these actions before evaluating (e.g. the '
                        "thesis' MSR set without bend and pick_up_and_throw)")
    o.add_argument('--sweep', nargs='+', metavar='KEY=V1,V2',
                   help='sweep mode: the cartesian product of configuration keys, e.g. '
                        'grid.cells=10,20 grid.segments=1,3 reduction.n_components=20,40,80; '
                        'prints a thesis Figure 44-style table (features computed once per '
                        'grid setting)')
    o.add_argument('--jobs', type=int, default=None, metavar='N',
                   help='worker processes running the splits (results are the same as '
                        'with 1); default: the cores the current load leaves free')
    o.add_argument('--json', metavar='OUT', help='write the results as JSON')
    o.add_argument('--plots', metavar='DIR', help='write confusion-matrix PNGs here')
    o.add_argument('--quiet', action='store_true', help='no progress bar')
    add_config_arguments(o, PRESETS, descriptions=PRESET_DESCRIPTIONS,
                         example='grid.cells=20')
    o.set_defaults(func=run_offline)


def _samples_note(dataset) -> dict:
    excluded = getattr(dataset, 'excluded', None)
    note = {'dataset': dataset.name, 'n_samples': len(dataset.samples),
            'n_labels': len(dataset.labels), 'n_subjects': len(dataset.subjects)}
    if excluded:
        note['excluded'] = [str(e) for e in excluded][:100]
    return note


def run_offline(args: argparse.Namespace) -> int:
    """Run an offline protocol (or a sweep) and print the table."""
    from mhstp_ros.evaluation import offline as ev
    from mhstp_ros.evaluation.plots import save_confusion_plots
    from mhstp_ros.evaluation.split_runs import check_jobs

    if args.repeats < 1:
        raise ConfigError(f'--repeats must be >= 1, got {args.repeats}')
    preset, cfg = config_from_args(args, PRESETS)
    sweep = ev.parse_sweep(args.sweep) if args.sweep else None
    runs = ev.sweep_configs(cfg, sweep) if sweep else [(cfg, '', '')]
    t0 = time.perf_counter()
    dataset = load_dataset(args.dataset, progress=not args.quiet)
    dataset.samples = select_samples(dataset.samples, 'label', args.labels_only,
                                     option='--labels-only')
    dataset.samples = select_samples(dataset.samples, 'label', args.exclude_labels,
                                     option='--exclude-labels', exclude=True)
    params = {
        'dataset': args.dataset, 'protocol': args.protocol, 'repeats': args.repeats,
        'seed': args.seed, 'split_by': args.split_by, 'subsets': args.subsets,
        'tests': args.tests, 'labels_only': args.labels_only,
        'exclude_labels': args.exclude_labels,
        'command': ' '.join(sys.argv), 'preset': preset, 'config': to_dict(cfg),
    }
    results = ev.evaluate(dataset, args.protocol, [c for c, _, _ in runs],
                          repeats=args.repeats, seed=args.seed, subsets=args.subsets,
                          tests=args.tests, progress=not args.quiet, split_by=args.split_by,
                          jobs=check_jobs(args.jobs))
    print(f'{dataset.name}: {len(dataset.samples)} samples, {len(dataset.labels)} actions, '
          f'{len(dataset.subjects)} subjects; protocol {args.protocol}; preset {preset}: '
          f'{describe(cfg)}; repeats {args.repeats}, seed {args.seed}{split_note(args)}'
          + (f'; sweep {" ".join(args.sweep)}' if sweep else ''))
    if sweep:
        print(ev.format_sweep(results, [(r, c) for _, r, c in runs]))
        print(_took(t0, args, results))
        if args.json:
            doc = {'protocol': args.protocol, 'sweep': sweep, 'params': params, 'runs': [
                {'features': r, 'model': c, 'config': to_dict(rc),
                 'results': ev.results_json(cells, args.protocol, {})['results']}
                for (rc, r, c), cells in zip(runs, results, strict=True)]}
            _write_json(args.json, doc)
        return 0
    (cells,) = results
    print(ev.format_table(cells, args.protocol))
    print(_took(t0, args, results))
    if args.plots:
        paths = save_confusion_plots(cells, args.plots)
        print(f'wrote {len(paths)} confusion matrices to {args.plots}')
    if args.json:
        _write_json(args.json, ev.results_json(cells, args.protocol, params,
                                               _samples_note(dataset)))
    return 0


def _write_json(path: str, doc: dict) -> None:
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(doc, indent=2) + '\n')
    print(f'wrote {out}')
