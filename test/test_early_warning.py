"""Early warning: provisional decisions of open runs, their settlement and alert states.

The recognizer is the SYNTHETIC two-action model of ``test_online`` (one arm raised
sideways, right or left, between rests); alert actions are synthetic dicts. Nothing here
needs ROS.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.special import logsumexp
from test_online import _config, _run, _sample, _stream

from mhstp_ros.errors import ConfigError
from mhstp_ros.evaluation.early_warning import Check, Replay, choose, outcome, provisional
from mhstp_ros.online.alert_book import AlertBook
from mhstp_ros.online.alert_journal import AlertJournal
from mhstp_ros.online.alert_policy import AlertPolicy
from mhstp_ros.online.decision import Decision
from mhstp_ros.online.early_warning import (
    EARLY_REASON,
    EarlySettings,
    EarlyWarning,
    both_leader,
)
from mhstp_ros.online.recognizer import OnlineRecognizer

EARLY = EarlySettings(scorer='stage2', threshold=0.5, min_windows=2, every=1, agree=1)


@pytest.fixture(scope='module')
def recognizer():
    rng = np.random.default_rng(0)
    samples = [_sample(side, i, rng) for side in ('right', 'left') for i in range(10)]
    return OnlineRecognizer(_config()).fit(samples)


def _split(decisions):
    return ([d for d in decisions if d.provisional], [d for d in decisions if not d.provisional])


@pytest.mark.parametrize('scorer', ['stage2', 'stage1', 'both'])
def test_provisional_label_comes_before_the_run_ends_and_is_confirmed(recognizer, scorer):
    pos, times, truth = _stream(np.random.default_rng(1))
    session = recognizer.new_session(early=EarlySettings(scorer, 0.5, 2, 1, 1))
    early, final = _split(_run(session, pos, times))
    assert [d.label for d in final] == [lab for lab, _, _ in truth]
    assert [d.label for d in early] == [lab for lab, _, _ in truth]
    for p, d, (_, _, end) in zip(early, final, truth, strict=True):
        assert p.reason == EARLY_REASON and p.t_start == d.t_start
        assert p.t_decided < d.t_decided and p.t_decided <= end + 1e-9   # during the action
        assert p.n_windows >= max(2, session.min_run_windows) and 0.5 <= p.confidence <= 1
        assert d.suspected_label == d.label                               # confirmed
    assert session.early.n_provisional == len(truth)


def test_a_wrong_provisional_label_is_withdrawn_by_the_final_decision(recognizer, monkeypatch):
    pos, times, truth = _stream(np.random.default_rng(2), order=('right', 'right'))
    monkeypatch.setattr(EarlyWarning, 'leader', lambda self, run: ('raise_left', 0.97, 2))
    early, final = _split(_run(recognizer.new_session(early=EARLY), pos, times))
    assert [d.label for d in early] == ['raise_left', 'raise_left']       # one per run
    assert [d.label for d in final] == ['raise_right', 'raise_right']
    assert all(d.suspected_label == 'raise_left' for d in final)          # withdrawn


@pytest.mark.parametrize('s1, s2, expected, asked', [
    (('bend', 0.99), ('bend', 0.95), ('bend', 0.95, 2), True),
    (('bend', 0.99), ('walk', 1.0), ('', 0.0, 2), True),
    (('bend', 0.5), ('bend', 1.0), ('bend', 0.5, 1), False),    # stage 1 cannot raise
    (('walk', 0.99), ('walk', 1.0), ('walk', 0.99, 1), False),  # not watched
])
def test_both_asks_stage2_only_when_stage1_could_raise(recognizer, monkeypatch, s1, s2,
                                                       expected, asked):
    calls = []

    def best(self, run, scorer):
        calls.append(scorer)
        return s1 if scorer == 'stage1' else s2

    monkeypatch.setattr(EarlyWarning, '_best', best)
    w = EarlyWarning(recognizer, EarlySettings('both', 0.9, 1, 1, 1), ['bend'])
    assert w.leader(None) == expected and ('stage2' in calls) == asked
    got = both_leader(s1, s2)           # what the evaluation composes from its records
    assert w.raises(*got) == w.raises(*expected[:2])


def test_only_watched_labels_and_off_by_default(recognizer):
    pos, times, _ = _stream(np.random.default_rng(3))
    watched = recognizer.new_session(early=EARLY, early_labels=['raise_left'])
    early, final = _split(_run(watched, pos, times))
    assert [d.label for d in early] == ['raise_left']
    assert [d.suspected_label for d in final] == ['', 'raise_left', '']
    plain = _run(recognizer.new_session(), pos, times)
    assert not any(d.provisional or d.suspected_label for d in plain)
    assert [d.label for d in plain] == [d.label for d in final]          # same decisions


def test_the_open_run_snapshot_leaves_the_run_open(recognizer):
    pos, times, truth = _stream(np.random.default_rng(4), order=('right',))
    session = recognizer.new_session()
    seen = []
    for t, p in zip(times, pos, strict=True):
        session.push(0, t, p)
        run = session.tracker.open_run(0)
        if run is not None:
            seen.append(len(run.vecs))
    assert seen and seen == sorted(seen) and seen[-1] >= 3      # grows while it goes on
    assert session.tracker.open_run(0) is None                  # ended at the rest after it


def test_forward_scores_match_the_log_space_forward_pass(recognizer):
    g = recognizer.classifier_.stage1.graph_
    rng = np.random.default_rng(0)
    x = g.means_[rng.integers(0, len(g.means_), 7)] + 0.05 * rng.normal(size=(7, g.n_features_in_))
    lb = g.log_emission(x)
    with np.errstate(divide='ignore'):
        alpha = np.log(g.startprob_) + lb[0]
        for t in range(1, len(lb)):
            alpha = logsumexp(alpha[:, :, None] + np.log(g.transmat_), axis=1) + lb[t]
    ref = logsumexp(alpha, axis=1) + g.class_log_prior_
    got = g.forward_scores(x)
    assert np.array_equal(np.isinf(ref), np.isinf(got))
    np.testing.assert_allclose(got[np.isfinite(ref)], ref[np.isfinite(ref)], rtol=1e-9)


@pytest.mark.parametrize('changes, match', [
    ({'scorer': 'stage3'}, 'scorer must be one of'),
    ({'threshold': 0.0}, r'threshold must be in \(0, 1\]'),
    ({'every': 0}, 'every must be an integer'),
    ({'agree': 1.5}, 'agree must be an integer'),
])
def test_bad_settings_are_refused(changes, match):
    with pytest.raises(ConfigError, match=match):
        EarlySettings(**changes).validate()


# -- the evaluation's replay of recorded checks ---------------------------------------------
def _check(run_start, n, label, conf, t=None):
    return Check(0, run_start, run_start + 0.2 * n if t is None else t, run_start + 0.2 * n,
                 n, {'stage2': (label, conf)})


def test_recorded_checks_give_the_live_rule_and_the_outcome_counts():
    danger = frozenset({'bend'})
    checks = [_check(1.0, 2, 'walk', 0.9), _check(1.0, 3, 'bend', 0.95),
              _check(1.0, 4, 'bend', 0.99),                      # one per run
              _check(10.0, 2, 'bend', 0.6), _check(10.0, 3, 'bend', 0.99)]
    s = EarlySettings('stage2', 0.9, 2, 1, 1)
    assert [(c.run_start, c.n_windows) for c in provisional(checks, danger=danger,
                                                            settings=s, min_run_windows=2)] \
        == [(1.0, 3), (10.0, 3)]
    two = EarlySettings('stage2', 0.9, 2, 1, 2)                  # two agreeing checks
    assert [c.n_windows for c in provisional(checks, two, danger, 2)] == [4]
    final = [Decision(0, 'bend', 1.0, 2, 1.0, 3.0, 3.5, math.nan, 10),
             Decision(0, 'walk', 1.0, 2, 10.0, 12.0, 12.5, math.nan, 10)]
    rp = Replay(final, checks, [('bend', 0.8, 3.2), ('walk', 9.8, 12.2)], 3600.0)
    res = outcome([rp], s, danger, 2)
    assert (res.n_instances, res.early_hits, res.final_hits) == (1, 1, 1)
    assert res.false_suspected == 1 and res.withdrawn_false == 1 and res.false_final == 0
    assert res.gains == pytest.approx([3.5 - 1.6]) and res.per_hour(1) == pytest.approx(1.0)
    assert choose([res, outcome([rp], two, danger, 2)]).settings == two  # no false suspicion


# -- alert states ---------------------------------------------------------------------------
def _action(label='bend', t_start=1.0, t_decided=1.6, **more):
    return {'schema': 2, 'label': label, 'body': 3, 't_start': t_start, 't_end': t_decided,
            't_decided': t_decided, 'confidence': 0.9, 'stage': 2, 'reason': 'x', **more}


def _book(tmp_path):
    return AlertBook(AlertPolicy(), 'robot1', journal=AlertJournal(tmp_path / 'a.jsonl'),
                     escalation_period_s=5.0)


def test_suspected_then_confirmed_keeps_the_id_and_survives_a_restart(tmp_path):
    book = _book(tmp_path)
    s = book.on_suspect(_action(provisional=True), 0.0, 0.0)
    assert (s.state, s.event, s.seq) == ('suspected', 'suspected', 1) and s.is_open
    assert [r.id for r in book.due(6.0, 6.0)] == [s.id]           # escalates like a raised one
    book.journal.close()
    restarted = _book(tmp_path)                                   # journal round trip
    assert [(r.id, r.event) for r in restarted.restore(7.0, 7.0)] == [(s.id, 'restored')]
    (c,) = restarted.on_final(_action(t_decided=3.0, suspected_label='bend'), 8.0, 8.0,
                              alert=True)
    assert (c.id, c.state, c.event, c.t_decided, c.seq) == (s.id, 'raised', 'confirmed', 3.0, 1)
    restarted.journal.close()
    assert _book(tmp_path).records[s.id].state == 'raised'


def test_suspected_then_withdrawn_and_the_final_danger_label_raises_its_own(tmp_path):
    book = _book(tmp_path)
    s = book.on_suspect(_action(provisional=True), 0.0, 0.0)
    w, r = book.on_final(_action(label='sit_down', suspected_label='bend', t_decided=3.0),
                         1.0, 1.0, alert=True)
    assert (w.id, w.state, w.event, w.label) == (s.id, 'withdrawn', 'withdrawn', 'bend')
    assert 'decided sit_down' in w.reason and not w.is_open
    assert (r.label, r.state, r.event) == ('sit_down', 'raised', 'raised') and r.id != s.id
    assert [a.id for a in book.open_alerts()] == [r.id]
    assert book.due(100.0, 100.0) == [book.records[r.id]]         # the withdrawn one is quiet
    s2 = book.on_suspect(_action(t_start=20.0, provisional=True), 2.0, 2.0)
    assert book.on_final(_action(label='walk', t_start=20.0, suspected_label='bend'), 3.0, 3.0,
                         alert=False)[0].state == 'withdrawn'
    assert book.records[s2.id].state == 'withdrawn'
    book.journal.close()
    assert {k: v.state for k, v in _book(tmp_path).records.items()} == {
        s.id: 'withdrawn', r.id: 'raised', s2.id: 'withdrawn'}


def test_an_acknowledged_suspicion_keeps_its_state_when_confirmed(tmp_path):
    from mhstp_ros.online.alert_records import Ack

    book = _book(tmp_path)
    s = book.on_suspect(_action(provisional=True), 0.0, 0.0)
    book.acknowledge(Ack(s.id, 'nurse'), 0.5, 0.5)
    (c,) = book.on_final(_action(suspected_label='bend'), 1.0, 1.0, alert=True)
    assert (c.id, c.state, c.event, c.acknowledged_by) == (s.id, 'acknowledged', 'confirmed',
                                                           'nurse')

