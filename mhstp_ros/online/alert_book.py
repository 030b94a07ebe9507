"""The alerts of one source and their life cycle: raise, repeat, escalate, acknowledge (pure).

:class:`AlertBook` turns parsed ``actions`` messages into :class:`AlertRecord` messages,
writes each to the :class:`AlertJournal` before it is handed out for publishing, and keeps
the escalation schedule on a steady clock the caller passes in (seconds of
``time.monotonic`` in the node, anything monotone in tests).

Life cycle: a danger action opens an alert (``raised``); a repeat of the same body's class
within the policy's ``debounce_s`` (open alert) or ``cooldown_s`` (acknowledged alert) is
folded into it (event ``repeated``); an open alert is re-sent every ``escalation_period_s``
with ``resends`` + 1 (event ``resent``) until an acknowledgement moves it to
``acknowledged`` or ``resolved``. At start every open alert of the journal is handed out
again (event ``restored``) and the sequence numbers continue.

Early warnings: a provisional danger action (its run still going on) opens a ``suspected``
alert (:meth:`AlertBook.on_suspect`), open like a raised one (journaled, escalated,
restored). The run's final decision names it (``suspected_label``, same body and run
start): the same label turns it into ``raised`` (event ``confirmed``, same id), another
into ``withdrawn`` (event ``withdrawn``), and a final danger label then opens its own
alert (:meth:`AlertBook.on_final`). A suspected alert a caregiver already acknowledged or
resolved keeps that state; the message still says ``confirmed`` or ``withdrawn``.
"""

from __future__ import annotations

import uuid
from collections.abc import Callable, Mapping
from typing import Any

from mhstp_ros.online.alert_journal import AlertJournal, JournalError
from mhstp_ros.online.alert_policy import SEVERITIES, AlertPolicy
from mhstp_ros.online.alert_records import Ack, AckError, AlertRecord, record_from_action


class AlertBook:
    """Open and recent alerts of one source, backed by a journal.

    Args:
        policy: severities, debounce and cooldown.
        source_id: the robot / camera id written into every alert.
        journal: where records are appended (``None``: memory only, for tests).
        escalation_period_s: re-send period of an open alert (steady clock, s); 0 = never.
        on_journal_error: called with the error when a record cannot be written; the
            record is handed out anyway (an alert is never held back by a full disk).
    """

    def __init__(self, policy: AlertPolicy, source_id: str, *,
                 journal: AlertJournal | None = None, escalation_period_s: float = 0.0,
                 on_journal_error: Callable[[JournalError], None] | None = None) -> None:
        if escalation_period_s < 0:
            raise ValueError(f'escalation_period_s must be >= 0, got {escalation_period_s}')
        self.policy = policy
        self.source_id = source_id
        self.journal = journal
        self.escalation_period_s = float(escalation_period_s)
        self.on_journal_error = on_journal_error
        self.records: dict[str, AlertRecord] = dict(journal.records) if journal else {}
        self._next_seq = journal.next_seq if journal else 1
        self._last_sent: dict[str, float] = {}
        self._latest: dict[tuple[int, str], str] = {}
        #: (body, run start) -> id of the run's suspected alert, until its final decision
        self._suspected: dict[tuple[int, float | None], str] = {}
        for r in sorted(self.records.values(), key=lambda r: r.seq):
            self._latest[(r.body, r.label)] = r.id
            if r.state == 'suspected':
                self._suspected[(r.body, r.t_start)] = r.id

    # -- queries -------------------------------------------------------------------------
    def open_alerts(self) -> list[AlertRecord]:
        """Alerts waiting for a caregiver, by sequence number."""
        return sorted((r for r in self.records.values() if r.is_open), key=lambda r: r.seq)

    # -- changes (each returns the records to publish, already journaled) ----------------
    def restore(self, now: float, steady: float) -> list[AlertRecord]:
        """Every open alert of the journal, to publish again at start (event ``restored``)."""
        return [self._commit(r.evolve(event='restored', updated=now), steady)
                for r in self.open_alerts()]

    def on_action(self, action: Mapping[str, Any], now: float, steady: float
                  ) -> AlertRecord:
        """The alert message for one danger action (new, or a repeat of an existing one).

        Args:
            action: the parsed ``actions`` JSON (``label`` present).
            now: header stamp (s, the node's clock).
            steady: steady time (s).
        """
        label = str(action['label'])
        cls = self.policy.for_label(label)
        new = record_from_action(action, alert_id=uuid.uuid4().hex, seq=self._next_seq,
                                 source_id=self.source_id,
                                 severity=cls.severity_for(_number(action.get('confidence'))),
                                 now=now)
        old = self.records.get(self._latest.get((new.body, label), ''))
        if old is not None and self._joins(old, new, cls.debounce_s, cls.cooldown_s):
            repeat = old.evolve(
                event='repeated', repeats=old.repeats + 1, updated=now,
                t_end=new.t_end, t_decided=new.t_decided, confidence=new.confidence,
                stage=new.stage, reason=new.reason,
                severity=max(old.severity, new.severity, key=SEVERITIES.index))
            return self._commit(repeat, steady)
        self._next_seq += 1
        self._latest[(new.body, label)] = new.id
        return self._commit(new, steady)

    def on_suspect(self, action: Mapping[str, Any], now: float, steady: float
                   ) -> AlertRecord:
        """The ``suspected`` alert for a provisional danger action (its run goes on).

        Arguments as :meth:`on_action`; within the debounce of an open alert of the same
        body and class it is a repeat of that alert instead.
        """
        label = str(action['label'])
        cls = self.policy.for_label(label)
        new = record_from_action(action, alert_id=uuid.uuid4().hex, seq=self._next_seq,
                                 source_id=self.source_id,
                                 severity=cls.severity_for(_number(action.get('confidence'))),
                                 now=now).evolve(state='suspected', event='suspected')
        old = self.records.get(self._latest.get((new.body, label), ''))
        if old is not None and old.is_open and \
                self._joins(old, new, cls.debounce_s, cls.cooldown_s):
            return self.on_action(action, now, steady)
        self._next_seq += 1
        self._latest[(new.body, label)] = new.id
        self._suspected[(new.body, new.t_start)] = new.id
        return self._commit(new, steady)

    def on_final(self, action: Mapping[str, Any], now: float, steady: float, *,
                 alert: bool) -> list[AlertRecord]:
        """The messages for a final decision whose run had a provisional one.

        ``action`` carries ``suspected_label``; ``alert``: whether the final decision is a
        danger action itself. Returns the confirmation, or the withdrawal followed (when
        ``alert``) by the final decision's own alert; without a suspected alert of this run
        (e.g. it was folded into another), what :meth:`on_action` gives.
        """
        record = record_from_action(action, alert_id='', seq=1, source_id=self.source_id,
                                    severity='info', now=now)
        old = self.records.get(self._suspected.pop((record.body, record.t_start), ''))
        if old is None:
            return [self.on_action(action, now, steady)] if alert else []
        times = dict(updated=now, t_end=record.t_end, t_decided=record.t_decided)
        if record.label == old.label:
            cls = self.policy.for_label(old.label)
            confirmed = old.evolve(
                state='raised' if old.state == 'suspected' else old.state, event='confirmed',
                confidence=record.confidence, stage=record.stage, reason=record.reason,
                severity=max(old.severity, cls.severity_for(record.confidence),
                             key=SEVERITIES.index), **times)
            return [self._commit(confirmed, steady)]
        self._last_sent.pop(old.id, None)
        withdrawn = old.evolve(
            state='resolved' if old.state == 'resolved' else 'withdrawn', event='withdrawn',
            reason=f'{record.reason}; decided {record.label}', **times)
        out = [self._commit(withdrawn, steady)]
        if alert:
            out.append(self.on_action(action, now, steady))
        return out

    @staticmethod
    def _joins(old: AlertRecord, new: AlertRecord, debounce_s: float, cooldown_s: float
               ) -> bool:
        window = debounce_s if old.is_open else (
            cooldown_s if old.state == 'acknowledged' else 0.0)
        if window <= 0 or old.t_end is None or new.t_start is None:
            return False
        return new.t_start - old.t_end <= window

    def acknowledge(self, ack: Ack, now: float, steady: float) -> AlertRecord | None:
        """Apply an acknowledgement; the state-change message, or ``None`` if no change.

        Raises:
            AckError: ``unknown_id`` when no alert of this source has the id.
        """
        old = self.records.get(ack.id)
        if old is None:
            raise AckError('unknown_id', f'no alert {ack.id!r} from source '
                                         f'{self.source_id!r}')
        if old.state == ack.state or old.state in ('resolved', 'withdrawn'):
            return None  # nothing changes: closed for good, or already in that state
        changed = old.evolve(state=ack.state, event=ack.state, updated=now,
                             acknowledged_by=old.acknowledged_by or ack.by,
                             acknowledged_at=(old.acknowledged_at
                                              if old.acknowledged_at is not None else now))
        self._last_sent.pop(ack.id, None)
        return self._commit(changed, steady)

    def due(self, now: float, steady: float) -> list[AlertRecord]:
        """Open alerts not sent for ``escalation_period_s``, re-sent (``resends`` + 1)."""
        if self.escalation_period_s <= 0:
            return []
        out = []
        for r in self.open_alerts():
            if steady - self._last_sent.get(r.id, steady) >= self.escalation_period_s:
                out.append(self._commit(r.evolve(event='resent', resends=r.resends + 1,
                                                 updated=now), steady))
        return out

    def _commit(self, record: AlertRecord, steady: float) -> AlertRecord:
        self.records[record.id] = record
        if record.is_open:
            self._last_sent[record.id] = steady
        if self.journal is not None:
            try:
                self.journal.append(record)
            except JournalError as exc:
                if self.on_journal_error is None:
                    raise
                self.on_journal_error(exc)
            if len(self.records) > len(self.journal.records) + 1000:
                self._forget_closed()
        return record

    def _forget_closed(self) -> None:
        """After a compaction, drop closed alerts from memory too (bounded memory)."""
        keep = set(self.journal.records) if self.journal else set()
        self.records = {k: r for k, r in self.records.items() if r.is_open or k in keep}
        self._latest = {k: i for k, i in self._latest.items() if i in self.records}


def _number(value: Any) -> float | None:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    return float(value)
