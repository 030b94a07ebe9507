"""DangerAlertNode in-process (private rclpy context, the callback called directly).

Synthetic action messages (JSON as the classifier publishes it), labelled: the node only
routes labels, it computes nothing from skeletons.
"""

from __future__ import annotations

import json

import pytest
from rclpy.parameter import Parameter
from std_msgs.msg import String

from mhstp_ros.errors import ConfigError, ModelError
from mhstp_ros.ros import danger_alert_node
from mhstp_ros.ros.danger_alert_node import DangerAlertNode, parse_action
from mhstp_ros.ros.node_support import OK, WARN, ParameterError


def make_node(context, *params: Parameter) -> tuple[DangerAlertNode, list]:
    node = DangerAlertNode(context=context, parameter_overrides=list(params))
    sent: list = []
    node.alerts_pub.publish = sent.append  # capture what would go on `alerts`
    return node, sent


def labels(*names: str) -> Parameter:
    return Parameter('danger_labels', Parameter.Type.STRING_ARRAY, list(names))


def action(label: str, **extra) -> String:
    return String(data=json.dumps({'schema': 1, 'label': label, 'body': 1, 't_start': 1.0,
                                   't_end': 2.5, 'confidence': 0.9, **extra}))


def test_refuses_to_start_without_danger_labels(ros_context):
    with pytest.raises(ConfigError, match='danger_labels is not set') as info:
        DangerAlertNode(context=ros_context)
    assert '\n' not in str(info.value)


def test_danger_labels_must_be_a_list(ros_context):
    with pytest.raises(ParameterError, match="danger_labels:='bend'"):
        DangerAlertNode(context=ros_context, parameter_overrides=[
            Parameter('danger_labels', value='bend')])


def test_an_explicit_empty_list_runs_without_alerts(ros_context):
    node, sent = make_node(ros_context, labels())
    node.on_action(action('bend'))
    assert sent == [] and node.policy.danger_labels == frozenset()
    node.destroy_node()


def test_danger_actions_become_alerts_once_each(ros_context):
    node, sent = make_node(ros_context, labels('bend', 'sit_down'))
    for label in ('walk', 'bend', 'drink', 'sit_down', 'bend'):
        node.on_action(action(label))
    got = [json.loads(m.data) for m in sent]
    assert [a['label'] for a in got] == ['bend', 'sit_down', 'bend']
    assert all(a['danger'] is True and a['body'] == 1 for a in got)
    report = node.diag.publish()
    assert report.level == OK and report.values['total_outputs'] == '3'
    node.destroy_node()


def test_unknown_alerts_when_asked_or_when_the_rejected_class_is_dangerous(ros_context):
    node, sent = make_node(ros_context, labels('bend'))
    node.on_action(action('unknown', rejected_label='walk'))
    node.on_action(action('unknown', rejected_label='bend'))
    assert [json.loads(m.data)['rejected_label'] for m in sent] == ['bend']
    node.destroy_node()
    node, sent = make_node(ros_context, labels(), Parameter('alert_on_unknown', value=True))
    node.on_action(action('unknown'))
    assert len(sent) == 1
    node.destroy_node()


def test_malformed_actions_are_counted_by_reason_and_the_node_keeps_serving(ros_context):
    node, sent = make_node(ros_context, labels('bend'))
    for text in ('{not json', '[1, 2]', '{"schema": 1}', '{"schema": 7, "label": "bend"}'):
        node.on_action(String(data=text))
    node.on_action(action('bend'))
    assert len(sent) == 1
    report = node.diag.publish()
    assert report.level == WARN
    for reason in ('malformed_json', 'not_an_object', 'missing_label', 'unsupported_schema'):
        assert report.values[f'rejected: {reason}'] == '1'
    assert node.diag.publish().level == OK  # the next period has no rejection
    node.destroy_node()


def test_parse_action_keeps_the_fields():
    got, reason, _ = parse_action('{"label": "bend", "confidence": NaN}')
    assert reason == '' and got['label'] == 'bend'


def test_labels_are_checked_against_the_model_classes(ros_context, monkeypatch):
    monkeypatch.setattr(danger_alert_node, 'model_classes', lambda path: ['bend', 'walk'])
    with pytest.raises(ConfigError, match="'bnd'"):
        DangerAlertNode(context=ros_context, parameter_overrides=[
            labels('bnd'), Parameter('model_path', value='m.npz')])


def test_a_missing_model_file_is_a_model_error(ros_context, tmp_path):
    with pytest.raises(ModelError, match='not found'):
        DangerAlertNode(context=ros_context, parameter_overrides=[
            labels('bend'), Parameter('model_path', value=str(tmp_path / 'none.npz'))])
