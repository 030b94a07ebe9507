"""ROS 2 node ``danger_alert``: recognised actions in, caregiver alert records out.

Subscribes ``actions`` (``std_msgs/String``, the JSON the classifier publishes) and, for
every action whose label is a danger class (or ``unknown``, with ``alert_on_unknown``; by
:class:`mhstp_ros.online.danger.DangerPolicy`), publishes an alert record
(:class:`mhstp_ros.online.alert_records.AlertRecord`, JSON) on ``alerts`` (reliable,
transient local, depth 100). Acknowledgements arrive on ``alert_acks``
(``{"id": ..., "by": ...}``); an open alert is re-sent every ``escalation_period_s`` (steady
clock) until one arrives. ``open_alerts`` (latched, depth 1) always holds the list of open
alerts, so a dashboard that subscribes late has all of them at once.

With ``fall_detection`` (the default) the node also subscribes ``skeletons`` and raises a
``fall`` alert from the kinematic fall rule (:mod:`mhstp_ros.ros.fall_watch`,
docs/falls.md), without waiting for the classifier and whatever ``danger_labels`` says.

A provisional action (``"provisional": true``, the classifier's early warning) of a danger
class opens a ``suspected`` alert; the run's final decision (``suspected_label``) confirms
it (state ``raised``, same id) or withdraws it (:meth:`AlertBook.on_final
<mhstp_ros.online.alert_book.AlertBook.on_final>`).

Every alert message is appended to the journal (``journal_path``, JSON lines, fsync per
record) before it is published: a restarted node re-publishes each open alert (event
``restored``) and continues the sequence numbers
(:class:`mhstp_ros.online.alert_journal.AlertJournal`).

``danger_labels`` has no usable default: a node that silently raised no alert would look
healthy, so it refuses to start unless the parameter file or ``-p`` gives the list
(``danger_labels: []`` explicitly runs without alerts). With ``model_path`` the labels are
checked against the model's classes, so a typo cannot disable an alert.
"""

from __future__ import annotations

import json
import math
import socket
import time
from typing import Any

from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import String

from mhstp_ros.errors import ConfigError
from mhstp_ros.online.alert_book import AlertBook
from mhstp_ros.online.alert_journal import (
    ON_CORRUPT,
    AlertJournal,
    JournalError,
    default_journal_path,
)
from mhstp_ros.online.alert_policy import AlertPolicy
from mhstp_ros.online.alert_records import ALERT_SCHEMA, AckError, AlertRecord, parse_ack
from mhstp_ros.online.danger import DangerPolicy
from mhstp_ros.ros.fall_watch import FALL_LABEL, FallWatch
from mhstp_ros.ros.node_support import (
    ACKS_QOS,
    ACTIONS_QOS,
    ALERTS_QOS,
    OPEN_ALERTS_QOS,
    declare,
    declare_diagnostics,
    given,
    run_nodes,
    steady_timer,
)

#: Highest ``schema`` of the ``actions`` JSON this node reads (absent = 1; 2 adds
#: ``provisional`` and ``suspected_label``).
ACTIONS_SCHEMA = 2


def model_classes(path: str) -> list[str]:
    """The class labels of an online model file (``ModelError`` if it cannot be read)."""
    from mhstp_ros.online.recognizer import OnlineRecognizer  # sklearn only when needed

    return list(OnlineRecognizer.load(path).classes_)


def parse_action(text: str) -> tuple[dict[str, Any] | None, str, str]:
    """``(action, reason, detail)`` of one ``actions`` message; ``action`` is None if refused.

    Reasons: ``malformed_json``, ``not_an_object``, ``missing_label``, ``unsupported_schema``,
    ``bad_provisional``.
    """
    try:
        action = json.loads(text, parse_constant=lambda c: math.nan)
    except (json.JSONDecodeError, RecursionError) as exc:
        return None, 'malformed_json', f'{exc}: {text[:80]!r}'
    if not isinstance(action, dict):
        return None, 'not_an_object', f'a JSON {type(action).__name__}: {text[:80]!r}'
    schema = action.get('schema', 1)
    if isinstance(schema, bool) or not isinstance(schema, int) or not 1 <= schema <= \
            ACTIONS_SCHEMA:
        return None, 'unsupported_schema', (f'schema {schema!r}; this node reads '
                                            f'1..{ACTIONS_SCHEMA}')
    label = action.get('label')
    if not isinstance(label, str) or not label:
        return None, 'missing_label', f'no string "label": {text[:80]!r}'
    for key in ('rejected_label', 'suspected_label'):
        value = action.get(key)
        if value is not None and not isinstance(value, str):
            return None, 'missing_label', f'"{key}" is not a string: {text[:80]!r}'
    if not isinstance(action.get('provisional', False), bool):
        return None, 'bad_provisional', f'"provisional" is not a boolean: {text[:80]!r}'
    return action, '', ''


class DangerAlertNode(Node):
    """Raises, re-sends and journals an alert for every action of a danger class."""

    NODE_NAME = 'danger_alert'

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(self.NODE_NAME, **kwargs)
        labels = declare(self, 'danger_labels', [],
                         'Action labels (model class names) that raise an alert. Required: '
                         'the node refuses to start unless it is given; [] explicitly runs '
                         'without alerts.', type=Parameter.Type.STRING_ARRAY)
        on_unknown = declare(self, 'alert_on_unknown', False,
                             'Also alert when an action was seen but not recognised '
                             '(label unknown).')
        model_path = declare(self, 'model_path', '',
                             'Online model file (.npz) to check danger_labels against its '
                             'classes; empty = no check.')
        source_id = declare(self, 'source_id', '',
                            'Robot / camera id written into every alert (and the default '
                            "journal's name); empty = this host's name.")
        policy_path = declare(self, 'alert_policy', '',
                              'YAML file of per-class severity, min_confidence, debounce_s '
                              'and cooldown_s (docs/ros_nodes.md); empty = every danger '
                              'class severity high, no debounce, no cooldown.')
        period = declare(self, 'escalation_period_s', 60.0,
                         'Re-send an unacknowledged alert this often (s, steady clock) until '
                         'it is acknowledged on alert_acks; 0 = never.', range=(0.0, 86400.0))
        journal_path = declare(self, 'journal_path', '',
                               'JSON-lines journal of every alert message (fsync per record); '
                               'empty = $XDG_STATE_HOME/mhstp/alerts-<source_id>.jsonl '
                               '(~/.local/state when XDG_STATE_HOME is unset).')
        max_records = declare(self, 'journal_max_records', 10000,
                              'Lines above which the journal is compacted to its open alerts.',
                              range=(10, 10_000_000))
        on_corrupt = declare(self, 'journal_on_corrupt', 'refuse',
                             'A journal line that is not an alert record (other than a torn '
                             'last line): refuse to start, or rotate the file aside and '
                             'start a new one.', choices=ON_CORRUPT)
        fall_detection = declare(self, 'fall_detection', True,
                                 'Raise a fall alert from the kinematic fall rule on the '
                                 'canonical skeletons (needs no trained class).')
        body_timeout_s = declare(self, 'body_timeout_s', 2.0,
                                 'Forget a body not received for this long (s, receive '
                                 'clock); a body lost while falling is a fall.',
                                 range=(0.1, 60.0))
        self.diag = declare_diagnostics(self, no_input_warn_s=0.0)
        self.diag.extra = self._diagnostic_values
        if not given(self, 'danger_labels'):
            raise ConfigError('danger_labels is not set: give the danger classes in the '
                              'parameter file or with -p "danger_labels:=[fall, bend]" '
                              '(danger_labels:=[] runs without alerts)')
        known = model_classes(model_path) if model_path else None
        self.policy = DangerPolicy.create(list(labels), alert_on_unknown=on_unknown,
                                          known_labels=known)
        alert_policy = AlertPolicy.load(policy_path) if policy_path else AlertPolicy()
        alert_policy.check_labels(self.policy.danger_labels | (
            {FALL_LABEL} if fall_detection else set()))
        self.source_id = source_id or socket.gethostname()
        self.n_alerts = self.n_resends = self.n_acks = self.n_journal_errors = 0
        self.journal = AlertJournal(journal_path or default_journal_path(self.source_id),
                                    max_records=max_records, on_corrupt=on_corrupt,
                                    warn=self.get_logger().warn)
        self.book = AlertBook(alert_policy, self.source_id, journal=self.journal,
                              escalation_period_s=period,
                              on_journal_error=self._on_journal_error)
        self.alerts_pub = self.diag.create_publisher(String, 'alerts', ALERTS_QOS)
        self.open_pub = self.create_publisher(String, 'open_alerts', OPEN_ALERTS_QOS)
        self.actions_sub = self.diag.create_subscription(String, 'actions', self.on_action,
                                                         ACTIONS_QOS)
        self.acks_sub = self.diag.create_subscription(String, 'alert_acks', self.on_ack,
                                                      ACKS_QOS)
        self.escalation_timer = None
        if period > 0:
            self.escalation_timer = steady_timer(self, max(0.05, min(1.0, period / 4)),
                                                 self.escalate)
        self.fall_watch = (FallWatch(self, self.diag, self._raise, body_timeout_s)
                           if fall_detection else None)
        self._log_start(known, model_path, period)
        restored = self.book.restore(self._now(), time.monotonic())
        for record in restored:
            self._publish(record)
        self._publish_open()

    def _log_start(self, known: list[str] | None, model_path: str, period: float) -> None:
        log = self.get_logger()
        if not self.policy.danger_labels and not self.policy.alert_on_unknown:
            log.warn('danger_labels is empty and alert_on_unknown is false: '
                     'no alerts will be raised')
        else:
            log.info(f'alerting on {sorted(self.policy.danger_labels) or "no labels"}'
                     f'{" and unknown actions" if self.policy.alert_on_unknown else ""}'
                     f'{"" if known is None else f" (checked against {model_path})"}')
        log.info('fall rule ' + ('on (skeletons -> fall alerts)' if self.fall_watch else 'off'))
        log.info(f'source {self.source_id!r}, journal {self.journal.path} '
                 f'({len(self.book.open_alerts())} open alerts, next seq '
                 f'{self.journal.next_seq}), escalation every '
                 f'{f"{period:g} s" if period > 0 else "never"}')

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _diagnostic_values(self) -> dict[str, Any]:
        book = getattr(self, 'book', None)
        return {'alerts_total': self.n_alerts if book else 0,
                'open_alerts': len(book.open_alerts()) if book else 0,
                'resends_total': self.n_resends if book else 0,
                'acks_total': self.n_acks if book else 0,
                'journal_errors': self.n_journal_errors if book else 0,
                'falls_total': self.fall_watch.n_falls if getattr(self, 'fall_watch', None)
                else 0,
                'danger_labels': ','.join(sorted(getattr(self, 'policy', DangerPolicy())
                                                 .danger_labels))}

    def _on_journal_error(self, exc: JournalError) -> None:
        self.n_journal_errors += 1
        self.diag.reject('journal_write_failed', f'{exc} (the alert is still published)',
                         error=True)

    def _publish(self, record: AlertRecord) -> None:
        text = record.to_json()
        self.alerts_pub.publish(String(data=text))
        self.diag.published()
        if record.is_open:  # a caregiver is needed
            self.get_logger().warn(f'ALERT {text}')
        else:
            self.get_logger().info(f'ALERT {text}')

    def _publish_open(self) -> None:
        doc = {'schema': ALERT_SCHEMA, 'kind': 'open_alerts', 'source_id': self.source_id,
               'stamp': self._now(), 'alerts': [r.to_dict() for r in self.book.open_alerts()]}
        self.open_pub.publish(String(data=json.dumps(doc, sort_keys=True, allow_nan=False)))

    def on_action(self, msg: String) -> None:
        """Publish an alert for a danger action; a malformed action is counted, not fatal."""
        self.diag.received()
        with self.diag.timed():
            action, reason, detail = parse_action(msg.data)
            if action is None:
                self.diag.reject(reason, detail)
                return
            alert = self.policy.is_alert(action['label'], action.get('rejected_label') or '')
            if action.get('provisional'):
                if alert:             # an early warning: the action is still going on
                    self._publish_all([self.book.on_suspect(action, self._now(),
                                                            time.monotonic())])
                return
            if action.get('suspected_label'):
                self._publish_all(self.book.on_final(action, self._now(), time.monotonic(),
                                                     alert=alert))
                return
            if alert:
                self._raise(action)

    def _publish_all(self, records: list[AlertRecord]) -> None:
        for record in records:
            if record.event in ('raised', 'suspected'):
                self.n_alerts += 1
            self._publish(record)
        if records:
            self._publish_open()

    def _raise(self, action: dict[str, Any]) -> None:
        """Open (or fold into an open alert) and publish the alert of one danger action."""
        record = self.book.on_action(action, self._now(), time.monotonic())
        if record.event == 'raised':
            self.n_alerts += 1
        self._publish(record)
        self._publish_open()

    def on_ack(self, msg: String) -> None:
        """Apply an acknowledgement; a malformed or unknown one is logged and counted."""
        self.diag.received()
        with self.diag.timed():
            try:
                record = self.book.acknowledge(parse_ack(msg.data), self._now(),
                                               time.monotonic())
            except AckError as exc:
                self.diag.reject(f'ack_{exc.reason}', f'alert_acks refused: {exc.detail}')
                return
            if record is None:
                return  # already in that state: nothing changes, nothing to publish
            self.n_acks += 1
            self._publish(record)
            self._publish_open()

    def escalate(self, steady: float | None = None) -> None:
        """Re-send every open alert not sent for ``escalation_period_s`` (steady clock)."""
        due = self.book.due(self._now(), time.monotonic() if steady is None else steady)
        for record in due:
            self.n_resends += 1
            self._publish(record)
        if due:
            self._publish_open()

    def destroy_node(self) -> None:
        """Close the journal (every record is already on disk) and the node."""
        journal = getattr(self, 'journal', None)
        if journal is not None:
            journal.close()
        super().destroy_node()


def main(args: list[str] | None = None) -> None:
    """Entry point of the ``danger_alert`` executable."""
    run_nodes([DangerAlertNode], args, 'danger_alert')


if __name__ == '__main__':
    main()
