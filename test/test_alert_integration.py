"""``danger_alert`` as a real process over DDS (loopback, private domain: conftest).

The test process is the dashboard and the classifier: an in-process node publishes
``actions`` straight to the ``danger_alert`` child (which needs no model) and
acknowledgements on ``alert_acks``, and records ``alerts`` and ``open_alerts``. The actions
are synthetic JSON (labelled): the node only routes labels and stamps.

* kill -9 of ``danger_alert`` while actions stream in, then a restart on the same journal:
  every unacknowledged alert is published again under its id, nothing gets a second id,
  acknowledged alerts stay closed, sequence numbers continue, and a dashboard that
  subscribes after the restart gets every open alert;
* an acknowledged alert stops being re-sent while an unacknowledged one keeps escalating.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest
from std_msgs.msg import String

from mhstp_ros.online.alert_records import encode_ack

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def start_danger_alert(journal: Path, log: Path, *, escalation_s: float) -> subprocess.Popen:
    argv = [sys.executable, '-m', 'mhstp_ros.ros.danger_alert_node', '--ros-args',
            '-p', 'danger_labels:=[bend]', '-p', f'journal_path:={journal}',
            '-p', f'escalation_period_s:={escalation_s!r}', '-p', 'source_id:=robot_t']
    with open(log, 'a') as out:  # a file, not a pipe: a full pipe would block the child
        return subprocess.Popen(argv, stdout=out, stderr=subprocess.STDOUT, text=True)


class Dashboard:
    """The test's node: publishes actions and acks, records alerts and open_alerts."""

    def __init__(self, context, name: str = 'test_dashboard') -> None:
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node

        from mhstp_ros.ros import node_support as ns

        self.node = Node(name, context=context)
        self.alerts: list[dict] = []
        self.open_lists: list[dict] = []
        self.actions = self.node.create_publisher(String, 'actions', ns.ACTIONS_QOS)
        self.acks = self.node.create_publisher(String, 'alert_acks', ns.ACKS_QOS)
        self.node.create_subscription(String, 'alerts',
                                      lambda m: self.alerts.append(json.loads(m.data)),
                                      ns.ALERTS_QOS)
        self.node.create_subscription(String, 'open_alerts',
                                      lambda m: self.open_lists.append(json.loads(m.data)),
                                      ns.OPEN_ALERTS_QOS)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)

    def spin_until(self, predicate: Callable[[], bool], timeout: float, what: str) -> None:
        deadline = time.monotonic() + timeout
        while not predicate():
            assert time.monotonic() < deadline, f'timeout ({timeout} s) waiting for {what}'
            self.executor.spin_once(timeout_sec=0.05)

    def spin_for(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.05)

    def reader_gids(self) -> set[bytes]:
        return {bytes(i.endpoint_gid) for i in
                self.node.get_subscriptions_info_by_topic('/actions')}

    def wait_for_new_reader(self, known: set[bytes], proc: subprocess.Popen, log: Path
                            ) -> None:
        """Until a ``danger_alert`` not in ``known`` subscribes ``actions``, then settle."""
        def ready() -> bool:
            assert proc.poll() is None, f'danger_alert exited: {log.read_text()}'
            return bool(self.reader_gids() - known) and \
                self.actions.get_subscription_count() >= 1
        self.spin_until(ready, 60, 'danger_alert to subscribe actions')
        self.spin_for(0.5)  # matching of the reliable reader

    def send_action(self, body: int) -> None:
        t = float(body)
        self.actions.publish(String(data=json.dumps({
            'schema': 1, 'label': 'bend', 'body': body, 'confidence': 0.8, 'stage': 1,
            't_start': t, 't_end': t + 0.5, 't_decided': t + 0.6, 'reason': 'neutral',
            'rejected_label': ''})))

    def ids_by_body(self) -> dict[int, set[str]]:
        out: dict[int, set[str]] = {}
        for a in self.alerts:
            out.setdefault(a['body'], set()).add(a['id'])
        return out

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()


def finish(dash: Dashboard, proc: subprocess.Popen,
           monitor: subprocess.Popen | None = None) -> None:
    """Stop the monitor (if still running) and danger_alert, then the dashboard node."""
    if monitor is not None and monitor.poll() is None:
        monitor.kill()
        monitor.communicate()
    proc.terminate()
    try:
        proc.wait(timeout=20)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
    dash.close()


def test_kill_9_and_restart_loses_no_open_alert_and_duplicates_none(ros_context, tmp_path):
    journal, log = tmp_path / 'alerts.jsonl', tmp_path / 'danger_alert.log'
    dash = Dashboard(ros_context)
    proc = start_danger_alert(journal, log, escalation_s=0.0)
    try:
        dash.wait_for_new_reader(set(), proc, log)
        first_reader = dash.reader_gids()
        for body in range(10):
            dash.send_action(body)
            dash.spin_for(0.02)
        dash.spin_until(lambda: len(dash.alerts) >= 10, 20, 'the first 10 alerts')
        acked = {a['id'] for a in dash.alerts if a['body'] in (0, 1)}
        for alert_id in acked:
            dash.acks.publish(String(data=encode_ack(alert_id, 'nurse')))
        dash.spin_until(lambda: sum(a['event'] == 'acknowledged' for a in dash.alerts) == 2,
                        20, 'the two acknowledgements')
        for body in range(10, 30):      # the stream goes on; kill -9 in the middle of it
            dash.send_action(body)
            dash.spin_for(0.01)
            if body == 15:
                proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
        before = list(dash.alerts)
        proc = start_danger_alert(journal, log, escalation_s=0.0)
        dash.wait_for_new_reader(first_reader, proc, log)
        for body in range(100, 105):
            dash.send_action(body)
            dash.spin_for(0.02)
        dash.spin_until(lambda: {100, 101, 102, 103, 104} <= set(dash.ids_by_body()), 20,
                        'the alerts after the restart')
        late = Dashboard(ros_context, 'late_dashboard')   # subscribes after the restart
        try:
            late.spin_until(lambda: late.open_lists, 20, 'open_alerts on a late dashboard')
            late_open = {a['id'] for a in late.open_lists[-1]['alerts']}
        finally:
            late.close()
    finally:
        if proc.poll() is None:
            proc.terminate()
        proc.wait(timeout=20)
    out = log.read_text()
    after = dash.alerts[len(before):]
    ids = dash.ids_by_body()
    assert all(len(v) == 1 for v in ids.values()), f'a body got two alert ids: {ids}'
    open_before = {a['id'] for a in before if a['event'] == 'raised'} - acked
    restored = {a['id'] for a in after if a['event'] == 'restored'}
    assert open_before <= restored, f'lost: {open_before - restored}\n{out}'
    assert not restored & acked, 'an acknowledged alert came back'
    journaled = {json.loads(line)['id'] for line in journal.read_text().splitlines()}
    assert restored | acked == journaled - {a['id'] for a in after if a['event'] == 'raised'}
    seq_of = {a['id']: a['seq'] for a in dash.alerts}
    assert len(set(seq_of.values())) == len(seq_of), 'a sequence number was used twice'
    new = [seq_of[i] for b in range(100, 105) for i in ids[b]]
    assert min(new) > max(seq_of[i] for i in restored | acked)
    assert late_open == restored | {i for b in range(100, 105) for i in ids[b]}
    assert all(a['source_id'] == 'robot_t' for a in dash.alerts)
    print(f'kill -9: {len(open_before)} open alerts seen before the kill, {len(restored)} '
          f'restored ({len(restored - open_before)} the dashboard had not seen), '
          f'{30 - len(journaled - set().union(*(ids[b] for b in range(100, 105))))} of 30 '
          'actions never reached the node')
    dash.close()


def test_an_acknowledged_alert_stops_escalating(ros_context, tmp_path):
    journal, log = tmp_path / 'alerts.jsonl', tmp_path / 'danger_alert.log'
    dash = Dashboard(ros_context)
    proc = start_danger_alert(journal, log, escalation_s=0.4)
    try:
        dash.wait_for_new_reader(set(), proc, log)
        dash.send_action(1)
        dash.send_action(2)
        dash.spin_until(lambda: len(dash.ids_by_body()) == 2, 20, 'two alerts')
        (a1,), (a2,) = dash.ids_by_body()[1], dash.ids_by_body()[2]

        def resends(alert_id: str) -> int:
            return sum(a['id'] == alert_id and a['event'] == 'resent' for a in dash.alerts)
        dash.spin_until(lambda: resends(a1) >= 2, 20, 're-sends of the first alert')
        dash.acks.publish(String(data=encode_ack(a1, 'nurse')))
        dash.acks.publish(String(data='{"id": 1}'))      # malformed: refused, node serves on
        dash.spin_until(lambda: any(a['id'] == a1 and a['state'] == 'acknowledged'
                                    for a in dash.alerts), 20, 'the acknowledgement')
        n1, n2 = resends(a1), resends(a2)
        dash.spin_for(2.0)
        assert resends(a1) == n1, 'an acknowledged alert was re-sent'
        assert resends(a2) >= n2 + 2, 'the open alert stopped escalating'
        counters = [a['resends'] for a in dash.alerts if a['id'] == a2]
        assert counters == sorted(counters) and counters[-1] == resends(a2)
        assert proc.poll() is None
    finally:
        finish(dash, proc)
    out = log.read_text()
    assert 'ack_missing_id' in out and proc.returncode == 0, out


def test_monitor_ack_all_is_a_dashboard_that_acknowledges(ros_context, tmp_path):
    journal, log = tmp_path / 'alerts.jsonl', tmp_path / 'danger_alert.log'
    dash = Dashboard(ros_context)
    proc = start_danger_alert(journal, log, escalation_s=30.0)
    monitor = None
    try:
        dash.wait_for_new_reader(set(), proc, log)
        dash.send_action(1)
        dash.spin_until(lambda: dash.alerts, 20, 'the alert')
        monitor = subprocess.Popen(
            [sys.executable, '-m', 'mhstp_ros.cli.main', 'monitor', '--ack-all', '--by',
             'nurse', '--count', '2', '--timeout', '60'],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        dash.spin_until(lambda: any(a['state'] == 'acknowledged' for a in dash.alerts), 60,
                        'the monitor to acknowledge the alert')
        mon_out, mon_err = monitor.communicate(timeout=60)
    finally:
        finish(dash, proc, monitor)
    acked = [a for a in dash.alerts if a['state'] == 'acknowledged']
    assert len(acked) == 1 and acked[0]['acknowledged_by'] == 'nurse'
    assert acked[0]['id'] == dash.alerts[0]['id']
    assert monitor.returncode == 0, mon_err
    lines = mon_out.splitlines()
    assert len(lines) == 2 and 'raised (raised)' in lines[0], mon_out
    assert 'acknowledged (acknowledged, by nurse)' in lines[1], mon_out
    assert f'acknowledged {acked[0]["id"]} as nurse' in mon_err


def test_monitor_ack_acknowledges_the_sequence_number_typed(ros_context, tmp_path):
    from ros_helpers import wait_for_line

    journal, log = tmp_path / 'alerts.jsonl', tmp_path / 'danger_alert.log'
    dash = Dashboard(ros_context)
    proc = start_danger_alert(journal, log, escalation_s=30.0)
    monitor = None
    try:
        dash.wait_for_new_reader(set(), proc, log)
        dash.send_action(1)
        dash.send_action(2)
        dash.spin_until(lambda: len(dash.alerts) == 2, 20, 'two alerts')
        monitor = subprocess.Popen(
            [sys.executable, '-m', 'mhstp_ros.cli.main', 'monitor', '--ack', '--by', 'nurse',
             '--count', '3', '--timeout', '60'],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        lines = wait_for_line(monitor, '#1 ', 30)
        if not any('#2 ' in line for line in lines):
            wait_for_line(monitor, '#2 ', 30)
        monitor.stdin.write('2\n')
        monitor.stdin.flush()
        try:
            dash.spin_until(lambda: any(a['state'] == 'acknowledged' for a in dash.alerts),
                            30, 'the typed acknowledgement')
        except AssertionError:
            monitor.kill()
            raise AssertionError(monitor.communicate()[1]) from None
        rest, mon_err = monitor.communicate(timeout=60)
    finally:
        finish(dash, proc, monitor)
    acked = [a for a in dash.alerts if a['state'] == 'acknowledged']
    assert [(a['seq'], a['acknowledged_by']) for a in acked] == [(2, 'nurse')]
    assert monitor.returncode == 0, mon_err
    assert 'acknowledged (acknowledged, by nurse)' in rest


def test_a_fall_streamed_as_skeletons_raises_one_fall_alert(ros_context, tmp_path):
    """danger_alert as a process, a SYNTHETIC fall as canonical skeleton clouds at 30 Hz:
    one `fall` alert, decided within a second of reaching the floor (source stamps)."""
    from sensor_msgs.msg import PointCloud2

    from mhstp_ros.io.datasets.synthetic_falls import fall_scene
    from mhstp_ros.msg_adapters.short_mhstp import CloudClasses
    from mhstp_ros.msg_adapters.skeleton_cloud import encode_skeleton_cloud
    from mhstp_ros.ros import node_support as ns

    log = tmp_path / 'danger_alert.log'
    proc = start_danger_alert(tmp_path / 'j.jsonl', log, escalation_s=0.0)
    dash = Dashboard(ros_context, 'test_fall_dashboard')
    pub = dash.node.create_publisher(PointCloud2, 'skeletons', ns.SKELETONS_QOS)
    try:
        dash.spin_until(lambda: pub.get_subscription_count() >= 1, 60,
                        f'danger_alert to subscribe skeletons ({log.read_text()[-400:]})')
        times, pos, t_floor = fall_scene('forwards', seed=1, lie_s=3.0)
        classes = CloudClasses.for_rclpy()
        start_ns = 7_000_000_000
        for t, p in zip(times, pos, strict=True):
            pub.publish(encode_skeleton_cloud(start_ns + int(round(t * 1e9)), {2: p}, classes))
            dash.spin_for(1 / 30)
        dash.spin_until(lambda: any(a['label'] == 'fall' for a in dash.alerts), 30,
                        'the fall alert')
        dash.spin_for(1.0)
        falls = [a for a in dash.alerts if a['label'] == 'fall']
        assert [(a['event'], a['body'], a['reason']) for a in falls] == [
            ('raised', 2, 'fall_rule:impact')]
        assert 0.0 <= falls[0]['t_decided'] - (7.0 + t_floor) <= 1.0
    finally:
        finish(dash, proc)
