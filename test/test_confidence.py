"""Confidence calibration: ECE and reliability bins by hand, the temperature / Platt fits on
labelled SYNTHETIC score sets, and the maps' metadata form."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.special import softmax

from mhstp_ros.errors import ModelError
from mhstp_ros.evaluation.calibration import (
    ConfidenceRecords,
    calibration_summary,
    expected_calibration_error,
    format_calibration,
    reliability_bins,
    render_reliability,
)
from mhstp_ros.learn.confidence import (
    MIN_RUNS,
    ConfidenceMap,
    binary_nll,
    fit_confidence_map,
    fit_smoothed_temperature,
    top_log_odds,
)
from mhstp_ros.online.confidence import RunConfidence
from mhstp_ros.online.decision import Decision


def test_ece_of_a_hand_computed_case():
    conf = [0.9, 0.9, 0.9, 0.9, 0.1, 0.1]
    right = [1, 1, 1, 0, 0, 1]
    # bin 9: 4 decisions, conf 0.9, accuracy 0.75; bin 1: 2 decisions, conf 0.1, accuracy 0.5
    want = 4 / 6 * 0.15 + 2 / 6 * 0.4
    assert expected_calibration_error(conf, right, n_bins=10) == pytest.approx(want)
    count, mean_conf, acc = reliability_bins(conf, right, n_bins=10)
    assert count.tolist() == [0, 2, 0, 0, 0, 0, 0, 0, 0, 4]
    assert mean_conf[9] == pytest.approx(0.9) and acc[1] == pytest.approx(0.5)
    assert np.isnan(acc[0])


def test_ece_is_zero_when_calibrated_and_one_goes_in_the_last_bin():
    assert expected_calibration_error([1.0, 1.0, 1.0], [1, 1, 1]) == 0.0
    assert expected_calibration_error([0.5] * 4, [1, 0, 1, 0]) == pytest.approx(0.0)
    assert expected_calibration_error([1.0, 1.0], [0, 0]) == pytest.approx(1.0)
    count, _, _ = reliability_bins([1.0, 0.0, 0.9999], [1, 0, 1], n_bins=15)
    assert count[14] == 2 and count[0] == 1
    assert np.isnan(expected_calibration_error([], []))
    with pytest.raises(ValueError, match=r'in \[0, 1\]'):
        expected_calibration_error([1.2], [1])
    with pytest.raises(ValueError, match='outcomes'):
        expected_calibration_error([0.5, 0.5], [1])


def _overconfident(n=600, k=5, sharpen=4.0, seed=0):
    """SYNTHETIC: labels drawn from softmax(z); the classifier reports ``sharpen * z``."""
    rng = np.random.default_rng(seed)
    z = rng.normal(scale=1.5, size=(n, k))
    y = np.array([rng.choice(k, p=p) for p in softmax(z, axis=1)])
    return sharpen * z, y, np.arange(n) % 3


def test_temperature_of_overconfident_scores_is_above_one_and_lowers_the_nll():
    scores, y, folds = _overconfident()
    t = fit_smoothed_temperature(scores, y)
    assert 2.5 < t < 6.0                                    # generated with 4
    cmap, report = fit_confidence_map(scores, y, folds)
    assert cmap.temperature > 1.0 and report['runs'] == len(y)
    k = np.argmax(scores, axis=1)
    before = ConfidenceMap('identity', 1.0).confidences(scores, k)
    after = cmap.confidences(scores, k)
    right = k == y
    assert binary_nll(after, right) < binary_nll(before, right)
    assert expected_calibration_error(after, right) < expected_calibration_error(before, right)
    # the published probability is the decided class's: after <= before for T > 1
    assert np.all(after <= before + 1e-12)
    assert report['held_out_nll']['identity'] > min(report['held_out_nll']['temperature'],
                                                    report['held_out_nll']['platt'])


def test_platt_is_chosen_when_the_best_class_is_often_wrong_whatever_its_margin():
    # SYNTHETIC: margins carry no information; decisions are right 60 % of the time
    rng = np.random.default_rng(1)
    n = 400
    scores = rng.normal(size=(n, 3)) * 10
    k = np.argmax(scores, axis=1)
    right = rng.random(n) < 0.6
    y = np.where(right, k, (k + 1) % 3)
    cmap, report = fit_confidence_map(scores, y, np.arange(n) % 3)
    assert report['chosen'] == 'platt' and cmap.method == 'platt'
    conf = cmap.confidences(scores, k)
    assert abs(conf.mean() - 0.6) < 0.05
    assert expected_calibration_error(conf, right) < 0.1


def test_all_right_held_out_runs_do_not_give_certainty():
    # SYNTHETIC separable: every decision right; the smoothed target keeps T finite
    rng = np.random.default_rng(2)
    n = 30
    y = np.arange(n) % 3
    scores = rng.normal(size=(n, 3))
    scores[np.arange(n), y] += 3.0
    cmap, _ = fit_confidence_map(scores, y, np.arange(n) % 3)
    conf = cmap.confidences(scores, y)
    assert conf.max() < 1.0 and conf.mean() > 0.8


def test_impossible_classes_and_too_few_runs():
    s = np.array([[0.0, -np.inf, -2.0], [-1.0, -np.inf, -np.inf]])
    # one possible class: infinite log-odds, certainty under either map
    assert np.isinf(top_log_odds(s, np.array([0, 0]), 1.0)[1])
    assert ConfidenceMap('platt', 1.0, 1.0, 0.0).confidence(s[1], 0) == pytest.approx(1.0)
    assert ConfidenceMap('temperature', 2.0).confidence(s[0], 1) == 0.0
    cmap, report = fit_confidence_map(s, np.array([0, 0]), [0, 1], fallback=0.5)
    assert cmap == ConfidenceMap('identity', 0.5) and report['runs'] == 2
    assert MIN_RUNS > 2


def test_map_metadata_round_trips_and_bad_metadata_is_named():
    cmap = ConfidenceMap('platt', 2.5, 0.8, -0.3)
    assert ConfidenceMap.from_dict(cmap.to_dict()) == cmap
    with pytest.raises(ModelError, match='method must be one of'):
        ConfidenceMap.from_dict({**cmap.to_dict(), 'method': 'isotonic'})
    with pytest.raises(ModelError, match='temperature must be > 0'):
        ConfidenceMap.from_dict({**cmap.to_dict(), 'temperature': 0.0})
    with pytest.raises(ModelError, match='slope must be a finite number'):
        ConfidenceMap.from_dict({**cmap.to_dict(), 'slope': None})
    with pytest.raises(ModelError, match='expected keys'):
        ConfidenceMap.from_dict({'method': 'platt'})


def test_records_summary_table_and_reliability_png(tmp_path):
    rec = ConfidenceRecords()
    rec.add([RunConfidence('a', 1.0, 0.8, stage=1, label='a'),
             RunConfidence('unknown', stage2_label='b', stage2_before=0.9, stage2_after=0.6,
                           stage=2, label='b'),
             RunConfidence('a', 1.0, 0.8, 'b', 0.7, 0.5, stage=0),      # novelty-rejected
             RunConfidence('a', 1.0, 0.8, stage=1, label='a')],
            ['a', 'a', 'b', 'a'])
    x = calibration_summary(rec, n_bins=10)
    # stage 1 had a label for three runs (one published by nobody), stage 2 decided two
    assert x['stage 1']['n'] == 3 and x['stage 2']['n'] == 2 and x['published']['n'] == 3
    assert x['stage 1']['accuracy'] == pytest.approx(2 / 3)
    assert x['stage 1']['ece_before'] == pytest.approx(1 / 3)
    assert x['stage 1']['ece_after'] == pytest.approx(abs(0.8 - 2 / 3))
    assert x['stage 2']['ece_before'] == pytest.approx(0.5 * 0.9 + 0.5 * 0.3)
    assert x['published']['accuracy'] == pytest.approx(2 / 3)
    assert x['published']['mean_confidence_after'] == pytest.approx((0.8 + 0.6 + 0.8) / 3)
    assert 'ECE before' in format_calibration(x, 10)
    png = render_reliability(rec, tmp_path / 'r.png', 'SYNTHETIC')
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


def _decision(label, conf):
    return Decision(0, label, conf, 2, 0.0, 1.0, 1.0, 1.0, 3)


def test_stream_decisions_are_recorded_with_the_trace_when_it_lines_up():
    decisions = [_decision('a', 0.7), _decision('unknown', 0.0), _decision('b', 0.4)]
    runs = [RunConfidence('a', stage2_label='a', stage2_before=1.0, stage2_after=0.7,
                          stage=2, label='a'),
            RunConfidence('a', stage=0),
            RunConfidence('b', 0.9, 0.4, stage=1, label='b')]
    rec = ConfidenceRecords()
    rec.add_published(decisions, [True, False, False], runs)
    before, after, right = rec.group('published')
    assert before.tolist() == [1.0, 0.9] and after.tolist() == [0.7, 0.4]
    assert right.tolist() == [True, False]
    # a trace that does not line up (e.g. a run decided, then dropped as too short) gives
    # no before
    rec = ConfidenceRecords()
    rec.add_published(decisions, [True, False, False], runs[:2])
    before, after, _ = rec.group('published')
    assert np.isnan(before).all() and after.tolist() == [0.7, 0.4]
    x = calibration_summary(rec, groups=('published',))
    assert list(x) == ['published'] and np.isnan(x['published']['ece_before'])
