"""The stage-node graph as real processes over DDS (loopback): actions, alerts, bad input.

A small online model is trained on real KARD recordings (4 actions, 4 subjects); a test
node publishes held-out real recordings as canonical ``MarkerArray`` messages on
``body_tracking_data`` (``skeleton_adapter`` with ``driver:=canonical``) and reads what the
graph publishes: composed (``mhstp_pipeline``, one process) and separate (one process per
stage node). Malformed messages are sent in between: the adapter must reject and count them
on ``/diagnostics`` while the graph keeps recognising.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import e2e_support as e2e
import numpy as np
import pytest
from floors import check

pytestmark = [pytest.mark.ros, pytest.mark.dataset, pytest.mark.slow]

LABELS = ('bend', 'hand_clap', 'walk', 'drink')
#: Stage modules of the separate-process graph, upstream first.
STAGE_MODULES = ('skeleton_adapter', 'features_node', 'segmenter_node', 'classifier_node',
                 'danger_alert_node')


@pytest.fixture(scope='module')
def kard(datasets):
    from mhstp_ros.io.datasets import load_dataset
    return load_dataset(f'kard:{datasets / "KARD"}')


@pytest.fixture(scope='module')
def model_path(kard, tmp_path_factory):
    from mhstp_ros.online.config import GraphConfig, OnlineConfig
    from mhstp_ros.online.recognizer import OnlineRecognizer
    train = [s for s in kard.samples if s.label in LABELS and s.subject in {'1', '3', '5', '7'}]
    path = tmp_path_factory.mktemp('model') / 'small.npz'
    OnlineRecognizer(OnlineConfig(graph=GraphConfig(n_poses=12))).fit(train).save(path)
    return path


@pytest.fixture()
def ros_node():
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    ctx = Context()
    rclpy.init(context=ctx)
    node = Node('pipeline_test_peer', context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    yield node, executor
    executor.shutdown()
    node.destroy_node()
    rclpy.shutdown(context=ctx)


def _spin_until(executor, predicate, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
        if predicate():
            return True
    return False


def _ros_args(model_path, danger_labels, body_timeout_s: float) -> list[str]:
    return ['--ros-args', '-p', 'driver:=canonical', '-p', f'model_path:={model_path}',
            '-p', 'danger_labels:=[' + ','.join(danger_labels) + ']',
            '-p', 'diagnostics_period_s:=0.2', '-p', f'body_timeout_s:={body_timeout_s}']


def _start_graph(model_path, danger_labels, *, composed: bool, body_timeout_s: float
                 ) -> list[subprocess.Popen]:
    """The graph as one process (composed) or five (loopback env inherited from conftest)."""
    args = _ros_args(model_path, danger_labels, body_timeout_s)
    modules = ('pipeline',) if composed else STAGE_MODULES
    return [subprocess.Popen([sys.executable, '-m', f'mhstp_ros.ros.{m}', *args],
                             env=dict(os.environ), stdout=subprocess.PIPE,
                             stderr=subprocess.STDOUT, text=True) for m in modules]


def _stop(procs: list[subprocess.Popen], sig: int = signal.SIGTERM) -> list[str]:
    """Signal every process (upstream first), wait, return their output."""
    for p in procs:
        if p.poll() is None:
            p.send_signal(sig)
    outs = []
    for p in procs:
        try:
            out, _ = p.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            p.kill()                      # never leave it subscribed for the next tests
            out, _ = p.communicate(timeout=20)
            out = f'did not exit within 30 s of signal {sig}:\n{out}'
        outs.append(out)
    return outs


def _connected(node, executor, procs, *, actions_readers: int):
    """A skeleton publisher the graph is subscribed to end to end, and /diagnostics.

    ``actions_readers``: subscribers of ``actions`` to wait for (danger_alert, the test).
    """
    from diagnostic_msgs.msg import DiagnosticArray
    from visualization_msgs.msg import MarkerArray

    from mhstp_ros.ros.node_support import SKELETONS_QOS

    diags = []
    node.create_subscription(DiagnosticArray, '/diagnostics', diags.append, 50)
    pub = node.create_publisher(MarkerArray, 'body_tracking_data', SKELETONS_QOS)

    def up() -> bool:
        return (pub.get_subscription_count() > 0
                and node.count_subscribers('skeletons') > 0
                and node.count_subscribers('short_mhstp') > 0
                and node.count_subscribers('labelled_mhstp') > 0
                and node.count_publishers('alerts') > 0
                and node.count_subscribers('actions') >= actions_readers)

    if not _spin_until(executor, up, 120):
        outs = _stop(procs)
        raise AssertionError(f'graph did not come up within 120 s (exit codes '
                             f'{[p.returncode for p in procs]}); output:\n' + '\n'.join(outs))
    _spin_until(executor, lambda: False, 1.0)  # let the graph's own endpoints match
    return pub, diags


def _status_values(diags, name: str) -> list[dict[str, str]]:
    return [{kv.key: kv.value for kv in s.values} for d in diags for s in d.status
            if s.name == name]


@pytest.mark.parametrize('composed', [True, False], ids=['composed', 'separate'])
def test_graph_publishes_actions_and_alerts_and_survives_bad_input(
        kard, model_path, ros_node, composed):
    from std_msgs.msg import String
    from visualization_msgs.msg import Marker, MarkerArray

    from mhstp_ros.msg_adapters.body_markers import MarkerArrayBuilder
    from mhstp_ros.ros.node_support import ACTIONS_QOS, ALERTS_QOS

    assert os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    node, executor = ros_node
    procs = _start_graph(model_path, LABELS, composed=composed, body_timeout_s=0.5)
    actions, alerts = [], []   # every decision is an alert
    node.create_subscription(String, 'actions', lambda m: actions.append(json.loads(m.data)),
                             ACTIONS_QOS)
    node.create_subscription(String, 'alerts', lambda m: alerts.append(json.loads(m.data)),
                             ALERTS_QOS)
    try:
        pub, diags = _connected(node, executor, procs, actions_readers=2)
        builder = MarkerArrayBuilder.for_rclpy()
        test = [s for s in kard.samples if s.label in LABELS and s.subject == '2'][:4]
        t_offset = 0.0
        n_sent = 0
        for k, sample in enumerate(test):
            seq = sample.skeleton
            for t, pos in zip(seq.times, seq.positions, strict=True):
                pub.publish(builder.build(int((t + t_offset) * 1e9), {0: pos}))
                n_sent += 1
                executor.spin_once(timeout_sec=0.0)
                time.sleep(1 / 30)  # a driver's rate
            if k == 1:  # malformed: a joint index that does not exist, then a NaN position
                bad = MarkerArray(markers=[Marker(id=57)])
                bad.markers[0].header.frame_id = 'camera_link'
                pub.publish(bad)
                nan = builder.build(int((t + t_offset) * 1e9), {0: pos})
                nan.markers[0].pose.position.x = float('nan')
                pub.publish(nan)
                n_sent += 2
            t_offset += seq.times[-1] + 2.0
        assert _spin_until(executor, lambda: len(actions) >= len(test), 60), \
            f'only {len(actions)} actions for {len(test)} recordings'
        assert _spin_until(executor, lambda: len(alerts) >= len(
            [a for a in actions if a['label'] != 'unknown']), 10)

        def counted() -> bool:  # cumulative: a period's status may be missed under load
            seen = _status_values(diags, '/skeleton_adapter')
            return any(int(v.get('total_rejected', 0)) >= 2 for v in seen)

        ok = _spin_until(executor, counted, 20)
        last = (_status_values(diags, '/skeleton_adapter') or [{}])[-1]
        assert ok, (
            f'{n_sent} sent; adapter: ' + ', '.join(f'{k}={last.get(k)}' for k in (
                'total_inputs', 'total_rejected', 'dropped_frames', 'seconds_since_input')))
    finally:
        outs = _stop(procs)
    assert not (failed := e2e.exit_failures(procs, outs)), failed
    assert all(a['label'] in LABELS + ('unknown',) for a in actions)
    assert sorted(e2e.alert_view(a) for a in actions if a['label'] != 'unknown') == \
        e2e.raised_alerts(a for a in alerts if a['label'] != 'unknown')
    for a in actions:
        assert a['t_start'] <= a['t_end'] <= a['t_decided'] + 1e-9
        assert 0.0 <= a['confidence'] <= 1.0 and a['stage'] in (1, 2)
    # the adapter's log lines name what was wrong
    assert 'marker id 57' in outs[0] and 'non-finite position' in outs[0], outs[0]
    correct = np.mean([_truth_of(a, test) == a['label'] for a in actions])
    print(f'kard: {"composed" if composed else "separate"} graph accuracy {correct:.3f} '
          f'({len(actions)} actions)')
    check('ros.kard.node_accuracy', correct)


def _truth_of(action: dict, test: list) -> str:
    """Label of the recording whose (offset) time span contains the action's start."""
    t_offset = 0.0
    for sample in test:
        t0, t1 = sample.skeleton.times[0] + t_offset, sample.skeleton.times[-1] + t_offset
        if t0 - 1.0 <= action['t_start'] <= t1 + 1.0:
            return sample.label
        t_offset += sample.skeleton.times[-1] + 2.0
    return ''


def test_pending_action_is_decided_and_published_at_shutdown(kard, model_path, ros_node):
    """Ctrl-C with a run still pending: the composed graph decides it before exiting
    (stages shut down upstream first with the ROS context still valid)."""
    from diagnostic_msgs.msg import DiagnosticArray  # noqa: F401 - message type loaded

    from mhstp_ros.msg_adapters.body_markers import MarkerArrayBuilder

    node, executor = ros_node
    procs = _start_graph(model_path, ['bend'], composed=True, body_timeout_s=60.0)
    try:
        pub, diags = _connected(node, executor, procs, actions_readers=1)
        builder = MarkerArrayBuilder.for_rclpy()
        sample = next(s for s in kard.samples if s.label == 'bend' and s.subject == '2')
        seq = sample.skeleton
        cut = int(0.6 * len(seq.times))      # stop in the middle of the action
        for i, (t, pos) in enumerate(zip(seq.times[:cut], seq.positions[:cut], strict=True)):
            pub.publish(builder.build(int(t * 1e9), {0: pos}))
            executor.spin_once(timeout_sec=0.0)
            time.sleep(0.002)
            if i % 20 == 19:
                # pace by the features node's own count: a reliable KEEP_LAST(50) writer
                # overwrites samples a reader still starting up has not acknowledged
                assert _spin_until(executor, lambda n=i + 1: any(
                    int(v.get('total_inputs', 0)) >= n
                    for v in _status_values(diags, '/mhstp_features')), 30), f'stalled at {i}'
        # a frame going back in time: counted by the features node under the core's reason
        pub.publish(builder.build(int(seq.times[0] * 1e9), {0: seq.positions[0]}))
        assert _spin_until(executor, lambda: any(
            any('time_backwards' in k for k in v)
            for v in _status_values(diags, '/mhstp_features')), 30)
        out = _stop(procs, signal.SIGINT)[0]
    finally:
        _stop(procs)
    assert procs[0].returncode == 0, out
    decided = [json.loads(line[line.index('{'):]) for line in out.splitlines()
               if 'action {' in line]
    assert [d['reason'].split('+')[0] for d in decided] == ['flush'], out
    assert sum('ALERT {' in line for line in out.splitlines()) == 1, out


def test_a_core_error_while_deciding_is_counted_and_the_classifier_keeps_serving(
        kard, model_path):
    """An unexpected exception inside the decision (simulated) is counted, never fatal."""
    import rclpy
    from rclpy.context import Context
    from rclpy.parameter import Parameter

    from mhstp_ros.ros.classifier_node import ClassifierNode

    ctx = Context()
    rclpy.init(context=ctx)
    node = ClassifierNode(context=ctx, parameter_overrides=[
        Parameter('model_path', Parameter.Type.STRING, str(model_path)),
        Parameter('danger_labels', Parameter.Type.STRING_ARRAY, ['bend'])])
    try:
        real = node.decider.recognizer.decide

        def broken(*args, **kwargs):
            raise RuntimeError('simulated core bug')

        sent = []
        node.pub.publish = sent.append
        runs = _one_run(kard, model_path)
        node.decider.recognizer.decide = broken
        node._decide(runs)
        report = node.diag.publish()
        assert report.values['rejected: internal_error'] == '1' and sent == []
        node.decider.recognizer.decide = real
        node._decide(runs)
        assert len(sent) == 1
    finally:
        node.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=ctx)


def _one_run(kard, model_path) -> list:
    """The runs a real held-out 'bend' recording ends, through the pure feeds."""
    from mhstp_ros.online.feeds import SegmentFeed, WindowFeed
    from mhstp_ros.online.recognizer import OnlineRecognizer

    rec = OnlineRecognizer.load(model_path)
    windows, segments = WindowFeed(rec), SegmentFeed(rec)
    sample = next(s for s in kard.samples if s.label == 'bend' and s.subject == '2')
    runs = []
    seq = sample.skeleton
    for t, pos in zip(seq.times, seq.positions, strict=True):
        for m in windows.push(0, float(t), pos):
            runs += segments.feed(m)[0]
    for m in windows.flush(float(seq.times[-1])):
        runs += segments.feed(m)[0]
    assert runs
    return runs[:1]


def test_novelty_parameter_overrides_the_model_and_refuses_a_bad_value(model_path):
    import rclpy
    from rclpy.context import Context
    from rclpy.parameter import Parameter

    from mhstp_ros.ros.classifier_node import ClassifierNode
    from mhstp_ros.ros.node_support import ParameterError

    def params(novelty, quantile=-1.0):
        return [Parameter('model_path', Parameter.Type.STRING, str(model_path)),
                Parameter('novelty', Parameter.Type.STRING, novelty),
                Parameter('novelty_quantile', Parameter.Type.DOUBLE, quantile),
                Parameter('danger_labels', Parameter.Type.STRING_ARRAY, [])]

    ctx = Context()
    rclpy.init(context=ctx)
    try:
        node = ClassifierNode(context=ctx, parameter_overrides=params('model'))
        assert node.decider.recognizer.config.novelty.enabled is False
        node.shutdown()
        node.destroy_node()
        node = ClassifierNode(context=ctx, parameter_overrides=params('on', 0.2))
        rec = node.decider.recognizer
        novelty = rec.classifier_.novelty
        assert rec.config.novelty.enabled is True and rec.config.novelty.quantile == 0.2
        assert novelty.config == rec.config.novelty          # the stage that decides sees it
        assert len(novelty.ref_) > 0 and novelty.threshold() > novelty.threshold(0.01)
        node.shutdown()
        node.destroy_node()
        with pytest.raises(ParameterError, match="novelty:='maybe' is not allowed"):
            ClassifierNode(context=ctx, parameter_overrides=params('maybe'))
        with pytest.raises(ParameterError, match='novelty_quantile:=1.5 is not allowed'):
            ClassifierNode(context=ctx, parameter_overrides=params('on', 1.5))
    finally:
        rclpy.shutdown(context=ctx)
