"""Print the actions and alerts of a running graph, one line per message (``mhstp monitor``).

There is no ``ros2 topic echo`` on PyPI; this is the smallest useful substitute for the two
topics a user watches. Subscriptions use the graph's QoS: ``actions`` reliable and volatile,
``alerts`` reliable and transient-local (depth 100), so a monitor started after an alert
still prints the last 100 alerts first.

A line (:func:`format_line`) holds the receive time (local wall clock), ``ALERT`` or
``action``, the decision time on the stream clock (``t_decided``, s), the body id, the
label, the confidence, the stage that decided, the run's span and why it ended. A message
that is not a decision JSON object is reported on stderr and not counted.
"""

from __future__ import annotations

import json
import math
import signal
import sys
import time
from typing import Any, TextIO

import rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import String

from mhstp_ros.errors import DataError

#: ``actions``: reliable, volatile, depth 100.
ACTIONS_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE, history=HistoryPolicy.KEEP_LAST)
#: ``alerts``: reliable, transient-local (the last 100 alerts reach a late monitor), depth 100.
ALERTS_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL,
                        history=HistoryPolicy.KEEP_LAST)


def _num(value: Any, fmt: str) -> str:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(
            value):
        return '?'
    return format(value, fmt)


def format_line(text: str, *, alert: bool, received: float | None = None) -> str:
    """One human-readable line for a message of ``actions`` (or ``alerts`` if ``alert``).

    Args:
        text: the message's JSON (``online.danger.encode``).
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
    kind = 'ALERT ' if alert else 'action'
    body = d.get('body', '?')
    line = (f'{clock}  {kind}  t={_num(d.get("t_decided"), ".3f")} s  body {body}  '
            f'{d["label"]}  conf {_num(d.get("confidence"), ".2f")}  '
            f'stage {d.get("stage", "?")}')
    span = f'{_num(d.get("t_start"), ".2f")}-{_num(d.get("t_end"), ".2f")} s'
    reason = d.get('reason') or ''
    line += f'  (run {span}{", " + reason if reason else ""})'
    if d.get('rejected_label'):
        line += f'  [would be {d["rejected_label"]}]'
    return line


class MonitorNode(Node):
    """Subscribes ``actions`` and ``alerts`` and prints each message as one line."""

    def __init__(self, out: TextIO, err: TextIO, **kwargs: Any) -> None:
        super().__init__('mhstp_monitor', **kwargs)
        self.out, self.err = out, err
        self.n_printed = 0
        self.n_unreadable = 0
        self.create_subscription(String, 'actions', lambda m: self.on_message(m, False),
                                 ACTIONS_QOS)
        self.create_subscription(String, 'alerts', lambda m: self.on_message(m, True),
                                 ALERTS_QOS)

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


def run_monitor(*, namespace: str | None = None, count: int | None = None,
                timeout: float | None = None, out: TextIO | None = None,
                err: TextIO | None = None) -> int:
    """Print actions and alerts until ``count`` messages, ``timeout`` s or Ctrl-C.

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
    node = MonitorNode(out, err, namespace=namespace or '')
    try:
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
        return 0
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        for s, h in previous.items():
            signal.signal(s, h)
