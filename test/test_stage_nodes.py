"""The stage nodes (mhstp_features, segmenter, action_classifier) on real KARD skeletons.

In process: the three node classes chained by their callbacks (each node's publisher
replaced by the next node's callback) decide as :class:`RecognitionSession` does, with a
bad body in some messages dropped and counted while the good body of the same message is
kept, the body timeout forgetting a body and shutdown flushing the rest. Over DDS: the three
nodes as separate processes on loopback, stopped upstream first, publish on ``actions`` the
labels and stamps the pure core decides on the same frames.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from ros_helpers import stop
from test_stage_feeds import two_body_stream

from mhstp_ros.ros.classifier_node import ACTIONS_SCHEMA

pytestmark = [pytest.mark.ros, pytest.mark.dataset, pytest.mark.slow]

KEEP = ('bend',)


class _Forward:
    """A publisher stand-in that hands each message to ``sink`` (callbacks of the next node)."""

    def __init__(self, sink, topic: str = 'stub'):
        self.sink = sink
        self.topic_name = topic

    def publish(self, msg) -> None:
        self.sink(msg)

    def wait_for_all_acked(self, timeout=None) -> bool:
        return True


def _stamped(frames):
    """Frames with their times as the nodes see them (ns stamps back in seconds)."""
    return [(int(round(t * 1e9)) * 1e-9, int(round(t * 1e9)), b, p) for t, b, p in frames]


def _expected(rec, frames, forget=(), flush=True, **early):
    session = rec.new_session(keep_short_labels=KEEP, **early)
    out = []
    for t, _, body, p in frames:
        out += session.push(body, t, p)
    for body in forget:
        out += session.forget(body)
    if flush:
        out += session.flush(frames[-1][0])
    return out


def _key(d) -> tuple:
    """What must agree: body, label, stage, stamps (decisions as objects or JSON)."""
    get = d.get if isinstance(d, dict) else lambda k: getattr(d, k)
    return (get('body'), get('label'), get('stage'), get('t_start'), get('t_end'),
            get('t_decided'), get('reason'))


def test_nodes_chained_in_process_decide_as_the_session(kard_stage_model, ros_context):
    from rclpy.parameter import Parameter

    from mhstp_ros.msg_adapters.skeleton_cloud import (
        CloudClasses,
        encode_skeleton_points,
        skeleton_points,
    )
    from mhstp_ros.ros.classifier_node import ClassifierNode
    from mhstp_ros.ros.features_node import FeaturesNode
    from mhstp_ros.ros.segmenter_node import SegmenterNode

    rec, path, held_out = kard_stage_model
    model = Parameter('model_path', Parameter.Type.STRING, str(path))
    features = FeaturesNode(context=ros_context, parameter_overrides=[model])
    segmenter = SegmenterNode(context=ros_context, parameter_overrides=[model])
    classifier = ClassifierNode(context=ros_context, parameter_overrides=[
        model, Parameter('danger_labels', Parameter.Type.STRING_ARRAY, list(KEEP))])
    actions, segments = [], []
    try:
        features.pub = _Forward(segmenter.on_window)
        segmenter.pub = _Forward(classifier.on_window)
        segmenter.events_pub = _Forward(lambda m: segments.append(json.loads(m.data)))
        classifier.pub = _Forward(lambda m: actions.append(json.loads(m.data)))

        frames = _stamped(two_body_stream(held_out[:8]))
        classes = CloudClasses.for_rclpy()
        for i, (_, ns, body, p) in enumerate(frames):
            bodies = {body: p}
            if i % 50 == 7:
                bodies[9] = p                 # a second body, made bad below
            pts = skeleton_points(bodies)
            if 9 in bodies:
                pts['py'][np.flatnonzero(pts['body'] == 9)[0]] = math.nan
            features.on_skeletons(encode_skeleton_points(ns, pts, classes))
        n_bad = sum(1 for i in range(len(frames)) if i % 50 == 7)
        report = features.diag.publish()
        assert report.values['rejected: non_finite'] == str(n_bad)
        assert 9 not in features.received_at and set(features.received_at) == {0, 5}
        # body 5 stops being received: the steady timer forgets it
        features.received_at[5] -= features.body_timeout_s + 1.0
        features.on_stale_timer()
        assert set(features.received_at) == {0}
        features.shutdown()                   # upstream first: flush events, then decide
        segmenter.shutdown()
        classifier.shutdown()
    finally:
        for node in (features, segmenter, classifier):
            node.destroy_node()
    expected = _expected(rec, frames, forget=(5,))
    assert len(expected) >= 4
    assert [_key(a) for a in actions] == [_key(d) for d in expected]
    assert all(a['schema'] == ACTIONS_SCHEMA for a in actions)
    assert all(a['danger'] == (a['label'] in KEEP or a['rejected_label'] in KEEP)
               for a in actions)
    assert {a['reason'].split('+')[0] for a in actions} >= {'forget', 'flush', 'gap'}
    ends = [s for s in segments if s['event'] == 'end']
    assert len(ends) >= len(actions)
    assert all(s['schema'] == 1 for s in segments)


def test_classifier_early_warning_publishes_as_the_session(kard_stage_model, ros_context):
    """With early_warning on, provisional actions come in order with the decisions."""
    from rclpy.parameter import Parameter

    from mhstp_ros.msg_adapters.skeleton_cloud import (
        CloudClasses,
        encode_skeleton_points,
        skeleton_points,
    )
    from mhstp_ros.online.early_warning import EarlySettings
    from mhstp_ros.ros.classifier_node import ClassifierNode
    from mhstp_ros.ros.features_node import FeaturesNode
    from mhstp_ros.ros.segmenter_node import SegmenterNode

    rec, path, held_out = kard_stage_model
    watch = ['bend', 'hand_clap']
    settings = EarlySettings('stage2', 0.5, 2, 2, 1)
    model = Parameter('model_path', Parameter.Type.STRING, str(path))
    features = FeaturesNode(context=ros_context, parameter_overrides=[model])
    segmenter = SegmenterNode(context=ros_context, parameter_overrides=[model])
    classifier = ClassifierNode(context=ros_context, parameter_overrides=[
        model, Parameter('danger_labels', Parameter.Type.STRING_ARRAY, watch),
        Parameter('early_warning', value=True), Parameter('early_scorer', value='stage2'),
        Parameter('early_threshold', value=0.5), Parameter('early_min_windows', value=2),
        Parameter('early_every', value=2), Parameter('early_agree', value=1)])
    actions = []
    try:
        features.pub = _Forward(segmenter.on_window)
        segmenter.pub = _Forward(classifier.on_window)
        segmenter.events_pub = _Forward(lambda m: None)
        classifier.pub = _Forward(lambda m: actions.append(json.loads(m.data)))
        frames = _stamped(two_body_stream(held_out[:8]))
        classes = CloudClasses.for_rclpy()
        for _, ns, body, p in frames:
            features.on_skeletons(encode_skeleton_points(ns, skeleton_points({body: p}),
                                                         classes))
        features.received_at[5] -= features.body_timeout_s + 1.0   # body 5 times out
        features.on_stale_timer()
        features.shutdown()
        segmenter.shutdown()
        classifier.shutdown()
    finally:
        for node in (features, segmenter, classifier):
            node.destroy_node()
    expected = _expected(rec, frames, forget=(5,), early=settings, early_labels=watch)
    key = lambda d: _key(d) + tuple(  # noqa: E731
        d[k] if isinstance(d, dict) else getattr(d, k)
        for k in ('provisional', 'suspected_label'))
    assert [key(a) for a in actions] == [key(d) for d in expected]
    early = [a for a in actions if a['provisional']]
    assert early and all(a['label'] in watch and a['danger'] for a in early)
    assert classifier.early.n_provisional == len(early)


def test_a_bad_labelled_window_is_refused_and_counted(kard_stage_model, ros_context):
    from rclpy.parameter import Parameter

    from mhstp_ros.core.stage_messages import GAP, WindowMessage
    from mhstp_ros.msg_adapters.short_mhstp import CloudClasses, encode_window_message
    from mhstp_ros.ros.classifier_node import ClassifierNode

    _, path, _ = kard_stage_model
    node = ClassifierNode(context=ros_context, parameter_overrides=[
        Parameter('model_path', Parameter.Type.STRING, str(path)),
        Parameter('danger_labels', Parameter.Type.STRING_ARRAY, [])])
    try:
        msg = encode_window_message(WindowMessage(GAP, 1, 2.0), CloudClasses.for_rclpy())
        msg.point_step = 60
        node.on_window(msg)
        node.on_window(encode_window_message(WindowMessage(GAP, 1, 2.0),
                                             CloudClasses.for_rclpy()))
        report = node.diag.publish()
        assert report.values['rejected: bad_labelled_mhstp'] == '1'
        assert report.level == 1 and 'bad_labelled_mhstp' in report.message
        assert node.diag.publish().level == 0          # the WARN clears the next period
    finally:
        node.shutdown()
        node.destroy_node()


def test_body_timeout_fires_on_the_steady_clock_without_input(kard_stage_model, ros_context):
    """No message arrives after the last frame: the steady timer still forgets the body."""
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from mhstp_ros.core.stage_messages import FORGET
    from mhstp_ros.msg_adapters.short_mhstp import decode_window_message
    from mhstp_ros.msg_adapters.skeleton_cloud import CloudClasses, encode_skeleton_cloud
    from mhstp_ros.ros.features_node import FeaturesNode

    rec, path, held_out = kard_stage_model
    node = FeaturesNode(context=ros_context, parameter_overrides=[
        Parameter('model_path', Parameter.Type.STRING, str(path)),
        Parameter('body_timeout_s', Parameter.Type.DOUBLE, 0.2),
        Parameter('use_sim_time', Parameter.Type.BOOL, True)])   # no /clock: ROS time stands
    sent = []
    node.pub = _Forward(sent.append)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    try:
        seq = held_out[0].skeleton
        classes = CloudClasses.for_rclpy()
        for t, p in zip(seq.times[:7], seq.positions[:7], strict=True):
            node.on_skeletons(encode_skeleton_cloud(int(round(t * 1e9)), {3: p}, classes))
        assert len(sent) == 1 and 3 in node.received_at
        deadline = time.monotonic() + 5.0
        while 3 in node.received_at and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
    finally:
        executor.shutdown()
        node.destroy_node()
    shapes = rec.windows_.grid_shapes()
    forget = decode_window_message(sent[-1], shapes)
    assert (forget.kind, forget.body) == (FORGET, 3)
    assert forget.t == int(round(seq.times[6] * 1e9)) * 1e-9   # the body's last frame


# -- separate processes over DDS ----------------------------------------------------------
def _start(module: str, model_path, *params: str) -> subprocess.Popen:
    args = [sys.executable, '-m', f'mhstp_ros.ros.{module}', '--ros-args',
            '-p', f'model_path:={model_path}', '-p', 'no_input_warn_s:=0.0']
    for p in params:
        args += ['-p', p]
    return subprocess.Popen(args, env=dict(os.environ), stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)


def _spin_until(executor, predicate, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.02)
        if predicate():
            return True
    return predicate()


def _sigterm(proc: subprocess.Popen, timeout: float = 30.0) -> str:
    proc.send_signal(signal.SIGTERM)
    out, _ = proc.communicate(timeout=timeout)
    return out


def test_separate_processes_publish_the_core_decisions(kard_stage_model, ros_context):
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from sensor_msgs.msg import PointCloud2
    from std_msgs.msg import String

    from mhstp_ros.msg_adapters.skeleton_cloud import CloudClasses, encode_skeleton_cloud
    from mhstp_ros.online.feeds import WindowFeed
    from mhstp_ros.ros.node_support import ACTIONS_QOS, EVENTS_QOS, MHSTP_QOS, SKELETONS_QOS

    assert os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    rec, path, held_out = kard_stage_model
    frames = _stamped(two_body_stream(held_out[:4], bodies=(0,)))
    frames = frames[:-int(0.4 * len(held_out[3].skeleton.times))]   # stop inside an action
    feed = WindowFeed(rec)          # how many short_mhstp messages each frame triggers
    n_out = np.cumsum([len(feed.push(b, t, p)) for t, _, b, p in frames])
    expected = _expected(rec, frames)

    procs = [_start('features_node', path, 'body_timeout_s:=60.0'),
             _start('segmenter_node', path),
             _start('classifier_node', path, 'danger_labels:=[bend]')]
    node = Node('stage_nodes_test_peer', context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    windows, actions, segments, outputs = [], [], [], {}
    node.create_subscription(PointCloud2, 'short_mhstp', windows.append, MHSTP_QOS)
    node.create_subscription(String, 'actions', lambda m: actions.append(json.loads(m.data)),
                             ACTIONS_QOS)
    node.create_subscription(String, 'segments',
                             lambda m: segments.append(json.loads(m.data)), EVENTS_QOS)
    pub = node.create_publisher(PointCloud2, 'skeletons', SKELETONS_QOS)
    try:
        ready = _spin_until(executor, lambda: (
            pub.get_subscription_count() >= 1
            and node.count_subscribers('short_mhstp') >= 2
            and node.count_subscribers('labelled_mhstp') >= 1
            and node.count_publishers('actions') >= 1), 90)
        assert ready, 'the stage nodes did not connect within 90 s: ' + \
            ' | '.join(f'exit {p.poll()}' for p in procs)
        classes = CloudClasses.for_rclpy()
        for i, (_, ns, body, p) in enumerate(frames):
            pub.publish(encode_skeleton_cloud(ns, {body: p}, classes))
            executor.spin_once(timeout_sec=0.0)
            if i % 20 == 19:   # pace by the features node's output (a reader queue of 50)
                assert _spin_until(executor, lambda k=i: len(windows) >= n_out[k], 30), \
                    f'features node stalled at frame {i}: {len(windows)} < {n_out[i]}'
        assert _spin_until(executor, lambda: len(windows) >= n_out[-1], 30)
        outputs['features'] = _sigterm(procs[0])          # upstream first: flush events
        assert _spin_until(executor, lambda: len(actions) >= len(expected), 60), \
            f'{len(actions)} actions of {len(expected)}'
        _spin_until(executor, lambda: False, 0.5)          # nothing more may arrive
        outputs['segmenter'] = _sigterm(procs[1])
        outputs['classifier'] = _sigterm(procs[2])
    finally:
        for p in procs:
            stop(p)
        executor.shutdown()
        node.destroy_node()
    for name, proc in zip(('features', 'segmenter', 'classifier'), procs, strict=True):
        assert proc.returncode == 0, f'{name} exit {proc.returncode}:\n{outputs.get(name)}'
    assert len(expected) >= 3
    assert [_key(a) for a in actions] == [_key(d) for d in expected]
    assert expected[-1].reason.startswith('flush')     # decided at shutdown
    assert all(a['schema'] == ACTIONS_SCHEMA for a in actions)
    ends = [s for s in segments if s['event'] == 'end']
    assert [(s['t_start'], s['t_end']) for s in ends][-1] == \
        (actions[-1]['t_start'], actions[-1]['t_end'])


def test_classifier_refuses_to_start_without_danger_labels(kard_stage_model, ros_context):
    """Its short-run rule keeps short dangerous motions: a missing list must not drop them."""
    from rclpy.parameter import Parameter

    from mhstp_ros.errors import ConfigError
    from mhstp_ros.ros.classifier_node import ClassifierNode

    _, path, _ = kard_stage_model
    with pytest.raises(ConfigError, match='danger_labels is not set'):
        ClassifierNode(context=ros_context, parameter_overrides=[
            Parameter('model_path', Parameter.Type.STRING, str(path))])
