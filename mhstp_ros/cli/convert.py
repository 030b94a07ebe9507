"""``mhstp convert``: write a dataset as a rosbag2 bag (skeleton stream + ground truth)."""

from __future__ import annotations

import argparse
import sys

from mhstp_ros.io.bag_format import GAP_FILLS, GROUND_TRUTH_TOPIC, SKELETON_TOPIC, STORAGES
from mhstp_ros.io.datasets import load_dataset
from mhstp_ros.io.marker_conventions import CONVENTIONS, DEFAULT_FRAME_IDS


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``convert`` verb."""
    p = subparsers.add_parser(
        'convert', help='write a dataset as a rosbag2 bag (skeletons + ground truth)',
        description='Write the skeleton stream of a dataset as visualization_msgs/MarkerArray '
                    '(id = body*100 + joint) and its labels as JSON ground truth into a '
                    'rosbag2 bag. Sequences follow one another with a neutral gap.')
    p.add_argument('dataset', metavar='DATASET',
                   help='dataset spec: msr3d:PATH, msr3d-all:PATH, utd-mhad:PATH, kard:PATH '
                        '(empty PATH = default folder) or a skeleton-csv folder')
    p.add_argument('--out', required=True, metavar='BAG', help='bag directory to create')
    p.add_argument('--storage', choices=STORAGES, default='sqlite3',
                   help='rosbag2 storage plugin (default: %(default)s)')
    p.add_argument('--gap', type=float, default=1.0, metavar='S',
                   help='neutral gap before, between and after sequences in seconds '
                        '(default: %(default)s)')
    p.add_argument('--gap-fill', choices=GAP_FILLS, default='hold',
                   help='hold: fill gaps with synthesised copies of the neighbouring rest '
                        'frames at the nominal rate; none: leave them empty '
                        '(default: %(default)s)')
    p.add_argument('--topic', default=SKELETON_TOPIC,
                   help='skeleton topic (default: %(default)s)')
    p.add_argument('--ground-truth-topic', default=GROUND_TRUTH_TOPIC,
                   help='ground-truth topic (default: %(default)s)')
    p.add_argument('--convention', choices=CONVENTIONS, default='canonical',
                   help='canonical: the 20 Kinect v1 joints in camera_link (REP-103); azure: '
                        "the Azure Kinect ROS driver's 32-joint K4ABT markers in "
                        'depth_camera_link axes (x right, y down, z forward), only the '
                        'joints with a canonical counterpart (default: %(default)s)')
    p.add_argument('--frame-id', default=None,
                   help='header.frame_id of the markers (default: '
                        + ', '.join(f'{v} for {k}' for k, v in DEFAULT_FRAME_IDS.items())
                        + ')')
    p.add_argument('--sequences', nargs='+', metavar='PATTERN',
                   help='only sequences whose id matches one of these shell patterns '
                        '(e.g. "a01_s01_*")')
    p.add_argument('--limit', type=int, metavar='N', help='at most N sequences')
    p.add_argument('--quiet', action='store_true', help='no progress bar or summary')
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Load the dataset, write the bag, print a one-line summary."""
    from mhstp_ros.io.bags import check_conversion_options, write_skeleton_bag

    check_conversion_options(
        args.out, storage=args.storage, gap_s=args.gap, gap_fill=args.gap_fill,
        topic=args.topic, ground_truth_topic=args.ground_truth_topic,
        convention=args.convention, frame_id=args.frame_id)
    progress = False if args.quiet else None  # None: a bar only on a terminal
    dataset = load_dataset(args.dataset, progress=not args.quiet and sys.stderr.isatty())
    summary = write_skeleton_bag(
        dataset, args.out, storage=args.storage, gap_s=args.gap, gap_fill=args.gap_fill,
        topic=args.topic, ground_truth_topic=args.ground_truth_topic,
        frame_id=args.frame_id, convention=args.convention, sequences=args.sequences,
        limit=args.limit, progress=progress)
    if not args.quiet:
        print(f'wrote {summary.path}: {summary.n_sequences} sequences, {summary.n_frames} '
              f'frames + {summary.n_fill_frames} gap-fill frames on {args.topic}, '
              f'{summary.n_ground_truth} ground-truth instances on '
              f'{args.ground_truth_topic}, {summary.duration_s:.1f} s')
        if summary.skipped:
            print(f'not written (no frame): {", ".join(summary.skipped)}')
        if dataset.excluded:
            print(f'left out by the dataset loader: '
                  f'{"; ".join(f"{k} ({v})" for k, v in dataset.excluded.items())}')
    return 0
