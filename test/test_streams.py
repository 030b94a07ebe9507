"""Streams without rest gaps and action-point scoring (online/streams.py, stream_detection).

Streams are built from real KARD clips; decisions for the scoring tests are synthetic
(``Decision`` objects with chosen times), labelled.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from mhstp_ros.errors import ConfigError
from mhstp_ros.evaluation.stream_detection import POINT_WINDOW_S, StreamResult
from mhstp_ros.io.datasets import load_dataset
from mhstp_ros.online.decision import Decision
from mhstp_ros.online.streams import (
    concatenate_samples,
    match_action_points,
    match_decisions,
    parse_gap,
)


def decision(label: str, t_decided: float, t_start: float = 0.0, t_end: float = 0.0
             ) -> Decision:
    """A SYNTHETIC decision (only label and times matter here)."""
    return Decision(body=0, label=label, confidence=1.0, stage=1, t_start=t_start,
                    t_end=t_end, t_decided=t_decided, margin=math.inf, n_windows=3)


@pytest.fixture(scope='module')
def clips(datasets):
    kard = load_dataset('kard:')
    return [s for s in kard.samples if s.subject == '4'][:4]


def test_gap_settings_parse_or_are_refused():
    assert parse_gap('0') == 0.0 and parse_gap(1.5) == 1.5 and parse_gap('0:2') == (0.0, 2.0)
    for bad in ('-1', 'x', '2:1', '0:inf', 'nan'):
        with pytest.raises(ConfigError, match='not seconds >= 0 or a range'):
            parse_gap(bad)


def test_gap_zero_puts_the_clips_back_to_back(clips):
    stream = concatenate_samples(clips, gap_s=0.0, fps=30.0)
    frames = [int(np.isfinite(s.segment().positions).all(axis=2).any(axis=1).sum())
              for s in clips]
    assert len(stream.sequence) == sum(frames)                  # no frame made up
    starts = [a for _, a, _ in stream.truth]
    ends = [b for _, _, b in stream.truth]
    assert all(0 < s - e <= 1 / 30 + 1e-9 for e, s in zip(ends, starts[1:], strict=False))
    assert np.all(np.diff(stream.sequence.times) > 0)


def test_random_gaps_are_drawn_per_gap_and_reproducible(clips):
    a = concatenate_samples(clips, gap_s=(0.0, 2.0), rng=np.random.default_rng(3))
    b = concatenate_samples(clips, gap_s=(0.0, 2.0), rng=np.random.default_rng(3))
    assert np.array_equal(a.sequence.times, b.sequence.times)
    gaps = [s - e for (_, _, e), (_, s, _) in zip(a.truth, a.truth[1:], strict=False)]
    assert all(0 < g <= 2.0 + 1 / 30 + 1e-9 for g in gaps) and len(set(np.round(gaps, 3))) > 1
    with pytest.raises(ConfigError, match='random gaps need an rng'):
        concatenate_samples(clips, gap_s=(0.0, 2.0))


def test_action_points_match_closest_first_within_the_window():
    points = [('shoot', 10.0, 10.0), ('shoot', 12.0, 12.0), ('bow', 20.0, 20.0)]
    decisions = [decision('shoot', 10.4), decision('shoot', 11.1), decision('bow', 23.0),
                 decision('shoot', 30.0)]
    matches, false_pos, missed = match_action_points(decisions, points, 2.0)
    assert matches == [(0, 0, pytest.approx(0.4)), (1, 1, pytest.approx(-0.9))]
    assert false_pos == [2, 3] and missed == [2]


def test_stream_result_scores_points_by_tolerance_both_ways_and_counts():
    res = StreamResult('test', '3b')
    points = [('shoot', 10.0, 10.0), ('shoot', 14.0, 14.0), ('shoot', 18.0, 18.0)]
    res.add([decision('shoot', 10.2), decision('shoot', 13.3), decision('shoot', 25.0)],
            points, np.zeros(5))
    assert res.per_class(math.inf)['shoot'] == pytest.approx(
        {'precision': 2 / 3, 'recall': 2 / 3, 'f1': 2 / 3, 'support': 3})
    assert res.per_class(0.5)['shoot']['recall'] == pytest.approx(1 / 3)   # 0.7 s early
    assert res.counting() == {'ratio': 1.0, 'within_10pct': 1.0, 'streams': 1.0,
                              'by_class': {'shoot': 1.0}}
    assert POINT_WINDOW_S >= 2.0


def test_interval_streams_are_scored_as_before():
    truth = [('walk', 0.0, 3.0), ('bend', 4.0, 6.0)]
    decisions = [decision('walk', 3.5, 0.5, 2.9), decision('bend', 6.8, 4.1, 6.0)]
    res = StreamResult('test', '3b')
    res.add(decisions, truth, np.zeros(3))
    assert res.counting() == {}
    assert res.macro()['f1'] == 1.0
    assert match_decisions(decisions, truth)[0] == [(0, 0, 0.5), (1, 1, pytest.approx(0.8))]
