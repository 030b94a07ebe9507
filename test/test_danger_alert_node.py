"""DangerAlertNode in-process (private rclpy context, the callback called directly).

Synthetic action messages (JSON as the classifier publishes it), labelled: the node only
routes labels, it computes nothing from skeletons.
"""

from __future__ import annotations

import json
import time

import pytest
from rclpy.parameter import Parameter
from std_msgs.msg import String

from mhstp_ros.errors import ConfigError, DataError, ModelError
from mhstp_ros.online.alert_records import encode_ack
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


# -- alert records, acknowledgement, escalation, journal ---------------------------------
def journal_param(path) -> Parameter:
    return Parameter('journal_path', value=str(path))


def records(sent: list) -> list[dict]:
    return [json.loads(m.data) for m in sent]


def test_alerts_are_records_with_id_sequence_source_and_stamps(ros_context, tmp_path):
    node, sent = make_node(ros_context, labels('bend'), journal_param(tmp_path / 'j.jsonl'),
                           Parameter('source_id', value='robot7'))
    node.on_action(action('bend', t_decided=2.8, stage=2, reason='neutral'))
    node.on_action(action('bend', body=2))
    a, b = records(sent)
    assert a['id'] != b['id'] and (a['seq'], b['seq']) == (1, 2)
    assert a['source_id'] == 'robot7' and a['schema'] == 1 and a['kind'] == 'alert'
    assert (a['state'], a['event'], a['severity'], a['resends']) == \
        ('raised', 'raised', 'high', 0)
    assert (a['t_start'], a['t_end'], a['t_decided'], a['stage']) == (1.0, 2.5, 2.8, 2)
    assert a['stamp'] > 0 and a['label'] == 'bend' and a['body'] == 1
    lines = (tmp_path / 'j.jsonl').read_text().splitlines()
    assert [json.loads(x)['id'] for x in lines] == [a['id'], b['id']]
    node.destroy_node()


def test_default_source_id_is_the_host_and_the_journal_is_under_the_state_dir(
        ros_context, private_state_dir):
    import socket

    node, sent = make_node(ros_context, labels('bend'))
    node.on_action(action('bend'))
    assert records(sent)[0]['source_id'] == socket.gethostname()
    assert node.journal.path.parent == private_state_dir / 'mhstp'
    node.destroy_node()


def test_an_ack_stops_escalation_and_a_malformed_ack_is_counted(ros_context, tmp_path):
    node, sent = make_node(ros_context, labels('bend'), journal_param(tmp_path / 'j.jsonl'),
                           Parameter('escalation_period_s', value=5.0))
    opened: list = []
    node.open_pub.publish = opened.append
    node.on_action(action('bend'))
    alert_id = records(sent)[0]['id']
    t0 = time.monotonic()
    node.escalate(t0 + 1.0)
    assert len(sent) == 1                                   # not due yet
    node.escalate(t0 + 6.0)
    assert records(sent)[-1]['event'] == 'resent' and records(sent)[-1]['resends'] == 1
    for bad in ('not json', json.dumps({'id': alert_id}), '{"id": "nope", "by": "n"}'):
        node.on_ack(String(data=bad))
    assert len(sent) == 2                                   # refused acks change nothing
    node.on_ack(String(data=encode_ack(alert_id, 'nurse')))
    last = records(sent)[-1]
    assert (last['id'], last['state'], last['acknowledged_by']) == \
        (alert_id, 'acknowledged', 'nurse')
    node.escalate(t0 + 60.0)
    assert len(sent) == 3                                   # acknowledged: no more re-sends
    assert json.loads(opened[-1].data)['alerts'] == []
    report = node.diag.publish()
    assert report.level == WARN
    for reason in ('ack_malformed_json', 'ack_missing_by', 'ack_unknown_id'):
        assert report.values[f'rejected: {reason}'] == '1'
    extra = node._diagnostic_values()                       # published with the report
    assert (extra['acks_total'], extra['resends_total'], extra['open_alerts']) == (1, 1, 0)
    node.destroy_node()


def test_a_restarted_node_republishes_open_alerts_and_continues(ros_context, tmp_path):
    path = tmp_path / 'j.jsonl'
    node, sent = make_node(ros_context, labels('bend'), journal_param(path))
    node.on_action(action('bend', body=1))
    node.on_action(action('bend', body=2))
    first, second = records(sent)
    node.on_ack(String(data=encode_ack(first['id'], 'nurse')))
    node.destroy_node()
    captured: list = []
    original = DangerAlertNode._publish

    def spy(self, record):
        captured.append(record)
        self.alerts_pub.publish = lambda msg: None
        original(self, record)

    try:
        DangerAlertNode._publish = spy
        again = DangerAlertNode(context=ros_context,
                                parameter_overrides=[labels('bend'), journal_param(path)])
    finally:
        DangerAlertNode._publish = original
    assert [(r.id, r.event) for r in captured] == [(second['id'], 'restored')]
    sent2: list = []
    again.alerts_pub.publish = sent2.append
    again.on_action(action('bend', body=3))
    assert records(sent2)[0]['seq'] == 3
    again.destroy_node()


def test_a_corrupt_journal_refuses_to_start_naming_the_file(ros_context, tmp_path):
    path = tmp_path / 'j.jsonl'
    path.write_text('{"kind": "alert"}\n{"kind": "alert"}\n')
    with pytest.raises(DataError, match='j.jsonl:1'):
        DangerAlertNode(context=ros_context,
                        parameter_overrides=[labels('bend'), journal_param(path)])


def test_an_alert_policy_sets_severity_and_is_checked(ros_context, tmp_path):
    policy = tmp_path / 'policy.yaml'
    policy.write_text('classes:\n  bend: {severity: critical, min_confidence: 0.95}\n')
    node, sent = make_node(ros_context, labels('bend'), journal_param(tmp_path / 'j.jsonl'),
                           Parameter('alert_policy', value=str(policy)))
    node.on_action(action('bend'))                          # confidence 0.9: still alerts
    assert records(sent)[0]['severity'] == 'low'
    node.destroy_node()
    policy.write_text('classes:\n  bnd: {severity: critical}\n')
    with pytest.raises(ConfigError, match='never alert'):
        DangerAlertNode(context=ros_context, parameter_overrides=[
            labels('bend'), journal_param(tmp_path / 'j.jsonl'),
            Parameter('alert_policy', value=str(policy))])


def test_a_torn_journal_line_is_skipped_and_the_node_starts(ros_context, tmp_path):
    path = tmp_path / 'j.jsonl'
    node, sent = make_node(ros_context, labels('bend'), journal_param(path))
    node.on_action(action('bend'))
    node.destroy_node()
    with open(path, 'a') as f:
        f.write('{"kind": "alert", "id": "cut sh')             # killed mid-write
    again = DangerAlertNode(context=ros_context,
                            parameter_overrides=[labels('bend'), journal_param(path)])
    assert [r.id for r in again.book.open_alerts()] == [records(sent)[0]['id']]
    assert again.journal.next_seq == 2 and 'cut sh' not in path.read_text()
    again.destroy_node()


def test_a_provisional_action_opens_a_suspected_alert_that_the_decision_settles(
        ros_context, tmp_path):
    node, sent = make_node(ros_context, labels('bend', 'sit_down'),
                           journal_param(tmp_path / 'j.jsonl'))
    node.on_action(action('walk', provisional=True, schema=2))      # not a danger class
    node.on_action(action('bend', provisional=True, schema=2, t_end=1.8))
    node.on_action(action('bend', schema=2, suspected_label='bend'))
    node.on_action(action('sit_down', provisional=True, schema=2, t_start=5.0))
    node.on_action(action('walk', schema=2, t_start=5.0, suspected_label='sit_down'))
    got = records(sent)
    assert [(a['label'], a['state'], a['event']) for a in got] == [
        ('bend', 'suspected', 'suspected'), ('bend', 'raised', 'confirmed'),
        ('sit_down', 'suspected', 'suspected'), ('sit_down', 'withdrawn', 'withdrawn')]
    assert got[0]['id'] == got[1]['id'] and got[2]['id'] == got[3]['id']
    assert [a.id for a in node.book.open_alerts()] == [got[0]['id']]
    node.destroy_node()


def test_provisional_and_suspected_fields_are_checked():
    ok, reason, _ = parse_action('{"schema": 2, "label": "bend", "provisional": true}')
    assert ok and not reason
    for text, why in (('{"schema": 2, "label": "bend", "provisional": "yes"}', 'bad_provisional'),
                      ('{"schema": 2, "label": "bend", "suspected_label": 3}', 'missing_label'),
                      ('{"schema": 3, "label": "bend"}', 'unsupported_schema')):
        assert parse_action(text)[1] == why
