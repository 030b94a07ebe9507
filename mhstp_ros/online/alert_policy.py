"""Severity, debounce and cooldown of caregiver alerts, per class, from a YAML file (pure).

The policy never decides *whether* a danger action alerts (that is
:class:`mhstp_ros.online.danger.DangerPolicy`): it decides how loud the alert is and when a
repeat of the same body's same class is folded into an alert that already exists instead
of opening a new one. A detected danger is never dropped: below ``min_confidence`` the
alert still goes out, with ``low_confidence_severity``.

File format (every key optional; ``default`` applies to classes not listed)::

    schema: 1
    default: {severity: high, min_confidence: 0.0, low_confidence_severity: low,
              debounce_s: 0.0, cooldown_s: 0.0}
    classes:
      sit_down: {severity: medium, min_confidence: 0.6}
      unknown: {severity: low}

Times are on the stream clock (the actions' ``t_start`` / ``t_end``, s):

- ``debounce_s``: a decision starting at most this long after the end of the same body's
  still unacknowledged alert of the same class is the same event: it is folded into that
  alert (``repeats`` + 1, span extended) and re-published, not raised as a new alert.
- ``cooldown_s``: the same for an alert already acknowledged: a repeat within this time is
  published as a repeat of the acknowledged alert (the caregiver already knows), not as a
  new alert needing a new acknowledgement.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mhstp_ros.errors import ConfigError

#: Severities, least to most urgent.
SEVERITIES = ('info', 'low', 'medium', 'high', 'critical')
#: ``schema`` of the policy file this code reads.
POLICY_SCHEMA = 1
_FIELDS = ('severity', 'min_confidence', 'low_confidence_severity', 'debounce_s',
           'cooldown_s')


@dataclass(frozen=True)
class ClassPolicy:
    """How one class alerts.

    Attributes:
        severity: severity of an alert at or above ``min_confidence``.
        min_confidence: confidence (0..1) below which the alert gets
            ``low_confidence_severity``; an unknown (null) confidence counts as below
            unless this is 0.
        low_confidence_severity: severity below ``min_confidence``.
        debounce_s: stream-clock gap (s) within which a repeat joins an open alert; 0 = off.
        cooldown_s: stream-clock gap (s) within which a repeat joins an acknowledged
            alert; 0 = off.
    """

    severity: str = 'high'
    min_confidence: float = 0.0
    low_confidence_severity: str = 'low'
    debounce_s: float = 0.0
    cooldown_s: float = 0.0

    def severity_for(self, confidence: float | None) -> str:
        """The severity of an alert with this confidence (never "no alert")."""
        if self.min_confidence <= 0.0:
            return self.severity
        if confidence is None or not math.isfinite(confidence) or \
                confidence < self.min_confidence:
            return self.low_confidence_severity
        return self.severity


def _class_policy(data: Any, where: str, base: ClassPolicy) -> ClassPolicy:
    if not isinstance(data, Mapping):
        raise ConfigError(f'{where} must be a mapping of {", ".join(_FIELDS)}, got {data!r}')
    extra = sorted(set(data) - set(_FIELDS))
    if extra:
        raise ConfigError(f'{where}: unknown keys {extra} (allowed: {", ".join(_FIELDS)})')
    values = {name: getattr(base, name) for name in _FIELDS}
    values.update(data)
    for name in ('severity', 'low_confidence_severity'):
        if values[name] not in SEVERITIES:
            raise ConfigError(f'{where}.{name} must be one of {" | ".join(SEVERITIES)}, '
                              f'got {values[name]!r}')
    for name, high in (('min_confidence', 1.0), ('debounce_s', 86400.0),
                       ('cooldown_s', 86400.0)):
        v = values[name]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0.0 <= v <= high:
            raise ConfigError(f'{where}.{name} must be a number in [0, {high:g}], got {v!r}')
        values[name] = float(v)
    return ClassPolicy(**values)


@dataclass(frozen=True)
class AlertPolicy:
    """Per-class :class:`ClassPolicy`, with a default for classes not listed."""

    default: ClassPolicy = ClassPolicy()
    classes: Mapping[str, ClassPolicy] = field(default_factory=dict)

    def for_label(self, label: str) -> ClassPolicy:
        """The policy of ``label`` (the default when it is not listed)."""
        return self.classes.get(label, self.default)

    @classmethod
    def from_dict(cls, data: Any, source: str = 'alert policy') -> AlertPolicy:
        """Validate a parsed policy file.

        Raises:
            ConfigError: naming ``source`` and the key that is wrong.
        """
        if data is None:
            return cls()
        if not isinstance(data, Mapping):
            raise ConfigError(f'{source}: expected a mapping with default / classes')
        extra = sorted(set(data) - {'schema', 'default', 'classes'})
        if extra:
            raise ConfigError(f'{source}: unknown keys {extra} (allowed: schema, default, '
                              'classes)')
        schema = data.get('schema', POLICY_SCHEMA)
        if schema != POLICY_SCHEMA:
            raise ConfigError(f'{source}: schema {schema!r}; this version reads '
                              f'{POLICY_SCHEMA}')
        default = _class_policy(data.get('default') or {}, f'{source}: default', ClassPolicy())
        classes_data = data.get('classes') or {}
        if not isinstance(classes_data, Mapping):
            raise ConfigError(f'{source}: classes must map class names to settings')
        classes = {str(name): _class_policy(v or {}, f'{source}: classes.{name}', default)
                   for name, v in classes_data.items()}
        return cls(default, classes)

    @classmethod
    def load(cls, path: str | Path) -> AlertPolicy:
        """Read a YAML policy file (``ConfigError`` if missing or invalid)."""
        import yaml

        p = Path(path)
        try:
            data = yaml.safe_load(p.read_text())
        except OSError as exc:
            raise ConfigError(f'alert policy {p}: cannot read ({exc.strerror})') from None
        except yaml.YAMLError as exc:
            raise ConfigError(f'alert policy {p}: not YAML ({exc})') from None
        return cls.from_dict(data, f'alert policy {p}')

    def check_labels(self, labels: set[str] | frozenset[str]) -> None:
        """Refuse classes the alert stage can never raise (a typo would go unnoticed)."""
        unused = sorted(set(self.classes) - set(labels) - {'unknown'})
        if unused:
            raise ConfigError(f'alert policy names classes that never alert: {unused} '
                              f'(danger_labels: {sorted(labels)})')
