"""``mhstp monitor`` against a real rclpy publisher process on loopback (own domain).

The publisher stands in for the graph: it publishes one alert before the monitor exists
(transient-local: the monitor must still print it), then, once the monitor's ``actions``
subscription is matched, one unreadable message and two actions.
"""

from __future__ import annotations

import io
import json
import subprocess
import sys
import textwrap

import pytest
from ros_helpers import stop, wait_for_line

from mhstp_ros.cli.main import main as cli_main
from mhstp_ros.errors import DataError
from mhstp_ros.ros.monitor import format_line

DECISION = {'body': 3, 'label': 'sit_down', 'confidence': 0.8712, 'stage': 2,
            't_start': 11.2, 't_end': 12.3, 't_decided': 12.5, 'margin': None,
            'n_windows': 9, 'stage1_label': 'unknown', 'reason': 'neutral+unknown',
            'familiarity': 0.9, 'rejected_label': '', 'danger': True, 'schema': 1}

PUBLISHER = textwrap.dedent("""
    import json, sys, time
    import rclpy
    from rclpy.node import Node
    from std_msgs.msg import String
    from mhstp_ros.ros.monitor import ACTIONS_QOS, ALERTS_QOS
    decision = json.loads(sys.argv[1])
    rclpy.init()
    node = Node('fake_graph', namespace=sys.argv[2])
    actions = node.create_publisher(String, 'actions', ACTIONS_QOS)
    alerts = node.create_publisher(String, 'alerts', ALERTS_QOS)
    alerts.publish(String(data=json.dumps(decision)))
    print('PUBLISHED ALERT', flush=True)
    deadline = time.monotonic() + 30
    while actions.get_subscription_count() == 0 and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
    actions.publish(String(data='not json'))
    for body, label in ((1, 'walk'), (2, 'bend')):
        actions.publish(String(data=json.dumps(dict(decision, body=body, label=label,
                                                    danger=False))))
    print('PUBLISHED ACTIONS', flush=True)
    while time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.1)
""")


def test_format_line():
    line = format_line(json.dumps(DECISION), alert=True, received=0.25)
    assert line.endswith('ALERT   t=12.500 s  body 3  sit_down  conf 0.87  stage 2  '
                         '(run 11.20-12.30 s, neutral+unknown)')
    plain = format_line(json.dumps(dict(DECISION, confidence=None)), alert=False)
    assert '  action  ' in plain and 'conf ?' in plain and 'ALERT' not in plain
    for bad in ('not json', '[1, 2]', '{"body": 1}'):
        with pytest.raises(DataError):
            format_line(bad, alert=False)


@pytest.mark.ros
def test_monitor_prints_latched_alert_and_actions(tmp_path):
    pub = subprocess.Popen([sys.executable, '-c', PUBLISHER, json.dumps(DECISION), '/robot1'],
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        wait_for_line(pub, 'PUBLISHED ALERT', 30)
        mon = subprocess.run(
            [sys.executable, '-m', 'mhstp_ros.cli.main', 'monitor', '--ns', 'robot1',
             '--count', '3', '--timeout', '30'], capture_output=True, text=True, timeout=60)
    finally:
        stop(pub)
    assert mon.returncode == 0, mon.stderr
    lines = mon.stdout.splitlines()
    assert len(lines) == 3
    alert = [ln for ln in lines if 'ALERT' in ln]
    assert len(alert) == 1 and 'body 3  sit_down  conf 0.87  stage 2' in alert[0]
    actions = sorted(ln.split('  body ')[1].split('  conf')[0] for ln in lines
                     if '  action  ' in ln)
    assert actions == ['1  walk', '2  bend']
    assert 'listening on /robot1/actions and /robot1/alerts' in mon.stderr
    assert 'unreadable message on actions: not JSON' in mon.stderr


@pytest.mark.ros
def test_monitor_timeout_before_count_exits_1():
    mon = subprocess.run([sys.executable, '-m', 'mhstp_ros.cli.main', 'monitor', '--ns',
                          'nobody_here', '--count', '1', '--timeout', '1'],
                         capture_output=True, text=True, timeout=60)
    assert mon.returncode == 1
    assert 'timeout after 1 s with 0 of 1 messages' in mon.stderr and mon.stdout == ''


def test_format_line_of_an_alert_record():
    record = dict(DECISION, id='a1b2', seq=3, severity='high', state='raised',
                  event='resent', resends=2, acknowledged_by='')
    line = format_line(json.dumps(record), alert=True, received=0.25)
    assert line.endswith('(run 11.20-12.30 s, neutral+unknown)  #3 high raised '
                         '(resent, re-sent 2x)  id a1b2')


def test_ask_mode_acknowledges_what_is_typed_and_ack_all_everything(ros_context):
    from std_msgs.msg import String

    from mhstp_ros.ros.monitor import MonitorNode

    def alert(alert_id: str, seq: int, state: str = 'raised') -> String:
        return String(data=json.dumps(dict(DECISION, id=alert_id, seq=seq, state=state,
                                           severity='high', event='raised')))

    out, err = io.StringIO(), io.StringIO()
    node = MonitorNode(out, err, ack='ask', by='nurse', context=ros_context)
    sent: list = []
    node.acks_pub.publish = sent.append
    node.acks_pub.get_subscription_count = lambda: 0       # danger_alert not matched yet
    node.on_message(alert('aaaa', 1), True)
    node.on_command('1\n')
    assert sent == []                                        # held back, not lost
    node.acks_pub.get_subscription_count = lambda: 1
    node.flush_acks()
    assert [json.loads(m.data)['id'] for m in sent] == ['aaaa']
    sent.clear()
    node.on_message(alert('bbbb', 2), True)
    node.on_message(alert('cccc', 3, 'acknowledged'), True)   # closed: not offered
    node.on_command('2\n')
    node.on_command('9\n')
    assert [json.loads(m.data) for m in sent] == [
        {'schema': 1, 'id': 'bbbb', 'by': 'nurse', 'state': 'acknowledged'}]
    assert "no open alert '9'" in err.getvalue()
    node.on_command('all\n')                                  # neither is sent twice
    assert [json.loads(m.data)['id'] for m in sent] == ['bbbb']
    node.destroy_node()
    # Ids are hex: '4' is alert #4's sequence number and also the start of #5's id.
    node = MonitorNode(out, err, ack='ask', by='nurse', context=ros_context)
    sent = []
    node.acks_pub.publish = sent.append
    node.acks_pub.get_subscription_count = lambda: 1
    for alert_id, seq in (('f00d', 4), ('4abc', 5), ('4abd', 6)):
        node.on_message(alert(alert_id, seq), True)
    node.on_command('4\n')
    assert [json.loads(m.data)['id'] for m in sent] == ['f00d']
    node.on_command('4ab\n')                                  # ambiguous: nothing sent
    assert len(sent) == 1 and "'4ab' starts 2 open alert ids (4abc, 4abd)" in err.getvalue()
    node.on_command('4abd\n')
    assert [json.loads(m.data)['id'] for m in sent] == ['f00d', '4abd']
    node.destroy_node()
    node = MonitorNode(out, err, ack='all', by='nurse', context=ros_context)
    sent = []
    node.acks_pub.publish = sent.append
    node.acks_pub.get_subscription_count = lambda: 1
    node.on_open_alerts(String(data=json.dumps({'alerts': [json.loads(alert('dd', 4).data)]})))
    node.on_message(alert('ee', 5), True)
    assert [json.loads(m.data)['id'] for m in sent] == ['dd', 'ee']
    node.destroy_node()


def test_monitor_option_errors(capsys):
    for argv, match in [(['monitor', '--by', 'x'], '--by names who acknowledges'),
                        (['monitor', '--count', '0'], '--count must be >= 1'),
                        (['monitor', '--ns', '/9x'], 'not a valid ROS namespace')]:
        assert cli_main(argv) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith('mhstp: error:') and match in err
