"""ROS 2 node ``danger_alert``: recognised actions in, caregiver alerts out.

Subscribes ``actions`` (``std_msgs/String``, the JSON the classifier publishes) and
republishes every action whose label is a danger class (or ``unknown``, with
``alert_on_unknown``) on ``alerts`` (reliable, transient local, depth 100: a dashboard that
reconnects still gets the last 100), by :class:`mhstp_ros.online.danger.DangerPolicy`. The
alert is the action's JSON with ``"danger": true``.

``danger_labels`` has no usable default: a node that silently raised no alert would look
healthy, so it refuses to start unless the parameter file or ``-p`` gives the list
(``danger_labels: []`` explicitly runs without alerts). With ``model_path`` the labels are
checked against the model's classes, so a typo cannot disable an alert.
"""

from __future__ import annotations

import json
import math
from typing import Any

from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import String

from mhstp_ros.errors import ConfigError
from mhstp_ros.online.danger import DangerPolicy
from mhstp_ros.ros.node_support import (
    ACTIONS_QOS,
    ALERTS_QOS,
    declare,
    declare_diagnostics,
    given,
    run_nodes,
)

#: Highest ``schema`` of the ``actions`` JSON this node reads (absent = 1).
ACTIONS_SCHEMA = 1


def model_classes(path: str) -> list[str]:
    """The class labels of an online model file (``ModelError`` if it cannot be read)."""
    from mhstp_ros.online.recognizer import OnlineRecognizer  # sklearn only when needed

    return list(OnlineRecognizer.load(path).classes_)


def parse_action(text: str) -> tuple[dict[str, Any] | None, str, str]:
    """``(action, reason, detail)`` of one ``actions`` message; ``action`` is None if refused.

    Reasons: ``malformed_json``, ``not_an_object``, ``missing_label``, ``unsupported_schema``.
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
    rejected = action.get('rejected_label')
    if rejected is not None and not isinstance(rejected, str):
        return None, 'missing_label', f'"rejected_label" is not a string: {text[:80]!r}'
    return action, '', ''


class DangerAlertNode(Node):
    """Raises an alert on ``alerts`` for every action of a danger class."""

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
        self.diag = declare_diagnostics(self, no_input_warn_s=0.0)
        self.diag.extra = lambda: {'alerts_total': self.n_alerts,
                                   'danger_labels': ','.join(sorted(self.policy.danger_labels))}
        if not given(self, 'danger_labels'):
            raise ConfigError('danger_labels is not set: give the danger classes in the '
                              'parameter file or with -p "danger_labels:=[fall, bend]" '
                              '(danger_labels:=[] runs without alerts)')
        known = model_classes(model_path) if model_path else None
        self.policy = DangerPolicy.create(list(labels), alert_on_unknown=on_unknown,
                                          known_labels=known)
        self.n_alerts = 0
        self.alerts_pub = self.diag.create_publisher(String, 'alerts', ALERTS_QOS)
        self.actions_sub = self.diag.create_subscription(String, 'actions', self.on_action,
                                                         ACTIONS_QOS)
        if not self.policy.danger_labels and not self.policy.alert_on_unknown:
            self.get_logger().warn('danger_labels is empty and alert_on_unknown is false: '
                                   'no alerts will be raised')
        else:
            self.get_logger().info(
                f'alerting on {sorted(self.policy.danger_labels) or "no labels"}'
                f'{" and unknown actions" if self.policy.alert_on_unknown else ""}'
                f'{"" if known is None else f" (checked against {model_path})"}')

    def on_action(self, msg: String) -> None:
        """Publish an alert for a danger action; a malformed action is counted, not fatal."""
        self.diag.received()
        with self.diag.timed():
            action, reason, detail = parse_action(msg.data)
            if action is None:
                self.diag.reject(reason, detail)
                return
            if not self.policy.is_alert(action['label'], action.get('rejected_label') or ''):
                return
            alert = {**action, 'danger': True}
            try:
                text = json.dumps(alert, sort_keys=True, allow_nan=False)
            except ValueError:  # a NaN / infinity in the action: strict JSON needs null
                text = json.dumps({k: (None if isinstance(v, float) and not math.isfinite(v)
                                       else v) for k, v in alert.items()}, sort_keys=True)
            self.alerts_pub.publish(String(data=text))
            self.diag.published()
            self.n_alerts += 1
            self.get_logger().warn(f'ALERT {text}')


def main(args: list[str] | None = None) -> None:
    """Entry point of the ``danger_alert`` executable."""
    run_nodes([DangerAlertNode], args, 'danger_alert')


if __name__ == '__main__':
    main()
