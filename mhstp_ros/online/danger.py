"""Which recognised actions become caregiver alerts, and the action JSON (pure, no ROS).

A decision whose label is one of the configured danger classes always becomes an alert,
whatever its confidence: the confidence travels with the alert so a dashboard can rank
it, but a dangerous action that was detected is never dropped. Optionally an ``unknown``
decision (the recogniser could not tell what happened) raises an alert too, because for a
care robot an unrecognised action can be as bad as a missed one (thesis 4.4). A decision
that novelty rejection turned into ``unknown`` alerts when the class it would have had is
a danger class. The alert record itself (id, sequence, severity, state) is
:mod:`mhstp_ros.online.alert_records`.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, is_dataclass
from typing import Any

from mhstp_ros.errors import ConfigError

UNKNOWN = 'unknown'


@dataclass(frozen=True)
class DangerPolicy:
    """Danger classes and options.

    Attributes:
        danger_labels: labels (as in the trained model) that raise an alert.
        alert_on_unknown: also alert on ``unknown`` decisions.
    """

    danger_labels: frozenset[str] = frozenset()
    alert_on_unknown: bool = False

    @classmethod
    def create(cls, danger_labels: list[str] | tuple[str, ...], *,
               alert_on_unknown: bool = False,
               known_labels: list[str] | None = None) -> DangerPolicy:
        """Validate and build a policy.

        Raises:
            ConfigError: when a danger label is empty or, given ``known_labels`` (the
                model's classes), names a class the model cannot output: a typo there would
                silently disable an alert.
        """
        labels = [str(lbl).strip() for lbl in danger_labels]
        if any(not lbl for lbl in labels):
            raise ConfigError('danger_labels contains an empty label')
        if known_labels is not None:
            unknown = sorted(set(labels) - set(known_labels))
            if unknown:
                raise ConfigError(
                    f'danger_labels {unknown} are not classes of the model '
                    f'(model classes: {sorted(known_labels)})')
        return cls(frozenset(labels), bool(alert_on_unknown))

    def is_alert(self, label: str, rejected_label: str = '') -> bool:
        """True when a decision with this label must be sent as an alert.

        ``rejected_label``: the class a novelty-rejected (``unknown``) decision would have
        had; a danger class there still alerts, the rejection does not drop it.
        """
        if label == UNKNOWN:
            return self.alert_on_unknown or rejected_label in self.danger_labels
        return label in self.danger_labels


def _finite_or_none(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def decision_to_dict(decision: Any, *, danger: bool) -> dict[str, Any]:
    """A JSON-ready dict of a decision (a dataclass) plus the ``danger`` flag.

    Non-finite floats (e.g. an infinite likelihood margin) become ``null`` so the output
    is strict JSON that any dashboard can parse.
    """
    data = asdict(decision) if is_dataclass(decision) else dict(decision)
    out = {key: _finite_or_none(val) for key, val in data.items()}
    out['danger'] = bool(danger)
    return out


def encode(decision: Any, *, danger: bool) -> str:
    """The JSON text of a decision as on the ``actions`` topic (without ``schema``)."""
    return json.dumps(decision_to_dict(decision, danger=danger), sort_keys=True,
                      allow_nan=False)
