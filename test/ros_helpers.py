"""Child processes for the ROS integration tests (run as a script; pytest does not collect it).

``python test/ros_helpers.py subscribe --out DIR --count N --timeout S`` reports its own
environment (before ``rclpy.init``), subscribes to the skeleton and ground-truth topics with
the QoS a consumer would use, prints ``READY`` once its subscriptions exist, and writes what
it received to ``DIR/received.npz`` and ``DIR/received.json`` when it has ``N`` skeleton
messages (exit 0) or at the timeout (exit 3).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

#: Environment variables a child reports (what DDS discovery depends on).
REPORTED_ENV = ('ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_DOMAIN_ID', 'ROS_STATIC_PEERS',
                'ROS_LOCALHOST_ONLY', 'MHSTP_ISOLATED_DOMAIN')
HELPER = Path(__file__).resolve()


def wait_for_line(proc: subprocess.Popen, text: str, timeout: float) -> list[str]:
    """Read ``proc.stdout`` lines until one contains ``text``; ``TimeoutError`` otherwise."""
    import selectors

    lines: list[str] = []
    sel = selectors.DefaultSelector()
    sel.register(proc.stdout, selectors.EVENT_READ)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if not sel.select(timeout=max(0.0, deadline - time.monotonic())):
            continue
        line = proc.stdout.readline()
        if not line:
            break
        lines.append(line)
        if text in line:
            return lines
    raise TimeoutError(f'{text!r} not seen within {timeout} s; got {lines!r}')


def stop(proc: subprocess.Popen, timeout: float = 5.0) -> None:
    """Terminate a child that is still running (by its own pid), then reap it."""
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=timeout)


def _subscribe(args: argparse.Namespace) -> int:
    env_report = {k: os.environ.get(k) for k in REPORTED_ENV}  # before rclpy.init
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.node import Node
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String
    from visualization_msgs.msg import MarkerArray

    from mhstp_ros.msg_adapters.body_markers import is_fill_frame, markers_to_frame

    out = Path(args.out)
    stamps: list[int] = []
    fill: list[bool] = []
    body_rows: list[tuple[int, int]] = []  # (message index, body id)
    positions: list[np.ndarray] = []
    ground_truth: list[str] = []
    recv_wall: list[float] = []

    def on_skeleton(msg: MarkerArray) -> None:
        stamp, bodies = markers_to_frame(msg)
        idx = len(stamps)
        stamps.append(-1 if stamp is None else stamp)
        fill.append(is_fill_frame(msg))
        recv_wall.append(time.monotonic())
        for body, pos in bodies.items():
            body_rows.append((idx, body))
            positions.append(pos)

    rclpy.init()
    node = Node('mhstp_test_subscriber')
    # deep reader queue: the test checks what the replay delivers, so a Python callback
    # lagging behind on a loaded machine must not drop samples on the reader side
    skeleton_qos = QoSProfile(depth=2000, reliability=ReliabilityPolicy.RELIABLE,
                              durability=DurabilityPolicy.VOLATILE,
                              history=HistoryPolicy.KEEP_LAST)
    gt_qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL,
                        history=HistoryPolicy.KEEP_LAST)
    node.create_subscription(MarkerArray, args.topic, on_skeleton, skeleton_qos)
    node.create_subscription(String, args.gt_topic, lambda m: ground_truth.append(m.data),
                             gt_qos)
    clock_ns: list[int] = []
    if args.clock:
        from rosgraph_msgs.msg import Clock
        node.create_subscription(
            Clock, '/clock',
            lambda m: clock_ns.append(m.clock.sec * 1_000_000_000 + m.clock.nanosec),
            QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
    print('READY', flush=True)
    deadline = time.monotonic() + args.timeout
    code = 3
    try:
        while time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)
            if len(stamps) >= args.count and len(ground_truth) >= args.gt_count:
                code = 0
                break
    except (KeyboardInterrupt, ExternalShutdownException):
        code = 4
    finally:
        report = {'env': env_report, 'domain_id': node.context.get_domain_id(),
                  'ground_truth': ground_truth, 'n_messages': len(stamps),
                  'clock_ns': clock_ns}
        node.destroy_node()
        rclpy.try_shutdown()
    out.mkdir(parents=True, exist_ok=True)
    np.savez(out / 'received.npz', stamps_ns=np.array(stamps, dtype=np.int64),
             fill=np.array(fill, dtype=bool),
             body_rows=np.array(body_rows, dtype=np.int64).reshape(-1, 2),
             positions=np.array(positions, dtype=np.float64).reshape(-1, 20, 3),
             recv_wall=np.array(recv_wall, dtype=np.float64))
    (out / 'received.json').write_text(json.dumps(report))
    print(f'DONE {len(stamps)} messages', flush=True)
    return code


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    sub = parser.add_subparsers(dest='cmd', required=True)
    s = sub.add_parser('subscribe')
    s.add_argument('--out', required=True)
    s.add_argument('--count', type=int, required=True)
    s.add_argument('--gt-count', type=int, default=0)
    s.add_argument('--timeout', type=float, default=30.0)
    s.add_argument('--topic', default='/body_tracking_data')
    s.add_argument('--gt-topic', default='/mhstp/ground_truth')
    s.add_argument('--clock', action='store_true', help='also record /clock')
    args = parser.parse_args(argv)
    return _subscribe(args)


if __name__ == '__main__':
    sys.exit(main())
