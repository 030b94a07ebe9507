"""``mhstp render``: draw the MH-STP of one dataset sequence, or a bag's scene, as a PNG."""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

from mhstp_ros.core.mhstp import MHSTPConfig, full_mhstp
from mhstp_ros.core.normalization import learn_bone_lengths
from mhstp_ros.errors import ConfigError, DataError
from mhstp_ros.io.datasets import load_dataset


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``render`` verb."""
    p = subparsers.add_parser(
        'render', help="draw the MH-STP of one sequence, or a bag's scene, as a PNG",
        description='With --dataset/--sequence: build the MH-STP of one sequence and write a '
                    'PNG with front/side/top max-projections of every time segment (bone '
                    'lengths learned from the whole dataset). With --bag: draw what the robot '
                    'saw, as RViz would show scene_markers: top and side views of every body '
                    'at a few instants with its last decision (the fall rule, and the online '
                    'model with --model) above the head, red for a danger.',
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument('--dataset', metavar='SPEC',
                   help='msr3d:PATH, utd-mhad:PATH, kard:PATH (empty PATH = default folder) '
                        'or a skeleton-csv folder')
    p.add_argument('--bag', metavar='BAG', help='a skeleton bag (mhstp convert) to draw')
    p.add_argument('--model', metavar='NPZ', help='--bag: online model whose decisions are shown')
    p.add_argument('--danger', nargs='*', default=[], metavar='LABEL',
                   help='--bag: classes shown as danger (falls always are)')
    p.add_argument('--snapshots', type=int, default=6, help='--bag: instants drawn')
    p.add_argument('--sequence', metavar='ID',
                   help='sequence id, e.g. a01_s01_e01 (a recording with several labelled '
                        'actions renders its first action unless --whole)')
    p.add_argument('--out', required=True, metavar='PNG', help='output PNG path')
    p.add_argument('--cells', type=int, default=10, help='cells per axis')
    p.add_argument('--segments', type=int, default=3, help='time segments')
    p.add_argument('--size', choices=('learned', 'thesis', 'none'), default='learned',
                   help='size normalisation reference')
    p.add_argument('--whole', action='store_true',
                   help='render the whole recording, not just the first labelled action')
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Render ``args.sequence`` or ``args.bag``; prints the written path."""
    from mhstp_ros.evaluation.plots import render_mhstp

    if args.bag:
        return _render_bag(args)
    if not (args.dataset and args.sequence):
        raise ConfigError('give --dataset and --sequence, or --bag')

    if args.cells < 1 or args.segments < 1:
        raise ConfigError('--cells and --segments must be >= 1')
    dataset = load_dataset(args.dataset)
    matches = [s for s in dataset.samples if s.sequence_id == args.sequence]
    if not matches:
        known = ', '.join(s.sequence_id for s in dataset.samples[:5])
        raise DataError(f'no sequence {args.sequence!r} in dataset {dataset.name} '
                        f'(ids look like: {known}, ...)', args.dataset)
    sample = matches[0]
    skeleton = sample.skeleton if args.whole else sample.segment()
    if len(skeleton) == 0:
        raise DataError(f'sequence {args.sequence!r} has no frames', args.dataset)
    base = MHSTPConfig(cells=args.cells, segments=args.segments)
    config = dataclasses.replace(
        base, normalization=dataclasses.replace(base.normalization, size=args.size))
    lengths = None
    if args.size == 'learned':
        lengths = learn_bone_lengths([s.segment().positions for s in dataset.samples])
    grid = full_mhstp(skeleton.positions, config, bone_lengths=lengths)
    what = 'whole recording' if args.whole else sample.label
    title = (f'{dataset.name} {args.sequence} ({what}, subject {sample.subject or "?"}), '
             f'{len(skeleton)} frames, {args.cells}^3 x {args.segments}')
    path = render_mhstp(grid, args.out, title=title)
    print(f'wrote {path}')
    return 0


def _render_bag(args: argparse.Namespace) -> int:
    """Draw the scene of ``args.bag`` with the fall rule's and the model's decisions."""
    from mhstp_ros.evaluation.scene_plot import (
        Snapshot,
        pick_snapshots,
        render_scene,
        scene_labels,
    )
    from mhstp_ros.io.bags import read_skeleton_bag
    from mhstp_ros.msg_adapters.scene_markers import BodyLabel
    from mhstp_ros.online.falls import FallDetector

    if args.snapshots < 1:
        raise ConfigError(f'--snapshots must be >= 1, got {args.snapshots}')
    bag = read_skeleton_bag(args.bag)
    frames = [f for f in bag.frames if not f.fill]
    if not frames:
        raise DataError('the bag has no skeleton frame', args.bag)
    t0 = frames[0].stamp_ns * 1e-9
    session = None
    if args.model:
        from mhstp_ros.online.recognizer import OnlineRecognizer

        session = OnlineRecognizer.load(args.model).new_session()
    danger = set(args.danger)
    falls = FallDetector()
    events: list[tuple[float, int, BodyLabel]] = []
    for f in frames:
        t = f.stamp_ns * 1e-9 - t0
        for e in falls.push_frame(t, f.bodies):
            events.append((t, e.body, BodyLabel(f'fall ({e.kind})', danger=True)))
        if session is not None:
            for body, pos in f.bodies.items():
                for d in session.push(body, t, pos):
                    events.append((d.t_decided, d.body, BodyLabel(
                        f'{d.label} {d.confidence:.2f}', danger=d.label in danger)))
    if session is not None:
        end = frames[-1].stamp_ns * 1e-9 - t0
        events += [(d.t_decided, d.body, BodyLabel(f'{d.label} {d.confidence:.2f}',
                                                   danger=d.label in danger))
                   for d in session.flush(end)]
    events.sort(key=lambda e: e[0])
    times = np.array([f.stamp_ns * 1e-9 - t0 for f in frames])
    picks = pick_snapshots(times, args.snapshots, [e[0] for e in events])
    snaps = [Snapshot(float(times[i]), frames[i].bodies, scene_labels(events, times[i], 10.0))
             for i in picks]
    path = render_scene(snaps, args.out, title=f'{args.bag}: {len(frames)} frames, '
                                                f'{len(events)} decisions')
    print(f'wrote {path} ({len(snaps)} instants, {len(events)} decisions)')
    return 0
