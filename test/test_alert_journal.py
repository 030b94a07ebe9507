"""Alert policy, records, book and journal (pure core, no ROS).

Actions are synthetic dicts (labelled: the alert core only routes labels and stamps; it
computes nothing from skeletons). Journals live in ``tmp_path``.
"""

from __future__ import annotations

import json

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mhstp_ros.errors import ConfigError
from mhstp_ros.online.alert_book import AlertBook
from mhstp_ros.online.alert_journal import AlertJournal, JournalError, default_journal_path
from mhstp_ros.online.alert_policy import AlertPolicy
from mhstp_ros.online.alert_records import (
    STATES,
    Ack,
    AckError,
    AlertRecord,
    encode_ack,
    parse_ack,
)


def action(label: str = 'bend', body: int = 1, t_start: float = 1.0, t_end: float = 2.0,
           confidence: float | None = 0.9) -> dict:
    return {'schema': 1, 'label': label, 'body': body, 't_start': t_start, 't_end': t_end,
            't_decided': t_end + 0.3, 'confidence': confidence, 'stage': 2,
            'reason': 'neutral', 'rejected_label': ''}


def book(tmp_path, policy: AlertPolicy | None = None, **kwargs) -> AlertBook:
    journal = AlertJournal(tmp_path / 'alerts.jsonl', **kwargs)
    return AlertBook(policy or AlertPolicy(), 'robot1', journal=journal,
                     escalation_period_s=10.0)


# -- policy -------------------------------------------------------------------------------
def test_below_min_confidence_still_alerts_with_the_lower_severity(tmp_path):
    policy = AlertPolicy.from_dict({'classes': {'bend': {'severity': 'critical',
                                                         'min_confidence': 0.6}}})
    b = AlertBook(policy, 'r')
    low = b.on_action(action(confidence=0.3), 0.0, 0.0)
    unknown = b.on_action(action(body=2, confidence=None), 0.0, 0.0)
    high = b.on_action(action(body=3, confidence=0.8), 0.0, 0.0)
    assert (low.event, low.state, low.severity) == ('raised', 'raised', 'low')
    assert unknown.severity == 'low' and high.severity == 'critical'
    assert AlertBook(AlertPolicy(), 'r').on_action(action(), 0, 0).severity == 'high'


@pytest.mark.parametrize('data, match', [
    ({'classes': {'bend': {'severity': 'loud'}}}, 'severity must be one of'),
    ({'classes': {'bend': {'min_confidence': 2}}}, r'min_confidence must be a number'),
    ({'classes': {'bend': {'debounce': 1}}}, 'unknown keys'),
    ({'schema': 2}, 'schema 2'),
    ({'defaults': {}}, 'unknown keys'),
])
def test_a_bad_policy_names_the_key(data, match):
    with pytest.raises(ConfigError, match=match):
        AlertPolicy.from_dict(data)


def test_policy_file_and_unused_class(tmp_path):
    p = tmp_path / 'policy.yaml'
    p.write_text('default: {severity: medium}\nclasses:\n  bnd: {cooldown_s: 5}\n')
    policy = AlertPolicy.load(p)
    assert policy.for_label('walk').severity == 'medium'
    assert policy.for_label('bnd').severity == 'medium'  # inherits the default
    with pytest.raises(ConfigError, match="never alert: \\['bnd'\\]"):
        policy.check_labels({'bend'})
    with pytest.raises(ConfigError, match='cannot read'):
        AlertPolicy.load(tmp_path / 'none.yaml')


# -- debounce and cooldown ----------------------------------------------------------------
def test_debounce_folds_a_close_repeat_into_the_open_alert():
    policy = AlertPolicy.from_dict({'default': {'debounce_s': 2.0}})
    b = AlertBook(policy, 'r')
    first = b.on_action(action(t_start=1.0, t_end=2.0), 0, 0)
    repeat = b.on_action(action(t_start=3.5, t_end=4.0), 0, 0)    # 1.5 s after: same event
    other_body = b.on_action(action(body=2, t_start=3.5, t_end=4.0), 0, 0)
    far = b.on_action(action(t_start=7.0, t_end=8.0), 0, 0)       # 3 s after: a new alert
    assert repeat.id == first.id and repeat.event == 'repeated' and repeat.repeats == 1
    assert repeat.t_start == 1.0 and repeat.t_end == 4.0 and repeat.seq == first.seq
    assert other_body.id != first.id and far.id != first.id
    assert [r.seq for r in (first, other_body, far)] == [1, 2, 3]


def test_cooldown_applies_after_acknowledgement_only():
    policy = AlertPolicy.from_dict({'default': {'debounce_s': 0.0, 'cooldown_s': 5.0}})
    b = AlertBook(policy, 'r')
    first = b.on_action(action(t_start=1.0, t_end=2.0), 0, 0)
    assert b.on_action(action(t_start=3.0, t_end=4.0), 0, 0).id != first.id  # no debounce
    second = b.records[max(b.records, key=lambda i: b.records[i].seq)]
    b.acknowledge(Ack(second.id, 'nurse'), 1.0, 1.0)
    within = b.on_action(action(t_start=6.0, t_end=7.0), 0, 0)
    assert within.id == second.id and within.state == 'acknowledged'
    assert within.event == 'repeated'
    after = b.on_action(action(t_start=20.0, t_end=21.0), 0, 0)
    assert after.id != second.id and after.state == 'raised'


# -- acknowledgement and escalation -------------------------------------------------------
def test_escalation_resends_until_acknowledged():
    b = AlertBook(AlertPolicy(), 'r', escalation_period_s=10.0)
    a = b.on_action(action(), 100.0, 0.0)
    assert b.due(100.0, 9.9) == []
    resent = b.due(110.0, 10.0)
    assert [(r.id, r.event, r.resends) for r in resent] == [(a.id, 'resent', 1)]
    assert b.due(110.0, 15.0) == []
    assert b.due(120.0, 20.0)[0].resends == 2
    acked = b.acknowledge(Ack(a.id, 'nurse'), 121.0, 21.0)
    assert (acked.state, acked.event, acked.acknowledged_by, acked.acknowledged_at) == \
        ('acknowledged', 'acknowledged', 'nurse', 121.0)
    assert b.due(200.0, 100.0) == [] and b.open_alerts() == []
    assert b.acknowledge(Ack(a.id, 'other'), 122.0, 22.0) is None       # no change
    resolved = b.acknowledge(Ack(a.id, 'other', 'resolved'), 123.0, 23.0)
    assert resolved.state == 'resolved' and resolved.acknowledged_by == 'nurse'
    with pytest.raises(AckError, match='unknown_id'):
        b.acknowledge(Ack('nope', 'nurse'), 0, 0)
    assert AlertBook(AlertPolicy(), 'r').due(0, 1e9) == []              # 0 = never


@pytest.mark.parametrize('text, reason', [
    ('{oops', 'malformed_json'), ('[1]', 'not_an_object'), ('{"by": "n"}', 'missing_id'),
    ('{"id": "x"}', 'missing_by'), ('{"id": "x", "by": " "}', 'missing_by'),
    ('{"id": "x", "by": "n", "state": "raised"}', 'bad_state'),
    ('{"id": "x", "by": "n", "schema": 9}', 'unsupported_schema'),
])
def test_malformed_acks_name_what_is_wrong(text, reason):
    with pytest.raises(AckError) as info:
        parse_ack(text)
    assert info.value.reason == reason


def test_ack_round_trip():
    assert parse_ack(encode_ack('abc', 'nurse', 'resolved')) == Ack('abc', 'nurse', 'resolved')


# -- records ------------------------------------------------------------------------------
def test_record_json_has_every_documented_field_and_round_trips():
    r = AlertBook(AlertPolicy(), 'robot1').on_action(action(confidence=float('nan')), 5.0, 0)
    data = json.loads(r.to_json())
    assert data['confidence'] is None and data['schema'] == 1 and data['kind'] == 'alert'
    assert data['source_id'] == 'robot1' and data['danger'] is True
    assert data['state'] in STATES and data['t_decided'] == pytest.approx(2.3)
    assert AlertRecord.from_dict(data) == r.evolve(confidence=None)
    with pytest.raises(Exception, match='without'):
        AlertRecord.from_dict({k: v for k, v in data.items() if k != 'seq'})


# -- journal ------------------------------------------------------------------------------
def test_restart_restores_open_alerts_and_continues_the_sequence(tmp_path):
    b = book(tmp_path)
    a1 = b.on_action(action(body=1), 1.0, 0)
    a2 = b.on_action(action(body=2), 1.0, 0)
    b.acknowledge(Ack(a1.id, 'nurse'), 2.0, 0)
    b.journal.close()
    again = book(tmp_path)
    restored = again.restore(3.0, 0)
    assert [(r.id, r.event, r.state) for r in restored] == [(a2.id, 'restored', 'raised')]
    a3 = again.on_action(action(body=3), 4.0, 0)
    assert a3.seq == 3 and a3.id not in (a1.id, a2.id)
    assert again.records[a1.id].state == 'acknowledged'


def test_a_torn_last_line_is_skipped_with_a_warning_and_cut_off(tmp_path):
    b = book(tmp_path)
    a1 = b.on_action(action(body=1), 1.0, 0)
    a2 = b.on_action(action(body=2), 1.0, 0)
    b.journal.close()
    path = tmp_path / 'alerts.jsonl'
    whole = path.read_bytes()
    third = AlertBook(AlertPolicy(), 'robot1').on_action(action(body=3), 0, 0).evolve(seq=3)
    path.write_bytes(whole + third.to_json().encode()[:37])           # killed mid-write
    warnings: list[str] = []
    journal = AlertJournal(path, warn=warnings.append)
    assert [r.id for r in journal.open_records()] == [a1.id, a2.id]
    assert len(warnings) == 1 and 'torn last line' in warnings[0] and ':3:' in warnings[0]
    assert path.read_bytes() == whole and journal.next_seq == 3
    journal.append(third)
    journal.close()
    assert [r.seq for r in AlertJournal(path).open_records()] == [1, 2, 3]


def test_a_whole_last_record_without_its_newline_is_kept(tmp_path):
    b = book(tmp_path)
    a1 = b.on_action(action(), 1.0, 0)
    b.journal.close()
    path = tmp_path / 'alerts.jsonl'
    path.write_bytes(path.read_bytes().rstrip(b'\n'))
    journal = AlertJournal(path)
    assert [r.id for r in journal.open_records()] == [a1.id] and journal.warnings == []
    assert path.read_bytes().endswith(b'\n')


def test_a_corrupt_journal_is_refused_or_rotated_never_emptied(tmp_path):
    b = book(tmp_path)
    b.on_action(action(body=1), 1.0, 0)
    b.on_action(action(body=2), 1.0, 0)
    b.journal.close()
    path = tmp_path / 'alerts.jsonl'
    lines = path.read_text().splitlines()
    path.write_text('\n'.join([lines[0], 'garbage', lines[1]]) + '\n')
    content = path.read_text()
    with pytest.raises(JournalError, match=r'alerts.jsonl:2: line 2 is not an alert record'):
        AlertJournal(path)
    assert path.read_text() == content
    warnings: list[str] = []
    journal = AlertJournal(path, on_corrupt='rotate', warn=warnings.append)
    aside = list(tmp_path.glob('alerts.jsonl.corrupt-*'))
    assert len(aside) == 1 and aside[0].read_text() == content
    assert journal.open_records() == [] and 'moved to' in warnings[0]


def test_compaction_keeps_open_alerts_and_the_sequence(tmp_path):
    b = book(tmp_path, max_records=20)
    kept = b.on_action(action(body=99), 0.0, 0)
    for i in range(40):
        b.acknowledge(Ack(b.on_action(action(body=i), 0.0, 0).id, 'nurse'), 0.0, 0)
    path = tmp_path / 'alerts.jsonl'
    assert len(path.read_text().splitlines()) <= 20
    b.journal.close()
    journal = AlertJournal(path)
    assert [r.id for r in journal.open_records()] == [kept.id]
    assert journal.next_seq == 42


def test_default_journal_path_is_under_the_state_dir(monkeypatch, tmp_path):
    monkeypatch.setenv('XDG_STATE_HOME', str(tmp_path))
    assert default_journal_path('robot/1') == tmp_path / 'mhstp' / 'alerts-robot_1.jsonl'


@settings(max_examples=25, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 3), st.sampled_from(['bend', 'drink']),
                          st.booleans(), st.booleans()), min_size=1, max_size=25))
def test_ids_unique_and_sequence_monotone_across_reloads(tmp_path_factory, steps):
    """Property: whatever mix of actions, acks and restarts, ids never repeat and each new
    alert's sequence number is one more than the last, across journal reloads."""
    folder = tmp_path_factory.mktemp('prop')
    policy = AlertPolicy.from_dict({'default': {'debounce_s': 1.0}})
    b = AlertBook(policy, 'r', journal=AlertJournal(folder / 'j.jsonl'))
    seqs: dict[str, int] = {}
    for t, (body, label, ack, restart) in enumerate(steps):
        r = b.on_action(action(label, body, t_start=float(t), t_end=t + 0.5), 0.0, 0)
        if r.event == 'raised':
            assert r.id not in seqs and r.seq == len(seqs) + 1
            seqs[r.id] = r.seq
        else:
            assert seqs[r.id] == r.seq
        if ack:
            b.acknowledge(Ack(r.id, 'n'), 0.0, 0)
        if restart:
            b.journal.close()
            b = AlertBook(policy, 'r', journal=AlertJournal(folder / 'j.jsonl'))
            assert {x.id for x in b.restore(0.0, 0)} == {
                i for i, x in b.records.items() if x.is_open}
    b.journal.close()


def test_the_shipped_example_policy_loads_for_the_shipped_danger_labels():
    from pathlib import Path

    import yaml

    config = Path(__file__).resolve().parents[1] / 'config'
    policy = AlertPolicy.load(config / 'alert_policy.yaml')
    labels = yaml.safe_load((config / 'mhstp.yaml').read_text())['/**']['ros__parameters'][
        'danger_labels']
    policy.check_labels(set(labels))
    assert policy.for_label('bend').severity_for(0.4) == 'low'
    assert policy.for_label('stand_up').debounce_s == 2.0      # inherited from default


def test_a_second_writer_on_the_same_journal_is_refused(tmp_path):
    first = AlertJournal(tmp_path / 'j.jsonl')
    with pytest.raises(JournalError, match='in use by another process'):
        AlertJournal(tmp_path / 'j.jsonl')
    first.close()
    AlertJournal(tmp_path / 'j.jsonl').close()                 # released on close
