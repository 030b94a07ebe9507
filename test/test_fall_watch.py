"""Fall alerts of danger_alert (FallWatch) in-process: SYNTHETIC falls as skeleton clouds.

The falls are SYNTHETIC (mhstp_ros.io.datasets.synthetic_falls): no real dataset has one.
"""

from __future__ import annotations

import json

import numpy as np
from rclpy.parameter import Parameter

from mhstp_ros.io.datasets.synthetic_falls import fall_scene
from mhstp_ros.msg_adapters.short_mhstp import CloudClasses
from mhstp_ros.msg_adapters.skeleton_cloud import encode_skeleton_cloud
from mhstp_ros.ros.danger_alert_node import DangerAlertNode
from mhstp_ros.ros.fall_watch import FALL_LABEL, FALL_STAGE


def make_node(context, tmp_path, *params: Parameter) -> tuple[DangerAlertNode, list]:
    node = DangerAlertNode(context=context, parameter_overrides=[
        Parameter('danger_labels', Parameter.Type.STRING_ARRAY, []),
        Parameter('journal_path', value=str(tmp_path / 'journal.jsonl')), *params])
    sent: list = []
    node.alerts_pub.publish = sent.append
    return node, sent


def feed(node: DangerAlertNode, times: np.ndarray, positions: np.ndarray, body: int = 4,
         start_ns: int = 5_000_000_000) -> None:
    classes = CloudClasses.for_rclpy()
    for t, p in zip(times, positions, strict=True):
        node.fall_watch.on_skeletons(
            encode_skeleton_cloud(start_ns + int(round(t * 1e9)), {body: p}, classes))


def test_a_fall_raises_one_alert_without_any_danger_label(ros_context, tmp_path):
    node, sent = make_node(ros_context, tmp_path)
    try:
        times, pos, t_floor = fall_scene('sideways', seed=5)
        feed(node, times, pos)
        alerts = [json.loads(m.data) for m in sent]
        assert [(a['label'], a['event'], a['body'], a['stage']) for a in alerts] == [
            (FALL_LABEL, 'raised', 4, FALL_STAGE)]
        a = alerts[0]
        assert a['reason'] == 'fall_rule:impact' and a['severity'] == 'high'
        assert 0.0 <= a['t_decided'] - (5.0 + t_floor) <= 1.0        # source stamps, s
        assert node.fall_watch.n_falls == 1 and node.diag.stats.totals['rejected'] == 0
    finally:
        node.destroy_node()


def test_a_body_lost_while_falling_is_a_fall_and_bad_clouds_are_counted(ros_context,
                                                                        tmp_path):
    node, sent = make_node(ros_context, tmp_path, Parameter('body_timeout_s', value=0.5))
    try:
        node.fall_watch.on_skeletons(object())                      # refused, counted
        times, pos, t_floor = fall_scene('backwards', seed=2)
        cut = int(np.searchsorted(times, t_floor - 0.1))
        feed(node, times[:cut], pos[:cut])
        assert sent == []
        node.fall_watch.received_at = {b: t - 1.0 for b, t in
                                       node.fall_watch.received_at.items()}
        node.fall_watch.on_timer()                                   # the body times out
        (alert,) = [json.loads(m.data) for m in sent]
        assert alert['label'] == FALL_LABEL and alert['reason'] == 'fall_rule:lost'
        assert node.diag.stats.totals['rejected'] == 1
    finally:
        node.destroy_node()


def test_fall_detection_can_be_turned_off(ros_context, tmp_path):
    node, _ = make_node(ros_context, tmp_path, Parameter('fall_detection', value=False))
    try:
        assert node.fall_watch is None
        assert not any(s.topic_name.endswith('skeletons') for s in node.subscriptions)
    finally:
        node.destroy_node()
