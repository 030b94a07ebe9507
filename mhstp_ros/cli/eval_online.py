"""``mhstp eval online``: thesis 6.3 breakdown and continuous-stream detection.

Registered by :mod:`mhstp_ros.cli.eval` (``register(eval_subparsers)``).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections import Counter
from pathlib import Path

from mhstp_ros.cli.common import add_split_by, select_samples, split_note
from mhstp_ros.cli.online_config import add_online_config_arguments, online_config
from mhstp_ros.configuration import to_dict
from mhstp_ros.core.skeleton import Dataset
from mhstp_ros.errors import ConfigError
from mhstp_ros.io.datasets import load_dataset
from mhstp_ros.online.config import MODES
from mhstp_ros.online.streams import parse_gap


def register(eval_subparsers: argparse._SubParsersAction) -> None:
    """Add the ``online`` sub-verb of ``mhstp eval``."""
    p = eval_subparsers.add_parser(
        'online', help='online recognition: thesis Tables 9-17 breakdown and stream detection',
        description='Train the whole online model per split on the training samples; decide '
                    'every test sample frame by frame (thesis 6.3 breakdown), then detect '
                    'actions in continuous streams of the test subjects (precision, recall, '
                    'F1, latency).',
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument('--dataset', required=True, metavar='SPEC',
                   help='msr3d:PATH, utd-mhad:PATH, kard:PATH (empty PATH = default folder) '
                        'or a skeleton-csv folder')
    p.add_argument('--protocol', choices=('thesis', 'cross-subject', 'loso'),
                   default='cross-subject')
    p.add_argument('--repeats', type=int, default=1,
                   help='seeded repeats (random splits for thesis, model seeds otherwise)')
    add_split_by(p)
    p.add_argument('--no-segmented', action='store_true', help='skip the segmented breakdown')
    p.add_argument('--no-stream', action='store_true', help='skip the stream evaluation')
    p.add_argument('--neutral-report', nargs='*', metavar='ACTION',
                   help='also report the neutral SVM per label method (auto, motion, and '
                        'ground-truth for skeleton-csv streams) on the first split: segment '
                        'agreement and thesis Figures 45-48 profiles, for these actions')
    p.add_argument('--novel-classes', type=int, default=0, metavar='K',
                   help='novelty evaluation: leave K random actions out of every training '
                        'split and report how well novelty rejection finds them (AUROC of '
                        'the familiarity; rejected novel / known samples at quantiles 0.01 '
                        '0.05 0.1 0.2); 0 = off')
    p.add_argument('--gap-s', type=parse_gap, default=1.0, metavar='S|LO:HI',
                   help='neutral gap between concatenated test samples: seconds (0: none), '
                        'or a range drawn per gap, e.g. 0:2')
    p.add_argument('--labels-only', nargs='+', metavar='LABEL',
                   help='evaluate only these action labels')
    p.add_argument('--reliability-png', metavar='OUT.png',
                   help='write the reliability diagram of the segmented decisions (stage 1, '
                        'stage 2, published; before and after confidence calibration)')
    p.add_argument('--json', metavar='OUT', help='write the results as JSON')
    p.add_argument('--timeline', metavar='PNG',
                   help='draw the first test stream (its first 60 s): true actions or action '
                        'points against the decisions, coloured per label')
    p.add_argument('--quiet', action='store_true', help='no per-split progress lines')
    p.add_argument('--mode', choices=MODES, default=None,
                   help='the thesis system evaluated (same as --set mode=M): 1 global '
                        'graph as counted; 2 smoothed + per-action EM; 3a 1 + stage 2 for '
                        'unknown runs; 3b 3a + stage 2 for low confidence; default: the '
                        "preset's (3b)")
    add_online_config_arguments(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the online evaluation and print the tables."""
    from mhstp_ros.cli.training_progress import training_progress
    from mhstp_ros.evaluation import online as ev
    from mhstp_ros.evaluation.calibration import (
        ConfidenceRecords,
        calibration_summary,
        format_calibration,
        render_reliability,
    )

    if args.repeats < 1:
        raise ConfigError(f'--repeats must be >= 1, got {args.repeats}')
    if args.reliability_png and args.no_segmented:
        raise ConfigError('--reliability-png needs the segmented evaluation (drop '
                          '--no-segmented)')
    preset, cfg = online_config(args, () if args.mode is None else (f'mode={args.mode}',))
    seed = args.seed if args.seed is not None else getattr(cfg, 'random_state', 0)
    t0 = time.perf_counter()
    dataset = load_dataset(args.dataset)
    if args.labels_only:
        dataset = Dataset(dataset.name, select_samples(dataset.samples, 'label', args.labels_only,
                                                       option='--labels-only'),
                          dataset.recordings, dataset.nominal_fps)
    progress = None if args.quiet else (lambda msg: print('  ' + msg, flush=True))
    fit_progress = training_progress(quiet=args.quiet, prefix='training: ')
    print(f'{dataset.name}: {len(dataset.samples)} samples, {len(dataset.labels)} actions, '
          f'{len(dataset.subjects)} subjects; protocol {args.protocol}; preset {preset}; '
          f'mode {cfg.mode}; decoder {cfg.graph.decoder}; labels {cfg.segmentation.labels}; '
          f'{cfg.graph.n_poses} poses, graph dim {cfg.graph.dim}; grid {cfg.windows.cells}^3; '
          'repeats '
          f'{args.repeats}, seed {seed}'
          f'{split_note(args)}',
          flush=True)
    seg, streams, neutral, novelty = [], [], [], []
    models: dict = {}          # each split's model, shared by the segmented and stream parts
    if args.neutral_report is not None:
        methods = ['auto', 'motion']
        if all(s.start_s is not None for s in dataset.samples):
            methods.append('ground-truth')
        neutral = ev.neutral_report(dataset, args.protocol, cfg, methods=methods,
                                    seed=seed)
        print('neutral-pose SVM (first split; test windows):')
        print(ev.format_neutral(neutral, args.neutral_report or None))
    if not args.no_segmented:
        seg = ev.evaluate_segmented(dataset, args.protocol, cfg, repeats=args.repeats,
                                    seed=seed, progress=progress,
                                    split_by=args.split_by, fit_progress=fit_progress,
                                    models=models)
        print('segmented samples (thesis Tables 9-17 layout; % of samples, stage-2 miscls '
              '% of stage-2 decisions):')
        print(ev.format_segmented(seg, args.protocol))
        for r in seg:
            fit_s = sum(r.train_seconds) / len(r.train_seconds)
            dec_ms = 1e3 * sum(r.decide_seconds) / len(r.decide_seconds)
            print(f'  {r.subset} {r.test}: training {fit_s:.1f} s per split, {dec_ms:.1f} ms '
                  'per test sample (windows + decision)')
            if cfg.mode == '3b':
                how = 'chosen on inner training folds' if cfg.routing.method == 'calibrated' \
                    else 'fixed'
                got = Counter('inf (every run to stage 2)' if t == float('inf') else f'{t:g}'
                              for t in r.thresholds)
                print(f'  3b relative threshold ({how}): '
                      + ', '.join(f'{k} in {n} split(s)' for k, n in got.items()))
            got = Counter(r.segmentation)
            print('  segmentation n_edge/confirm_windows/min_run_windows (fixed values, or '
                  'chosen on inner-fold streams): '
                  + ', '.join(f'{k} in {n} split(s)' for k, n in sorted(got.items())))
            for k, n in Counter(r.confidence_maps).items():
                print(f'  confidence maps (identity = training-fit temperature kept): {k} in {n} '
                      'split(s)')
        records = ConfidenceRecords()
        for r in seg:
            records.extend(r.confidences)
        print(format_calibration(calibration_summary(records)))
        if args.reliability_png:
            out = render_reliability(records, args.reliability_png,
                                     f'{dataset.name}, {args.protocol}: held-out test samples')
            print(f'wrote {out}')
    if not args.no_stream:
        streams = ev.evaluate_streams(dataset, args.protocol, cfg, repeats=args.repeats,
                                      seed=seed, gap_s=args.gap_s,
                                      progress=progress, fit_progress=fit_progress,
                                      models=models)
        gap = (f'{args.gap_s[0]:g}-{args.gap_s[1]:g} s random' if isinstance(args.gap_s, tuple)
               else f'{args.gap_s:g} s')
        print(f'continuous streams (test samples concatenated with {gap} neutral gaps, or '
              'skeleton-csv recordings):')
        print(ev.format_streams(streams))
        records = ConfidenceRecords()
        for r in streams:
            records.extend(r.confidences)
        print(format_calibration(calibration_summary(records, groups=('published',)),
                                 what='stream decisions; right = detects a true instance'))
        if args.timeline and streams and streams[0].example:
            from mhstp_ros.evaluation.timeline_plot import render_timeline

            name, truth, decisions = streams[0].example
            recorded = any(s.start_s is not None or s.end_s is not None
                           for s in dataset.samples)
            out = render_timeline(truth, decisions, args.timeline,
                                  f'{dataset.name} {args.protocol}'
                                  f'{"" if recorded else f", gap {gap}"}: {name}')
            print(f'wrote {out}')
    if args.novel_classes:
        novelty = ev.evaluate_novelty(dataset, args.protocol, cfg, args.novel_classes,
                                      repeats=args.repeats, seed=seed,
                                      progress=progress, split_by=args.split_by)
        print(ev.format_novelty(novelty))
    print(f'took {time.perf_counter() - t0:.1f} s wall time (loading the dataset included)')
    if args.json:
        params = {'dataset': args.dataset, 'protocol': args.protocol, 'repeats': args.repeats,
                  'seed': seed, 'split_by': args.split_by, 'preset': preset,
                  'config': to_dict(cfg), 'gap_s': args.gap_s,
                  'command': ' '.join(sys.argv)}
        doc = ev.results_json(seg, streams, args.protocol, params, neutral, novelty)
        out = Path(args.json)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(doc, indent=2) + '\n')
        print(f'wrote {out}')
    return 0
