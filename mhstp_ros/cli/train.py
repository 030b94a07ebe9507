"""``mhstp train``: train the whole online model (SVM, action graph, stage 2) and save it."""

from __future__ import annotations

import argparse
import time

from mhstp_ros.cli.common import select_samples
from mhstp_ros.cli.online_config import add_online_config_arguments, online_config
from mhstp_ros.io.datasets import load_dataset


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``train`` verb."""
    p = subparsers.add_parser(
        'train', help='train the online recognizer and write MODEL.npz',
        description='Train the neutral-pose SVM, the action graph and the stage-2 offline '
                    'classifier on a dataset and save them in one .npz model file (plain '
                    'arrays + JSON metadata, no pickle) for the recognizer node.',
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument('--dataset', required=True, metavar='SPEC',
                   help='msr3d:PATH, utd-mhad:PATH, kard:PATH (empty PATH = default folder) '
                        'or a skeleton-csv folder')
    p.add_argument('--out', required=True, metavar='MODEL.npz', help='model file to write')
    p.add_argument('--subjects', nargs='+', metavar='ID',
                   help='train only on these subjects (default: all)')
    p.add_argument('--labels-only', nargs='+', metavar='LABEL',
                   help='train only these action labels (default: all)')
    p.add_argument('--jobs', type=int, default=None, metavar='N',
                   help='processes the segmentation calibration works on its inner folds in '
                        '(the model is the same as with 1); default: one per core, at most '
                        'the inner folds')
    p.add_argument('--quiet', action='store_true',
                   help='no progress bars (shown on stderr when it is a terminal)')
    add_online_config_arguments(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Train and save; prints what was trained."""
    from mhstp_ros.cli.training_progress import training_progress
    from mhstp_ros.evaluation.split_runs import check_jobs, core_jobs
    from mhstp_ros.online.recognizer import OnlineRecognizer

    preset, cfg = online_config(args)
    jobs = check_jobs(args.jobs) or core_jobs(int(cfg.inner_folds))
    dataset = load_dataset(args.dataset)
    samples = select_samples(dataset.samples, 'subject', args.subjects, option='--subjects')
    samples = select_samples(samples, 'label', args.labels_only, option='--labels-only')
    print(f'{dataset.name}: training on {len(samples)} samples, '
          f'{len({s.label for s in samples})} actions, '
          f'{len({s.subject for s in samples})} subjects; preset {preset}, mode {cfg.mode}; '
          f'calibration jobs {jobs}', flush=True)
    t0 = time.perf_counter()
    rec = OnlineRecognizer(cfg).fit(samples, progress=training_progress(quiet=args.quiet),
                                    jobs=jobs)
    took = time.perf_counter() - t0
    path = rec.save(args.out)
    info = rec.train_info_
    print(f'trained in {took:.1f} s: {info["n_windows"]} windows '
          f'({info["n_neutral_windows"]} neutral), {info["n_runs"]} runs, '
          f'neutral SVM C={info["neutral_params"]["C"]:g} '
          f'gamma={info["neutral_params"]["gamma"]:.3g}'
          f' (CV accuracy {100 * info["neutral_cv_accuracy"]:.1f}%), '
          f'{rec.classifier_.stage1.graph_.n_poses} salient poses, '
          f'actions: {", ".join(rec.classes_)}')
    print('phases: ' + ', '.join(f'{k} {v:.1f} s' for k, v in info['phase_seconds'].items()))
    print(f'wrote {path}')
    return 0
