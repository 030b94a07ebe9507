"""Latency and throughput of the running node graph (``mhstp bench ros``).

One run: the graph is started by :class:`~mhstp_ros.ros.supervisor.Supervisor` (separate
processes or the composed pipeline, ``driver=canonical``, isolated discovery); a probe node
in this process publishes canonical skeleton ``MarkerArray`` messages on
``body_tracking_data`` at a fixed rate, each holding ``N`` bodies, and listens on
``actions`` and ``/diagnostics``.

Frames: real skeleton recordings (e.g. KARD test subjects) concatenated into one stream;
body ``k`` (id ``k + 1``) replays that stream starting ``k * L / N`` frames in (circularly),
so the bodies do different things at any time. Stamps are ``BENCH_START_NS + i / rate``.
The messages are serialised before the run (rosbags CDR, what a driver's bytes look like),
so publishing costs the probe almost nothing.

**Latency** of an action: the monotonic time this process received the action message
minus the monotonic time it published the frame whose stamp is the action's
``t_decided``. ``t_decided`` is the stamp of the frame whose window completed the
decision (the last confirming neutral window of a run, or the window that reached the
longest run), so the inherent neutral-confirmation delay (the confirming windows the
segmenter must see before a run is over) is excluded: what is measured is the processing
of that last frame through adapter, features, segmenter and classifier (stage 2 included)
plus the transport between them. Only frame-triggered decisions count (``reason``
``neutral...`` or ``max_run...``); gap, forget and flush decisions have no triggering frame.

**Stages** (``--stages``): the probe also subscribes to the topics between the stages
(``skeletons``, ``short_mhstp``, ``labelled_mhstp``) and notes when each message of the
triggering frame (and body) arrived; the time from the frame's publication to each of them
and to the action is reported per stage, so a latency can be attributed to adapter,
features, segmenter or classifier (each figure includes its hop and the probe's own
delivery; the probe's extra subscriptions cost the graph some publishing work).

**Sustained** (no message dropped): every frame-triggered decision the pure core
(:class:`~mhstp_ros.online.session.RecognitionSession`, same model, same frames) makes is
received with the same body, label and ``t_decided``, nothing else frame-triggered is
received, no node reports dropped input frames on ``/diagnostics``, and the p99 latency
stays below ``max_p99_s`` (a graph that falls behind without dropping builds a backlog
whose latency grows without bound).
"""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import String
from visualization_msgs.msg import MarkerArray

from mhstp_ros.io.bag_format import MARKER_ARRAY, jazzy_typestore
from mhstp_ros.msg_adapters.body_markers import MarkerArrayBuilder
from mhstp_ros.online.recognizer import OnlineRecognizer
from mhstp_ros.online.session import RecognitionSession
from mhstp_ros.ros.graph import stages_connected
from mhstp_ros.ros.supervisor import ChildSpec, Supervisor

#: Stamp of the first bench frame (1 s: ROS treats time 0 as unset).
BENCH_START_NS = 1_000_000_000
#: Node names that must be visible before a run starts.
GRAPH_NODES = ('skeleton_adapter', 'mhstp_features', 'segmenter', 'action_classifier',
               'danger_alert')
#: Decision reasons that a frame triggers (the others: gap, forget, flush).
FRAME_TRIGGERED = ('neutral', 'max_run')
#: The topics between the stages, upstream first, and the stage that publishes each;
#: ``actions`` (the classifier) follows them.
STAGE_TRACE = (('skeletons', 'adapter'), ('short_mhstp', 'features'),
               ('labelled_mhstp', 'segmenter'))
#: (node, diagnostics key, least count): the peers each stage node must report matched
#: (paired by DDS, its ``publishers TOPIC`` / ``subscribers TOPIC`` values) before frames
#: flow; the probe's stage tracing adds one subscriber to each traced topic.
MATCHED_PEERS = (
    ('/skeleton_adapter', 'publishers /body_tracking_data', 1),
    ('/skeleton_adapter', 'subscribers /skeletons', 1),
    ('/mhstp_features', 'publishers /skeletons', 1),
    ('/mhstp_features', 'subscribers /short_mhstp', 1),
    ('/segmenter', 'publishers /short_mhstp', 1),
    ('/segmenter', 'subscribers /labelled_mhstp', 1),
    ('/action_classifier', 'publishers /labelled_mhstp', 1),
    ('/action_classifier', 'subscribers /actions', 2),      # danger_alert, the probe
    ('/danger_alert', 'publishers /actions', 1),
)
#: Byte offset of the body id in a window cloud's points (msg_adapters.short_mhstp layout).
_BODY_OFFSET = 24

_RELIABLE = dict(reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE,
                 history=HistoryPolicy.KEEP_LAST)


@dataclass(frozen=True)
class BenchStream:
    """The frames of one run: ``stamps_ns`` (F,), ``positions`` (F, N, 20, 3), body ids (N,)."""

    stamps_ns: np.ndarray
    positions: np.ndarray
    body_ids: tuple[int, ...]


def make_stream(sequences: Sequence[np.ndarray], n_bodies: int, n_frames: int,
                rate_hz: float) -> BenchStream:
    """``n_bodies`` offset replicas of the concatenated ``sequences`` ((T_i, 20, 3) each)."""
    if n_bodies < 1 or n_frames < 1 or not sequences:
        raise ValueError('need at least one body, one frame and one sequence')
    stream = np.concatenate([np.asarray(s, dtype=np.float64) for s in sequences])
    length = len(stream)
    index = (np.arange(n_frames)[:, None]
             + (np.arange(n_bodies) * length) // n_bodies) % length
    stamps = BENCH_START_NS + np.rint(np.arange(n_frames) * 1e9 / rate_hz).astype(np.int64)
    return BenchStream(stamps, stream[index], tuple(range(1, n_bodies + 1)))


def serialise_stream(stream: BenchStream) -> list[bytes]:
    """CDR bytes of one canonical ``MarkerArray`` per frame (``camera_link``)."""
    typestore = jazzy_typestore()
    builder = MarkerArrayBuilder.for_rosbags(typestore)
    out = []
    for stamp, frame in zip(stream.stamps_ns.tolist(), stream.positions, strict=True):
        msg = builder.build(stamp, dict(zip(stream.body_ids, frame, strict=True)))
        out.append(bytes(typestore.serialize_cdr(msg, MARKER_ARRAY)))
    return out


def _key(body: int, label: str, t: float) -> tuple[int, str, int]:
    return int(body), str(label), round(float(t) * 1e6)   # t to the microsecond


def is_frame_triggered(reason: str) -> bool:
    """True for a decision a frame triggered (see the module docstring)."""
    return str(reason).startswith(FRAME_TRIGGERED)


def expected_decisions(recognizer: OnlineRecognizer,
                       stream: BenchStream) -> set[tuple[int, str, int]]:
    """``(body, label, t_decided in us)`` of every frame-triggered decision of the pure core."""
    session = RecognitionSession(recognizer)
    out = set()
    for stamp, frame in zip(stream.stamps_ns.tolist(), stream.positions, strict=True):
        for body, pos in zip(stream.body_ids, frame, strict=True):
            for d in session.push(body, stamp * 1e-9, pos):
                if is_frame_triggered(d.reason):
                    out.add(_key(d.body, d.label, d.t_decided))
    return out


@dataclass
class RunResult:
    """What one run measured (latencies in ms)."""

    mode: str
    n_bodies: int
    n_frames: int
    rate_hz: float
    latencies_ms: list[float] = field(default_factory=list)
    n_expected: int = 0
    n_matched: int = 0
    n_missing: int = 0
    n_extra: int = 0
    dropped_frames: int = 0
    publish_late_ms: float = 0.0
    error: str = ''
    max_p99_s: float = 0.5
    #: (body, label, t_decided in us) the pure core decided and the graph did not, and back
    missing: list[tuple[int, str, int]] = field(default_factory=list)
    extra: list[tuple[int, str, int]] = field(default_factory=list)
    #: with stage tracing: stage -> ms from the triggering frame's publication until that
    #: stage's message of the frame (and body) arrived, one per matched decision
    stages_ms: dict[str, list[float]] = field(default_factory=dict)

    def percentile(self, q: float) -> float:
        """Latency percentile (ms); NaN without a matched decision."""
        return float(np.percentile(self.latencies_ms, q)) if self.latencies_ms else np.nan

    @property
    def sustained(self) -> bool:
        """No decision lost or changed, no dropped frame, no growing backlog."""
        return (not self.error and self.n_missing == 0 and self.n_extra == 0
                and self.dropped_frames == 0 and self.n_matched > 0
                and self.percentile(99) < self.max_p99_s * 1e3)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary."""
        return {'mode': self.mode, 'bodies': self.n_bodies, 'frames': self.n_frames,
                'rate_hz': self.rate_hz, 'p50_ms': self.percentile(50),
                'p99_ms': self.percentile(99), 'n_latencies': len(self.latencies_ms),
                'expected': self.n_expected, 'matched': self.n_matched,
                'missing': self.n_missing, 'extra': self.n_extra,
                'dropped_frames': self.dropped_frames,
                'publish_late_ms_max': self.publish_late_ms, 'sustained': self.sustained,
                'error': self.error, 'missing_decisions': self.missing,
                'extra_decisions': self.extra,
                'stages_ms': {k: {'p50': float(np.percentile(v, 50)),
                                  'p99': float(np.percentile(v, 99)), 'n': len(v)}
                              for k, v in self.stages_ms.items() if v}}


class BenchProbe(Node):
    """Publishes the frames and records the actions and the nodes' dropped-frame counts."""

    def __init__(self, *, trace_stages: bool = False) -> None:
        super().__init__('mhstp_bench_probe')
        #: topic -> {(stamp in us, body or -1): monotonic time the first such message came}
        self.arrivals: dict[str, dict[tuple[int, int], float]] = {}
        if trace_stages:
            for topic, _ in STAGE_TRACE:
                self.arrivals[topic] = {}
                self.create_subscription(
                    PointCloud2, topic, lambda msg, t=topic: self.on_stage(t, msg),
                    QoSProfile(depth=1000, **_RELIABLE))
        self.pub = self.create_publisher(MarkerArray, 'body_tracking_data',
                                         QoSProfile(depth=50, **_RELIABLE))
        self.actions: list[tuple[float, dict]] = []
        self.dropped: dict[str, int] = {}
        #: status name -> the values of its last /diagnostics status
        self.status: dict[str, dict[str, str]] = {}
        self.counting = False
        self._lock = threading.Lock()
        self.create_subscription(String, 'actions', self.on_action,
                                 QoSProfile(depth=1000, **_RELIABLE))
        self.create_subscription(DiagnosticArray, '/diagnostics', self.on_diagnostics, 100)

    def on_action(self, msg: String) -> None:
        now = time.monotonic()
        try:
            d = json.loads(msg.data)
        except json.JSONDecodeError:
            d = {'label': '?', 'reason': 'unreadable'}
        if d.get('provisional'):
            return                    # an early warning, not a decided action
        with self._lock:
            self.actions.append((now, d))

    def on_stage(self, topic: str, msg: PointCloud2) -> None:
        now = time.monotonic()
        stamp = msg.header.stamp
        key = round(stamp.sec * 1e6 + stamp.nanosec / 1000)
        body = -1
        if topic != 'skeletons' and len(msg.data) >= _BODY_OFFSET + 4:
            body = int.from_bytes(bytes(msg.data[_BODY_OFFSET:_BODY_OFFSET + 4]), 'little')
        with self._lock:
            self.arrivals[topic].setdefault((key, body), now)

    def on_diagnostics(self, msg: DiagnosticArray) -> None:
        with self._lock:
            for status in msg.status:
                self.status[status.name] = {kv.key: kv.value for kv in status.values}
        if not self.counting:
            return
        for status in msg.status:
            for kv in status.values:
                if kv.key == 'dropped_frames' and kv.value.isdigit() and int(kv.value):
                    with self._lock:
                        self.dropped[status.name] = (self.dropped.get(status.name, 0)
                                                     + int(kv.value))

    def graph_ready(self) -> bool:
        """Every stage node is visible, the adapter subscribes and every stage link holds."""
        names = set(self.get_node_names())
        # a traced stage topic has the probe as a subscriber besides its stage node
        traced = all(self.count_subscribers(t) >= 2 for t in self.arrivals)
        return (all(n in names for n in GRAPH_NODES) and self.pub.get_subscription_count() > 0
                and traced and stages_connected(self, action_listeners=2)
                and self.outputs_matched())

    def outputs_matched(self) -> bool:
        """Every stage node reported its input and output paired with their peers.

        Seeing a subscriber on the graph is not enough: the publishing node's participant
        may not have paired with it yet, and the volatile stage topics drop what is sent
        before (the first windows of the stream, so the first run would differ).
        """
        with self._lock:
            status = dict(self.status)
        for node, key, need in MATCHED_PEERS:
            traced = key.startswith('subscribers ') and key.split('/', 1)[1] in self.arrivals
            need += 1 if traced else 0
            value = status.get(node, {}).get(key)
            if value is None or not value.isdigit() or int(value) < need:
                return False
        return True


def run_once(specs: Sequence[ChildSpec], env: Mapping[str, str], *, mode: str,
             stream: BenchStream, frames: Sequence[bytes], expected: set, rate_hz: float,
             log: TextIO, ready_timeout_s: float = 90.0, drain_s: float = 5.0,
             max_p99_s: float = 0.5, trace_stages: bool = False) -> RunResult:
    """Start the graph, publish ``frames`` at ``rate_hz``, compare with ``expected``, stop.

    ``trace_stages``: also time each stage's message of the triggering frames (see the
    module docstring).
    """
    result = RunResult(mode, len(stream.body_ids), len(frames), rate_hz,
                       n_expected=len(expected), max_p99_s=max_p99_s)
    sup = Supervisor(specs, env=env, out=log, err=log, max_restarts=0, stop_timeout_s=10.0)
    sup_code: list[int] = []
    sup_thread = threading.Thread(target=lambda: sup_code.append(sup.run()), daemon=True)
    probe = BenchProbe(trace_stages=trace_stages)
    executor = SingleThreadedExecutor()   # the probe's own: the same whatever the graph runs
    executor.add_node(probe)
    spin = threading.Thread(target=executor.spin, daemon=True)
    sup_thread.start()
    spin.start()
    try:
        deadline = time.monotonic() + ready_timeout_s
        while not probe.graph_ready():
            if sup_code or time.monotonic() > deadline:
                result.error = ('the graph stopped before it was ready' if sup_code
                                else f'graph not ready within {ready_timeout_s:g} s')
                return result
            time.sleep(0.1)
        time.sleep(1.0)  # the other subscriptions match too
        probe.counting = True
        published = np.empty(len(frames))
        period = 1.0 / rate_hz
        t0 = time.monotonic() + 0.1
        late = 0.0
        for i, raw in enumerate(frames):
            target = t0 + i * period
            wait = target - time.monotonic()
            if wait > 0:
                time.sleep(wait)
            published[i] = time.monotonic()
            late = max(late, published[i] - target)
            probe.pub.publish(raw)
        result.publish_late_ms = late * 1e3
        end = time.monotonic() + drain_s
        while time.monotonic() < end and _n_frame_triggered(probe) < len(expected):
            time.sleep(0.05)
        time.sleep(0.5)
        probe.counting = False
        _score(result, probe, stream, published, expected)
        return result
    finally:
        sup.request_stop()
        sup_thread.join(60)
        executor.shutdown()
        spin.join(10)
        probe.destroy_node()


def _n_frame_triggered(probe: BenchProbe) -> int:
    with probe._lock:
        return sum(is_frame_triggered(d.get('reason', '')) for _, d in probe.actions)


def _score(result: RunResult, probe: BenchProbe, stream: BenchStream, published: np.ndarray,
           expected: set) -> None:
    by_stamp = {round(int(s) / 1000): i for i, s in enumerate(stream.stamps_ns.tolist())}
    with probe._lock:
        actions = list(probe.actions)
        result.dropped_frames = sum(probe.dropped.values())
        arrivals = {t: dict(a) for t, a in probe.arrivals.items()}
    got = set()
    for received, d in actions:
        t = d.get('t_decided')
        if not is_frame_triggered(d.get('reason', '')) or not isinstance(t, (int, float)):
            continue
        key = _key(d.get('body', -1), d.get('label', '?'), t)
        got.add(key)
        i = by_stamp.get(key[2])
        if i is not None:
            result.latencies_ms.append((received - published[i]) * 1e3)
            if key in expected:
                _trace(result, arrivals, key, published[i], received)
    result.n_matched = len(got & expected)
    result.missing = sorted(expected - got)
    result.extra = sorted(got - expected)
    result.n_missing = len(result.missing)
    result.n_extra = len(result.extra)


def _trace(result: RunResult, arrivals: Mapping[str, Mapping[tuple[int, int], float]],
           key: tuple[int, str, int], published: float, received: float) -> None:
    """Per-stage times of one decision (only when every stage's message was seen)."""
    if not arrivals:
        return
    body, _, stamp = key
    times = {}
    for topic, stage in STAGE_TRACE:
        seen = arrivals[topic].get((stamp, -1 if topic == 'skeletons' else body))
        if seen is None:
            return
        times[stage] = (seen - published) * 1e3
    times['classifier'] = (received - published) * 1e3
    for stage, ms in times.items():
        result.stages_ms.setdefault(stage, []).append(ms)


def format_stages(result: RunResult) -> str:
    """One line: ms from publication to each stage's message, p50 / p99."""
    if not result.stages_ms:
        return f'{result.mode:<9} {result.n_bodies:>6}  stages: not traced'
    parts = [f'{stage} {np.percentile(v, 50):.1f} / {np.percentile(v, 99):.1f}'
             for stage, v in result.stages_ms.items()]
    n = len(next(iter(result.stages_ms.values())))
    return (f'{result.mode:<9} {result.n_bodies:>6}  ms after publication, p50 / p99 '
            f'({n} decisions): ' + ', '.join(parts))


def format_results(results: Sequence[RunResult]) -> str:
    """The table ``mhstp bench ros`` prints, then the largest sustained body counts."""
    lines = [f'{"mode":<9} {"bodies":>6} {"p50 ms":>8} {"p99 ms":>8} {"n":>4} '
             f'{"expected":>8} {"missing":>7} {"extra":>5} {"dropped":>7}  sustained']
    for r in results:
        lines.append(f'{r.mode:<9} {r.n_bodies:>6} {r.percentile(50):>8.1f} '
                     f'{r.percentile(99):>8.1f} {len(r.latencies_ms):>4} {r.n_expected:>8} '
                     f'{r.n_missing:>7} {r.n_extra:>5} {r.dropped_frames:>7}  '
                     f'{"yes" if r.sustained else "NO"}'
                     + (f'  ({r.error})' if r.error else ''))
    for mode in dict.fromkeys(r.mode for r in results):
        best = largest_sustained([r for r in results if r.mode == mode])
        lines.append(f'{mode}: largest number of bodies sustained at '
                     f'{results[0].rate_hz:g} Hz with no message dropped: '
                     + (str(best) if best else 'none of those tried'))
    return '\n'.join(lines)


def largest_sustained(results: Sequence[RunResult]) -> int:
    """Largest body count sustained such that every smaller one tried was sustained too."""
    best = 0
    for r in sorted(results, key=lambda r: r.n_bodies):
        if not r.sustained:
            break
        best = r.n_bodies
    return best


def write_json(results: Sequence[RunResult], path: str | Path) -> None:
    """The results as a JSON list (one object per run)."""
    Path(path).write_text(json.dumps([r.to_dict() for r in results], indent=1,
                                     default=float) + '\n')


def init() -> None:
    """``rclpy.init`` for the probe (discovery must already be isolated)."""
    if not rclpy.ok():
        rclpy.init()


def shutdown() -> None:
    """``rclpy.try_shutdown``."""
    rclpy.try_shutdown()
