"""Shared parts of the end-to-end ROS tests (a module, and a script for the collector child).

* :func:`write_azure_bag`: real recordings written as the Azure Kinect ROS driver publishes
  them (``mhstp convert --convention azure``, :func:`mhstp_ros.io.bags.write_skeleton_bag`).
* :func:`graph_frames`: the frames of that bag exactly as the stage graph sees them: each
  message decoded by the Azure adapter (the ``skeleton_adapter`` default options),
  re-encoded as canonical markers and decoded again as ``mhstp_features`` does.
* :func:`reference_actions`: the pure core's decisions
  (:class:`~mhstp_ros.online.session.RecognitionSession`) on those frames, ended as the
  features node ends a stream that stops (the body timeout forgets every body), as the JSON
  the classifier publishes; :func:`reference_windows` the windows with the neutral SVM's
  verdicts (what ``segmenter`` publishes on ``labelled_mhstp``).
* the collector (``python test/e2e_support.py collect ...``): a child ROS process that waits
  until the whole graph is connected, prints ``READY`` and writes every ``actions``,
  ``alerts`` and ``labelled_mhstp`` message it receives as one JSON line.
* :func:`start`, :func:`stop_all`, :func:`replay_argv`, :func:`node_argv`: child processes.

The stamps of every decision are data stamps (the bag's), so the decisions do not depend on
the replay rate or the machine's load, only on which frames reached the graph.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

HELPER = Path(__file__).resolve()
#: Stage modules of the separate-process graph (``python -m mhstp_ros.ros.X``), upstream first.
STAGE_MODULES = ('skeleton_adapter', 'features_node', 'segmenter_node', 'classifier_node',
                 'danger_alert_node')
#: Danger classes of the end-to-end tests (two of the ``kard_stage_model`` classes).
DANGER = ('bend', 'drink')
#: Held-out KARD recordings (subject 2) written back to back (the bag orders them by id):
#: bend twice, hand_clap, walk, drink.
SEQUENCES = ('a12_s02_e01', 'a12_s02_e02', 'a13_s02_e01', 'a14_s02_e01', 'a16_s02_e01')
#: Neutral hold between recordings in the bag (s).
GAP_S = 1.0
#: Replay speed of the separate-process graph: twice real time (every stamp is a data
#: stamp, so the decisions do not change as long as no frame is lost on the way).
RATE = 2.0
#: Replay speed of the composed graph: real time. All five stages share one interpreter
#: there, so it keeps up with less than the separate graph does.
COMPOSED_RATE = 1.0
#: Fields of an action that must equal the reference's.
ACTION_KEY = ('body', 'label', 'stage', 't_start', 't_end', 't_decided', 'reason')
#: After every endpoint is in the graph (and the collector's own subscriptions are
#: matched), time for the stages' own matching before ``READY`` (s).
SETTLE_S = 2.0
#: Collector exit code when the graph did not connect in time.
NOT_CONNECTED = 3


def key(action: Mapping[str, Any]) -> tuple:
    """What an action must agree on with the pure core (labels, stamps, stage, reason)."""
    return tuple(action[k] for k in ACTION_KEY)


# -- bag and reference ------------------------------------------------------------------
def write_azure_bag(dataset, sequence_ids: Sequence[str], out: Path, *, gap_s: float) -> Path:
    """Write ``sequence_ids`` of ``dataset`` back to back as an Azure Kinect driver bag."""
    from mhstp_ros.io.bags import write_skeleton_bag

    write_skeleton_bag(dataset, out, convention='azure', sequences=list(sequence_ids),
                       gap_s=gap_s)
    return out


def n_messages(bag: Path) -> int:
    """Messages on the bag's skeleton topic (what the adapter should receive)."""
    from mhstp_ros.io import bags as bag_io

    return next(t.count for t in bag_io.bag_topics(bag) if t.name == bag_io.SKELETON_TOPIC)


@dataclass(frozen=True)
class GraphFrame:
    """One body's frame as ``mhstp_features`` receives it (stamp in s, (20, 3) metres)."""

    t: float
    body: int
    positions: np.ndarray


def graph_frames(bag: Path) -> list[GraphFrame]:
    """Every body frame of ``bag``'s skeleton topic after skeleton_adapter (driver azure).

    Each message goes through :func:`azure_markers_to_frame` with the adapter node's default
    options, the ``skeletons`` cloud the node would publish, and
    :func:`decode_skeleton_cloud` with the features node's default options; bodies
    either refuses are left out, as the nodes drop them.
    """
    from mhstp_ros.io import bags as bag_io
    from mhstp_ros.io.bag_format import jazzy_typestore
    from mhstp_ros.msg_adapters.adapted_frame import AdapterOptions
    from mhstp_ros.msg_adapters.azure_kinect import azure_markers_to_frame
    from mhstp_ros.msg_adapters.skeleton_cloud import (
        CloudClasses,
        decode_skeleton_cloud,
        encode_skeleton_cloud,
    )

    ts = jazzy_typestore()
    classes = CloudClasses.for_rosbags(ts)
    cloud_type = 'sensor_msgs/msg/PointCloud2'
    adapter_opts = AdapterOptions(max_bodies=16, max_items=1024)
    features_opts = AdapterOptions(max_bodies=16, max_items=1024)
    out: list[GraphFrame] = []
    for _, _, raw in bag_io.iter_raw_messages(bag, [bag_io.SKELETON_TOPIC]):
        adapted = azure_markers_to_frame(ts.deserialize_cdr(raw, bag_io.MARKER_ARRAY),
                                         options=adapter_opts)
        if not adapted.bodies or adapted.stamp_ns is None:
            continue
        cloud = encode_skeleton_cloud(adapted.stamp_ns, adapted.bodies, classes)
        received = ts.deserialize_cdr(ts.serialize_cdr(cloud, cloud_type), cloud_type)
        frame = decode_skeleton_cloud(received, features_opts)
        out += [GraphFrame(frame.stamp_s, b, p) for b, p in frame.bodies.items()]
    return out


def reference_actions(rec, frames: Iterable[GraphFrame], danger_labels: Sequence[str]
                      ) -> list[dict[str, Any]]:
    """The pure core's actions on ``frames`` as ``actions`` JSON dicts, in decision order.

    The stream ends as in the graph after the last frame: the features node's body timeout
    forgets each body (a ``forget`` decision at the body's last frame).
    """
    from mhstp_ros.online.danger import DangerPolicy
    from mhstp_ros.ros.classifier_node import encode_action

    policy = DangerPolicy.create(list(danger_labels))
    session = rec.new_session(keep_short_labels=sorted(danger_labels))
    decisions = []
    bodies: list[int] = []
    for f in frames:
        decisions += session.push(f.body, f.t, f.positions)
        if f.body not in bodies:
            bodies.append(f.body)
    for b in bodies:
        decisions += session.forget(b)
    return [json.loads(encode_action(d, danger=policy.is_alert(d.label, d.rejected_label)))
            for d in decisions]


#: Fields an alert record copies from the action it was raised for.
ALERT_ACTION_FIELDS = ('body', 'label', 'confidence', 'stage', 't_start', 't_end',
                       't_decided', 'reason', 'rejected_label')


def alert_view(data: Mapping[str, Any]) -> str:
    """What an alert says about its action (``ALERT_ACTION_FIELDS``), as sorted JSON."""
    return json.dumps({k: data.get(k) for k in ALERT_ACTION_FIELDS}, sort_keys=True)


def raised_alerts(alerts: Iterable[Mapping[str, Any]]) -> list[str]:
    """:func:`alert_view` of each new alert on ``alerts`` (event ``raised``), sorted.

    Re-sends, restored copies and state changes repeat an alert's id and are left out.
    """
    return sorted(alert_view(a) for a in alerts if a.get('event') == 'raised')


def expected_alerts(actions: Iterable[Mapping[str, Any]], danger_labels: Sequence[str]
                    ) -> list[str]:
    """What :func:`raised_alerts` must give for ``actions`` (one alert per danger action)."""
    from mhstp_ros.online.danger import DangerPolicy

    policy = DangerPolicy.create(list(danger_labels))
    return sorted(alert_view(a) for a in actions
                  if policy.is_alert(a['label'], a.get('rejected_label') or ''))


@dataclass(frozen=True)
class RefWindow:
    """One window of the reference stream: body, ``t_end`` (s) and the neutral verdict."""

    body: int
    t_end: float
    neutral: bool


def reference_windows(rec, frames: Iterable[GraphFrame]) -> list[RefWindow]:
    """Every window ``mhstp_features`` publishes for ``frames``, with the segmenter's verdict."""
    from mhstp_ros.core.stage_messages import WINDOW
    from mhstp_ros.online.feeds import SegmentFeed, WindowFeed

    feed, seg = WindowFeed(rec), SegmentFeed(rec)
    out = []
    for f in frames:
        for m in feed.push(f.body, f.t, f.positions):
            if m.kind == WINDOW:
                out.append(RefWindow(m.body, m.window.t_end, seg.neutral(m.window)))
    return out


def lost_windows(windows: Sequence[RefWindow], records: Iterable[Mapping[str, Any]]
                 ) -> list[int]:
    """Indices of the reference windows the collector never got on ``labelled_mhstp``."""
    got = {(x['body'], round(x['t'], 6)) for x in of_topic(records, 'labelled_mhstp')
           if x['kind'] == 0}
    return [i for i, w in enumerate(windows) if (w.body, round(w.t_end, 6)) not in got]


def last_values(records: Iterable[Mapping[str, Any]]) -> dict[str, dict[str, str]]:
    """Each node's last ``/diagnostics`` values (node name -> key -> value)."""
    return {d['name']: d['values'] for d in of_topic(records, 'diagnostics')}


def last_diagnostics(records: Iterable[Mapping[str, Any]]) -> str:
    """Each node's last ``/diagnostics`` status, one line each (for failure messages)."""
    last: dict[str, Mapping[str, Any]] = {}
    for d in of_topic(records, 'diagnostics'):
        last[d['name']] = d
    keys = ('total_inputs', 'total_rejected', 'dropped_frames', 'windows', 'actions')
    return '; '.join(f'{n} [{d["level"]}] {d["message"]} ' + ', '.join(
        f'{k}={d["values"][k]}' for k in keys if k in d['values']) for n, d in last.items())


# -- child processes ----------------------------------------------------------------------
def node_argv(module: str, params: Mapping[str, str]) -> list[str]:
    """Command line of ``python -m mhstp_ros.ros.<module>`` with ``-p name:=value`` each."""
    argv = [sys.executable, '-m', f'mhstp_ros.ros.{module}', '--ros-args']
    for name, value in params.items():
        argv += ['-p', f'{name}:={value}']
    return argv


def graph_params(model_path: Path, danger_labels: Sequence[str], *,
                 body_timeout_s: float = 2.0) -> dict[str, str]:
    """Parameters every stage node of the graph gets (unused ones are simply not declared)."""
    return {'driver': 'azure', 'model_path': str(model_path),
            'danger_labels': '[' + ','.join(danger_labels) + ']',
            'body_timeout_s': repr(float(body_timeout_s)), 'no_input_warn_s': '0.0'}


def replay_argv(bag: Path, rate: float) -> list[str]:
    """The replay node on the bag's skeleton topic, waiting for the adapter to subscribe."""
    from mhstp_ros.io.bags import SKELETON_TOPIC

    return node_argv('replay_node', {'bag_path': str(bag), 'rate': repr(float(rate)),
                                     'topics': f'[{SKELETON_TOPIC}]',
                                     'wait_for_subscribers': '1', 'wait_timeout': '120.0'})


def collector_argv(out: Path, *, labelled_readers: int = 2, actions_readers: int = 2,
                   timeout_s: float = 120.0) -> list[str]:
    """The collector child (see :func:`collect`)."""
    return [sys.executable, str(HELPER), 'collect', '--out', str(out),
            '--labelled-readers', str(labelled_readers),
            '--actions-readers', str(actions_readers), '--timeout', str(timeout_s)]


def start(argv: Sequence[str], env: Mapping[str, str] | None = None,
          prefix: Sequence[str] = ()) -> subprocess.Popen:
    """Start one child (``prefix``: e.g. ``ip netns exec NS env``), output captured."""
    return subprocess.Popen([*prefix, *argv], env=dict(os.environ if env is None else env),
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def stop_all(procs: Sequence[subprocess.Popen], timeout: float = 30.0) -> list[str]:
    """SIGTERM every child still running (in order), wait, SIGKILL stragglers; outputs."""
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGTERM)
    outs = []
    for p in procs:
        try:
            out, _ = p.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            p.kill()
            out, _ = p.communicate(timeout=20)
            out = f'(killed: no exit within {timeout} s of SIGTERM)\n{out}'
        outs.append(out or '')
    return outs


def exit_failures(procs: Sequence[subprocess.Popen], outs: Sequence[str],
                  tail: int = 4000) -> str:
    """Each child that exited non-zero: its command, exit code and the end of its output.

    Empty when every child exited 0. Only the failing children and only their last ``tail``
    characters, so that a CI log's truncation keeps the traceback that matters.
    """
    parts = []
    for p, out in zip(procs, outs, strict=True):
        if p.returncode != 0:
            name = next((a for a in p.args if 'mhstp_ros' in str(a)), p.args[-1])
            parts.append(f'--- {name} exited {p.returncode}; last output:\n{out[-tail:]}')
    return '\n'.join(parts)


def kill_all(procs: Sequence[subprocess.Popen]) -> None:
    """SIGKILL every child still running and reap it (the ``finally`` of a test)."""
    for p in procs:
        if p.poll() is None:
            p.kill()
    for p in procs:
        try:
            p.communicate(timeout=20)
        except (subprocess.TimeoutExpired, ValueError):
            pass


def wait_ready(proc: subprocess.Popen, timeout: float) -> None:
    """Wait for the collector's ``READY`` line; ``AssertionError`` with its output if not."""
    from ros_helpers import wait_for_line

    try:
        wait_for_line(proc, 'READY', timeout)
    except TimeoutError as exc:
        raise AssertionError(f'the graph did not connect: {exc}') from None


def read_records(path: Path) -> list[dict[str, Any]]:
    """The JSON lines the collector wrote so far (a partly written last line is skipped)."""
    if not path.exists():
        return []
    out = []
    for line in path.read_text().splitlines():
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError:
            break
    return out


def wait_records(path: Path, predicate, timeout: float) -> list[dict[str, Any]]:
    """Poll the collector's file until ``predicate(records)``; the records at the end."""
    deadline = time.monotonic() + timeout
    while True:
        records = read_records(path)
        if predicate(records) or time.monotonic() > deadline:
            return records
        time.sleep(0.05)


def of_topic(records: Iterable[Mapping[str, Any]], topic: str) -> list[dict[str, Any]]:
    """The payloads of one topic's records."""
    return [r['data'] for r in records if r['topic'] == topic]


# -- the collector (child process) -------------------------------------------------------
def _header_point(msg: Any) -> tuple[int, int]:
    """``(kind, body)`` of a ``labelled_mhstp`` message (its first point, documented layout)."""
    data = bytes(msg.data[:msg.point_step])
    return (int.from_bytes(data[18:20], 'little'), int.from_bytes(data[24:28], 'little'))


def collect(args: argparse.Namespace) -> int:
    """Record ``actions``, ``alerts``, ``labelled_mhstp`` and ``/diagnostics`` until SIGTERM.

    Prints ``READY`` once every stage's endpoints are in the graph (the adapter on
    ``body_tracking_data`` ... danger_alert on ``actions``, with the collector's own
    subscriptions counted), the collector's subscriptions are matched with a publisher each
    and :data:`SETTLE_S` more seconds have passed for the stages' own matching;
    exits :data:`NOT_CONNECTED` if that does not happen within ``--timeout`` seconds.
    """
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.signals import SignalHandlerOptions
    from sensor_msgs.msg import PointCloud2
    from std_msgs.msg import String

    from mhstp_ros.ros.node_support import ACTIONS_QOS, ALERTS_QOS, MHSTP_QOS

    stop = {'now': False}

    def on_signal(signum, frame) -> None:
        stop['now'] = True

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = Node('e2e_collector')
    sink = open(args.out, 'a', buffering=1)  # noqa: SIM115 - one line per message, flushed

    def write(topic: str, data: Any) -> None:
        sink.write(json.dumps({'topic': topic, 'wall': time.monotonic(), 'data': data},
                              sort_keys=True) + '\n')

    def on_labelled(msg: PointCloud2) -> None:
        kind, body = _header_point(msg)
        stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        write('labelled_mhstp', {'kind': kind, 'body': body, 't': stamp})

    own = [node.create_subscription(String, 'actions',
                                    lambda m: write('actions', json.loads(m.data)), ACTIONS_QOS),
           node.create_subscription(String, 'alerts',
                                    lambda m: write('alerts', json.loads(m.data)), ALERTS_QOS),
           node.create_subscription(PointCloud2, 'labelled_mhstp', on_labelled, MHSTP_QOS)]

    def on_diagnostics(msg: DiagnosticArray) -> None:
        for st in msg.status:
            write('diagnostics', {'name': st.name, 'level': int.from_bytes(st.level, 'little')
                                  if isinstance(st.level, bytes) else int(st.level),
                                  'message': st.message,
                                  'values': {kv.key: kv.value for kv in st.values}})

    node.create_subscription(DiagnosticArray, '/diagnostics', on_diagnostics, 50)
    executor = SingleThreadedExecutor()
    executor.add_node(node)

    def connected() -> bool:
        return (node.count_subscribers('body_tracking_data') >= 1
                and node.count_subscribers('skeletons') >= 1
                and node.count_subscribers('short_mhstp') >= 1
                and node.count_subscribers('labelled_mhstp') >= args.labelled_readers
                and node.count_subscribers('actions') >= args.actions_readers
                and node.count_publishers('alerts') >= 1
                and node.count_publishers('actions') >= 1
                and all(sub.get_publisher_count() >= 1 for sub in own))

    code = 0
    try:
        deadline = time.monotonic() + args.timeout
        while not connected() and not stop['now']:
            if time.monotonic() > deadline:
                print('NOT CONNECTED: ' + ', '.join(
                    f'{t}: {node.count_publishers(t)} pub / {node.count_subscribers(t)} sub'
                    for t in ('body_tracking_data', 'skeletons', 'short_mhstp',
                              'labelled_mhstp', 'actions', 'alerts')), flush=True)
                return NOT_CONNECTED
            executor.spin_once(timeout_sec=0.05)
        settle = time.monotonic() + SETTLE_S
        while time.monotonic() < settle and not stop['now']:
            executor.spin_once(timeout_sec=0.05)
        print('READY', flush=True)
        while not stop['now']:
            executor.spin_once(timeout_sec=0.05)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        sink.close()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return code


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='e2e_support.py')
    sub = parser.add_subparsers(dest='command', required=True)
    c = sub.add_parser('collect', help='record actions, alerts and labelled windows')
    c.add_argument('--out', required=True, help='JSON-lines file to append to')
    c.add_argument('--labelled-readers', type=int, default=2,
                   help='subscribers of labelled_mhstp to wait for (classifier + collector)')
    c.add_argument('--actions-readers', type=int, default=2,
                   help='subscribers of actions to wait for (danger_alert + collector)')
    c.add_argument('--timeout', type=float, default=120.0, help='seconds to wait for the graph')
    args = parser.parse_args(argv)
    return collect(args)


if __name__ == '__main__':
    sys.path.insert(0, str(HELPER.parent))
    sys.exit(main())
