"""The alert record a caregiver dashboard reads, and the acknowledgement it sends (pure).

An alert is one JSON object on ``alerts`` (and one line of the journal). Every message
about the same alert carries the same ``id``; ``event`` says what this message reports and
``state`` where the alert stands afterwards. docs/ros_nodes.md ("Alert records") documents every
field; :data:`FIELDS` is the list the code checks a journal line against.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

from mhstp_ros.errors import DataError

#: ``schema`` of an alert record (on ``alerts`` and in the journal).
ALERT_SCHEMA = 1
#: ``schema`` of an acknowledgement this code reads (absent = 1).
ACK_SCHEMA = 1
#: States of an alert. ``suspected`` and ``withdrawn`` are the early warning's: an alert
#: opened while the action is still going on, withdrawn if the final decision disagrees.
STATES = ('suspected', 'raised', 'withdrawn', 'acknowledged', 'resolved')
#: States in which an alert needs a caregiver (re-published on restart and by escalation).
OPEN_STATES = frozenset({'suspected', 'raised'})
#: What one message reports: a new alert, a repeat folded into it (debounce / cooldown), an
#: escalation re-send, a state change, or a re-publication after a restart; an early
#: warning opens an alert with ``suspected``, which the action's final decision turns into
#: ``confirmed`` (state ``raised``) or ``withdrawn``.
EVENTS = ('raised', 'repeated', 'resent', 'acknowledged', 'resolved', 'restored',
          'suspected', 'confirmed', 'withdrawn')
#: States an acknowledgement may ask for.
ACK_STATES = ('acknowledged', 'resolved')


@dataclass(frozen=True)
class AlertRecord:
    """One alert as published (docs/ros_nodes.md, "Alert records", gives each field's meaning)."""

    id: str
    seq: int
    source_id: str
    body: int
    label: str
    severity: str
    state: str
    event: str
    confidence: float | None
    stage: int | None
    t_start: float | None
    t_end: float | None
    t_decided: float | None
    reason: str
    rejected_label: str
    stamp: float
    updated: float
    resends: int = 0
    repeats: int = 0
    acknowledged_by: str = ''
    acknowledged_at: float | None = None
    schema: int = ALERT_SCHEMA
    kind: str = 'alert'
    danger: bool = True

    @property
    def is_open(self) -> bool:
        """Waiting for a caregiver (not acknowledged, resolved or withdrawn)."""
        return self.state in OPEN_STATES

    def evolve(self, **changes: Any) -> AlertRecord:
        """A copy with ``changes`` (records are immutable)."""
        return replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """The JSON-ready dict (non-finite numbers as ``None``)."""
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                for k, v in asdict(self).items()}

    def to_json(self) -> str:
        """The strict-JSON text published on ``alerts`` and written to the journal."""
        return json.dumps(self.to_dict(), sort_keys=True, allow_nan=False)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> AlertRecord:
        """Rebuild a record (a journal line); ``DataError`` naming what is wrong."""
        if data.get('kind') != 'alert':
            raise DataError(f'not an alert record (kind {data.get("kind")!r})')
        if data.get('schema') != ALERT_SCHEMA:
            raise DataError(f'alert schema {data.get("schema")!r}; this version reads '
                            f'{ALERT_SCHEMA}')
        names = {f.name for f in fields(cls)}
        missing = sorted(n for n in names if n not in data)
        if missing:
            raise DataError(f'alert record without {missing}')
        values = {n: data[n] for n in names}
        if not isinstance(values['id'], str) or not values['id']:
            raise DataError('alert record with an empty or non-string id')
        if isinstance(values['seq'], bool) or not isinstance(values['seq'], int) or \
                values['seq'] < 1:
            raise DataError(f'alert record with seq {values["seq"]!r} (a positive integer)')
        if values['state'] not in STATES or values['event'] not in EVENTS:
            raise DataError(f'alert record with state {values["state"]!r} / event '
                            f'{values["event"]!r}')
        return cls(**values)


def record_from_action(action: Mapping[str, Any], *, alert_id: str, seq: int,
                       source_id: str, severity: str, now: float) -> AlertRecord:
    """A new ``raised`` alert for one parsed ``actions`` message.

    Args:
        action: the action JSON as a dict (``label`` present; other fields may be absent).
        alert_id: unique id.
        seq: the source's sequence number.
        source_id: the robot / camera id.
        severity: from the alert policy.
        now: header stamp (s).
    """
    def num(name: str) -> float | None:
        v = action.get(name)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            return None
        return float(v)

    body = action.get('body')
    stage = action.get('stage')
    return AlertRecord(
        id=alert_id, seq=seq, source_id=source_id,
        body=body if isinstance(body, int) and not isinstance(body, bool) else -1,
        label=str(action['label']), severity=severity, state='raised', event='raised',
        confidence=num('confidence'),
        stage=stage if isinstance(stage, int) and not isinstance(stage, bool) else None,
        t_start=num('t_start'), t_end=num('t_end'), t_decided=num('t_decided'),
        reason=str(action.get('reason') or ''),
        rejected_label=str(action.get('rejected_label') or ''), stamp=now, updated=now)


@dataclass(frozen=True)
class Ack:
    """One acknowledgement: alert ``id``, who (``by``) and the state asked for."""

    id: str
    by: str
    state: str = 'acknowledged'


class AckError(ValueError):
    """An acknowledgement refused; ``reason`` is the diagnostics key, ``detail`` the why."""

    def __init__(self, reason: str, detail: str) -> None:
        self.reason = reason
        self.detail = detail
        super().__init__(f'{reason}: {detail}')


def parse_ack(text: str) -> Ack:
    """Parse ``{"id": ..., "by": ...[, "state": "acknowledged" | "resolved"]}``.

    Raises:
        AckError: reasons ``malformed_json``, ``not_an_object``, ``unsupported_schema``,
            ``missing_id``, ``missing_by``, ``bad_state``.
    """
    try:
        data = json.loads(text)
    except (json.JSONDecodeError, RecursionError) as exc:
        raise AckError('malformed_json', f'{exc}: {text[:80]!r}') from None
    if not isinstance(data, dict):
        raise AckError('not_an_object', f'a JSON {type(data).__name__}: {text[:80]!r}')
    schema = data.get('schema', ACK_SCHEMA)
    if schema != ACK_SCHEMA:
        raise AckError('unsupported_schema', f'schema {schema!r}; this node reads {ACK_SCHEMA}')
    alert_id, by = data.get('id'), data.get('by')
    if not isinstance(alert_id, str) or not alert_id:
        raise AckError('missing_id', f'no string "id": {text[:80]!r}')
    if not isinstance(by, str) or not by.strip():
        raise AckError('missing_by', f'no string "by" (who acknowledges): {text[:80]!r}')
    state = data.get('state', 'acknowledged')
    if state not in ACK_STATES:
        raise AckError('bad_state', f'"state" {state!r}; allowed: {" | ".join(ACK_STATES)}')
    return Ack(alert_id, by.strip(), state)


def encode_ack(alert_id: str, by: str, state: str = 'acknowledged') -> str:
    """The ``alert_acks`` JSON text of one acknowledgement (what a dashboard sends)."""
    return json.dumps({'schema': ACK_SCHEMA, 'id': alert_id, 'by': by, 'state': state},
                      sort_keys=True)
