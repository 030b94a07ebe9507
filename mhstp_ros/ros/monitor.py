"""Print the actions and alerts of a running graph, one line per message (``mhstp monitor``).

There is no ``ros2 topic echo`` on PyPI; this is the smallest useful substitute for the two
topics a user watches. Subscriptions use the graph's QoS: ``actions`` reliable and volatile,
``alerts`` reliable and transient-local (depth 100), so a monitor started after an alert
still prints the last 100 alerts first.

A line (:func:`format_line`) holds the receive time (local wall clock), ``ALERT``, ``early``
(a provisional action: the early warning) or
``action``, the decision time on the stream clock (``t_decided``, s), the body id, the
label, the confidence, the stage that decided, the run's span and why it ended; an alert
record adds its sequence number, severity, state, event, re-send count and id. A message
that is not a decision JSON object is reported on stderr and not counted.

As the reference dashboard client (``ack='all'`` or ``'ask'``) the monitor also keeps the
open alerts (from ``alerts`` and the latched ``open_alerts``) and acknowledges them on
``alert_acks``: every one as it arrives, or those whose sequence number (or id) is typed
on stdin (``all`` for every open one).
"""

from __future__ import annotations

import getpass
import json
import math
import select
import signal
import socket
import sys
import time
from typing import Any, TextIO

import rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import String

from mhstp_ros.errors import DataError
from mhstp_ros.online.alert_records import OPEN_STATES, encode_ack

#: ``actions``: reliable, volatile, depth 100.
ACTIONS_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE, history=HistoryPolicy.KEEP_LAST)
#: ``alerts``: reliable, transient-local (the last 100 alerts reach a late monitor), depth 100.
ALERTS_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL,
                        history=HistoryPolicy.KEEP_LAST)
#: ``alert_acks``: reliable, volatile, depth 100 (as ``danger_alert`` subscribes it).
ACKS_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE, history=HistoryPolicy.KEEP_LAST)
#: ``open_alerts``: reliable, transient-local, depth 1 (the current list of open alerts).
OPEN_ALERTS_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL,
                             history=HistoryPolicy.KEEP_LAST)
#: Values of ``ack``: no acknowledgements, every open alert, or those typed on stdin.
ACK_MODES = (None, 'all', 'ask')


def _num(value: Any, fmt: str) -> str:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(
            value):
        return '?'
    return format(value, fmt)


def format_line(text: str, *, alert: bool, received: float | None = None) -> str:
    """One human-readable line for a message of ``actions`` (or ``alerts`` if ``alert``).

    Args:
        text: the message's JSON (an action, or an alert record of
            :mod:`mhstp_ros.online.alert_records`).
        alert: the message came from ``alerts``: the line starts with ``ALERT``.
        received: wall time of receipt (s since the epoch; default now).

    Raises:
        DataError: not a JSON object with at least a ``label``.
    """
    try:
        d = json.loads(text)
    except json.JSONDecodeError as exc:
        raise DataError(f'not JSON ({exc})') from None
    if not isinstance(d, dict) or 'label' not in d:
        raise DataError(f'not a decision (a JSON object with a label): {text[:80]!r}')
    received = time.time() if received is None else received
    millis = int(received % 1 * 1000)
    clock = f'{time.strftime("%H:%M:%S", time.localtime(received))}.{millis:03d}'
    kind = 'ALERT ' if alert else ('early ' if d.get('provisional') else 'action')
    body = d.get('body', '?')
    line = (f'{clock}  {kind}  t={_num(d.get("t_decided"), ".3f")} s  body {body}  '
            f'{d["label"]}  conf {_num(d.get("confidence"), ".2f")}  '
            f'stage {d.get("stage", "?")}')
    span = f'{_num(d.get("t_start"), ".2f")}-{_num(d.get("t_end"), ".2f")} s'
    reason = d.get('reason') or ''
    line += f'  (run {span}{", " + reason if reason else ""})'
    if d.get('rejected_label'):
        line += f'  [would be {d["rejected_label"]}]'
    if alert and isinstance(d.get('id'), str):  # an alert record (schema >= 1)
        line += (f'  #{d.get("seq", "?")} {d.get("severity", "?")} {d.get("state", "?")}'
                 f' ({d.get("event", "?")}')
        if d.get('resends'):
            line += f', re-sent {d["resends"]}x'
        if d.get('acknowledged_by'):
            line += f', by {d["acknowledged_by"]}'
        line += f')  id {d["id"]}'
    return line


def default_ack_name() -> str:
    """Who acknowledges, when ``--by`` is not given: ``user@host``."""
    try:
        user = getpass.getuser()
    except (KeyError, OSError):
        user = 'monitor'
    return f'{user}@{socket.gethostname()}'


class MonitorNode(Node):
    """Prints ``actions`` and ``alerts``; with ``ack``, acknowledges open alerts as ``by``."""

    def __init__(self, out: TextIO, err: TextIO, *, ack: str | None = None, by: str = '',
                 **kwargs: Any) -> None:
        if ack not in ACK_MODES:
            raise ValueError(f'ack must be one of {ACK_MODES}, got {ack!r}')
        super().__init__('mhstp_monitor', **kwargs)
        self.out, self.err = out, err
        self.ack, self.by = ack, by or default_ack_name()
        self.n_printed = 0
        self.n_unreadable = 0
        self.n_acks_sent = 0
        self.open: dict[str, dict[str, Any]] = {}
        self._acked: set[str] = set()
        self._pending: list[str] = []
        self.create_subscription(String, 'actions', lambda m: self.on_message(m, False),
                                 ACTIONS_QOS)
        self.create_subscription(String, 'alerts', lambda m: self.on_message(m, True),
                                 ALERTS_QOS)
        self.create_subscription(String, 'open_alerts', self.on_open_alerts, OPEN_ALERTS_QOS)
        self.acks_pub = self.create_publisher(String, 'alert_acks', ACKS_QOS)

    def _track(self, record: Any) -> None:
        if not isinstance(record, dict) or not isinstance(record.get('id'), str):
            return
        if record.get('state') in OPEN_STATES:
            self.open[record['id']] = record
            if self.ack == 'all':
                self.acknowledge(record['id'])
        else:
            self.open.pop(record['id'], None)

    def on_open_alerts(self, msg: String) -> None:
        """The latched list of open alerts: track (and with ``ack='all'`` acknowledge) each."""
        try:
            alerts = json.loads(msg.data).get('alerts', [])
        except (json.JSONDecodeError, AttributeError):
            print('monitor: unreadable message on open_alerts', file=self.err, flush=True)
            return
        for record in alerts if isinstance(alerts, list) else []:
            self._track(record)

    def acknowledge(self, alert_id: str) -> bool:
        """Publish an acknowledgement of ``alert_id`` once; False if already sent."""
        if alert_id in self._acked:
            return False
        self._acked.add(alert_id)
        self._pending.append(alert_id)
        self.flush_acks()
        return True

    def flush_acks(self) -> None:
        """Publish the acknowledgements waiting for ``danger_alert`` to subscribe.

        ``alert_acks`` is volatile: an acknowledgement published before the subscription
        is matched would be lost, so it waits (the run loop calls this after each spin).
        """
        if not self._pending or self.acks_pub.get_subscription_count() == 0:
            return
        for alert_id in self._pending:
            self.acks_pub.publish(String(data=encode_ack(alert_id, self.by)))
            self.n_acks_sent += 1
            print(f'monitor: acknowledged {alert_id} as {self.by}', file=self.err,
                  flush=True)
        self._pending.clear()

    def on_command(self, line: str) -> None:
        """One stdin line of ``ack='ask'``: a sequence number, an id prefix or ``all``.

        A sequence number wins over an id prefix: ids are hex, so ``2`` could also be the
        start of another alert's id. An id prefix must name exactly one open alert; an
        ambiguous one acknowledges nothing and lists the candidates.
        """
        word = line.strip()
        if not word:
            return
        if word == 'all':
            chosen = list(self.open)
        else:
            chosen = [i for i, r in self.open.items() if word == str(r.get('seq'))]
            if not chosen:
                chosen = [i for i in self.open if i.startswith(word)]
                if len(chosen) > 1:
                    print(f'monitor: {word!r} starts {len(chosen)} open alert ids '
                          f'({", ".join(sorted(chosen))}): type more of the id',
                          file=self.err, flush=True)
                    return
        if not chosen:
            print(f'monitor: no open alert {word!r} (open: '
                  f'{", ".join(str(r.get("seq")) for r in self.open.values()) or "none"})',
                  file=self.err, flush=True)
        for alert_id in chosen:
            self.acknowledge(alert_id)

    def on_message(self, msg: String, alert: bool) -> None:
        topic = 'alerts' if alert else 'actions'
        try:
            line = format_line(msg.data, alert=alert)
        except DataError as exc:
            self.n_unreadable += 1
            print(f'monitor: unreadable message on {topic}: {exc.reason}', file=self.err,
                  flush=True)
            return
        self.n_printed += 1
        print(line, file=self.out, flush=True)
        if alert:
            self._track(json.loads(msg.data))


def run_monitor(*, namespace: str | None = None, count: int | None = None,
                timeout: float | None = None, out: TextIO | None = None,
                err: TextIO | None = None, ack: str | None = None, by: str = '',
                stdin: TextIO | None = None) -> int:
    """Print actions and alerts until ``count`` messages, ``timeout`` s or Ctrl-C.

    ``ack``: ``'all'`` acknowledges every open alert as ``by``; ``'ask'`` those typed on
    ``stdin`` (default ``sys.stdin``) by sequence number, id or ``all``.

    Returns:
        0 after ``count`` messages, Ctrl-C / SIGTERM, or the timeout without ``count``; 1
        when ``timeout`` passes before ``count`` messages.
    """
    out = sys.stdout if out is None else out
    err = sys.stderr if err is None else err
    stop = [False]

    def on_signal(signum: int, frame: object) -> None:
        stop[0] = True

    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    node = MonitorNode(out, err, ack=ack, by=by, namespace=namespace or '')
    stdin = sys.stdin if stdin is None else stdin
    try:
        if ack == 'ask':
            print('monitor: type an alert\'s sequence number (after #), its id or "all" and '
                  'Enter to acknowledge it', file=err, flush=True)
        print(f'monitor: listening on {node.resolve_topic_name("actions")} and '
              f'{node.resolve_topic_name("alerts")} (ROS_DOMAIN_ID '
              f'{node.context.get_domain_id()})', file=err, flush=True)
        deadline = None if timeout is None else time.monotonic() + timeout
        while not stop[0] and (count is None or node.n_printed < count):
            if deadline is not None and time.monotonic() >= deadline:
                if count is not None:
                    print(f'monitor: timeout after {timeout:g} s with {node.n_printed} of '
                          f'{count} messages', file=err, flush=True)
                    return 1
                break
            rclpy.spin_once(node, timeout_sec=0.05)
            node.flush_acks()
            if ack == 'ask' and select.select([stdin], [], [], 0)[0]:
                line = stdin.readline()
                if not line:  # end of input: no more commands
                    ack = None
                node.on_command(line)
        return 0
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        for s, h in previous.items():
            signal.signal(s, h)
