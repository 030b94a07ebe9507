"""``mhstp bench ros``: latency and throughput of the node graph (not a timed test).

For each mode (separate processes, composed) and each body count, starts the graph with
isolated discovery, publishes real test-subject skeletons (KARD by default) at --rate with
N bodies per MarkerArray for --duration seconds and prints the frame-to-action latency
p50 / p99 and whether the graph kept up with no message dropped; then the largest body
count sustained per mode. The definitions are in :mod:`mhstp_ros.ros.ros_bench`.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

from mhstp_ros.errors import ConfigError

#: Danger classes the bench's danger_alert node gets (those the model knows).
BENCH_DANGER = ('bend', 'sit_down', 'stand_up', 'fall')


def add_ros_options(p: argparse.ArgumentParser) -> None:
    """The options of ``mhstp bench ros``."""
    g = p.add_argument_group('bench ros')
    g.add_argument('--model', metavar='FILE', help='online model file (required for ros)')
    g.add_argument('--bodies', type=int, nargs='+', default=[1, 4, 8, 16], metavar='N',
                   help='bodies per MarkerArray, one run each')
    g.add_argument('--modes', nargs='+', choices=('separate', 'composed'),
                   default=['separate', 'composed'], help='how the graph runs')
    g.add_argument('--duration', type=float, default=30.0, metavar='S',
                   help='seconds of skeleton stream per run')
    g.add_argument('--rate', type=float, default=30.0, metavar='HZ', help='frame rate')
    g.add_argument('--max-p99', type=float, default=0.5, metavar='S',
                   help='a run with a larger p99 latency is not sustained (backlog)')
    g.add_argument('--stages', action='store_true',
                   help='also time each stage of the triggering frames (the probe '
                        'subscribes to the topics between the stages)')
    g.add_argument('--params-file', metavar='F',
                   help='ROS parameter file for every node (default: the packaged one)')
    g.add_argument('--log', metavar='FILE',
                   help="the graph's output (default: a file in the temp folder)")


def _test_sequences(spec: str) -> tuple[list, str]:
    """Positions (T, 20, 3) of the test-subject recordings and a description."""
    from mhstp_ros.evaluation.splits import alternating_subject_split
    from mhstp_ros.io.datasets import load_dataset

    dataset = load_dataset(spec)
    split = alternating_subject_split(dataset.samples)[0]
    ids = list(dict.fromkeys(dataset.samples[i].sequence_id for i in split.test))
    seqs = [seq.positions for i in ids for seq in dataset.recordings[i].values()
            if len(seq.positions)]
    subjects = sorted({dataset.samples[i].subject for i in split.test})
    return seqs, f'{dataset.name}: {len(seqs)} recordings of test subjects {subjects}'


def run_ros(args: argparse.Namespace) -> int:
    """Run every (mode, bodies) combination and print the table."""
    from mhstp_ros.cli.bringup import default_params_file
    from mhstp_ros.ros import discovery
    from mhstp_ros.ros.graph import child_specs

    if not args.model:
        raise ConfigError('mhstp bench ros needs --model FILE (an online model)')
    if min(args.bodies) < 1 or not args.duration > 0 or not args.rate > 0:
        raise ConfigError('--bodies must be >= 1, --duration and --rate > 0')
    discovery.isolate()  # before rclpy: the probe and the children share a private domain
    from mhstp_ros.online.recognizer import OnlineRecognizer
    from mhstp_ros.ros import ros_bench

    recognizer = OnlineRecognizer.load(args.model)
    danger = [c for c in BENCH_DANGER if c in recognizer.classes_] or [recognizer.classes_[0]]
    seqs, what = _test_sequences(args.dataset or 'kard:')
    params = args.params_file or default_params_file()
    tmp = Path(tempfile.mkdtemp(prefix='mhstp_bench_ros_'))
    overrides = tmp / 'bench.yaml'
    overrides.write_text('/**:\n  ros__parameters:\n    danger_labels: ['
                         + ', '.join(f"'{c}'" for c in danger) + ']\n'
                         # the bench's own alert journal, never the user's; no re-sends
                         f"    journal_path: '{tmp / 'alerts.jsonl'}'\n"
                         '    escalation_period_s: 0.0\n')
    log_path = Path(args.log) if args.log else tmp / 'graph.log'
    n_frames = max(1, round(args.duration * args.rate))
    print(f'mhstp bench ros: {what}; {n_frames} frames at {args.rate:g} Hz per run; '
          f'ROS_DOMAIN_ID {os.environ["ROS_DOMAIN_ID"]} (isolated); graph output -> '
          f'{log_path}', flush=True)
    ros_bench.init()
    results = []
    try:
        with open(log_path, 'a') as log:
            for n in sorted(set(args.bodies)):
                stream = ros_bench.make_stream(seqs, n, n_frames, args.rate)
                t0 = time.perf_counter()
                frames = ros_bench.serialise_stream(stream)
                expected = ros_bench.expected_decisions(recognizer, stream)
                what_n = f'{n} {"body" if n == 1 else "bodies"}'
                print(f'{what_n}: {len(expected)} frame-triggered decisions by the pure core '
                      f'({time.perf_counter() - t0:.1f} s to prepare)', flush=True)
                for mode in args.modes:
                    specs = child_specs(model=args.model, driver='canonical',
                                        composed=mode == 'composed', params_file=params,
                                        python=sys.executable,
                                        extra_ros_args=['--params-file', str(overrides)])
                    r = ros_bench.run_once(specs, dict(os.environ), mode=mode, stream=stream,
                                           frames=frames, expected=expected,
                                           rate_hz=args.rate, log=log,
                                           max_p99_s=args.max_p99,
                                           trace_stages=args.stages)
                    results.append(r)
                    print(ros_bench.format_results([r]).splitlines()[1], flush=True)
                    if args.stages:
                        print(ros_bench.format_stages(r), flush=True)
    finally:
        ros_bench.shutdown()
    order = {m: i for i, m in enumerate(args.modes)}
    results.sort(key=lambda r: (order[r.mode], r.n_bodies))
    print(ros_bench.format_results(results))
    if args.json:
        ros_bench.write_json(results, args.json)
    return 0
