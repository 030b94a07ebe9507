"""Real-data regression: KARD clips back to back (no rest gap) are split into their actions.

A small model (fixed run rules, so no inner-fold calibration: the test stays short) is
trained on one development-train subject of KARD (subject 1, all 18 actions) and decides a
stream of the first ten clips of a development-test subject (3) in the evaluation's seeded
order, joined with no gap. With the split it detects more of them than without, and a split
run is one of the detections.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from mhstp_ros.evaluation.online import run_stream
from mhstp_ros.online.config import GraphConfig, OnlineConfig, RoutingConfig, SegmentationConfig
from mhstp_ros.online.recognizer import OnlineRecognizer
from mhstp_ros.online.streams import concatenate_samples, match_decisions

pytestmark = [pytest.mark.dataset, pytest.mark.slow]

#: a development-train and a development-test subject of KARD (evaluation.splits)
TRAIN, TEST = '1', '3'
N_CLIPS = 10


@pytest.fixture(scope='module')
def kard_no_rest(datasets):
    from mhstp_ros.io.datasets import load_dataset

    kard = load_dataset(f'kard:{datasets / "KARD"}')
    train = [s for s in kard.samples if s.subject == TRAIN]
    test = [s for s in kard.samples if s.subject == TEST]
    cfg = OnlineConfig(
        graph=GraphConfig(n_poses=12),
        segmentation=SegmentationConfig(n_edge_candidates=(), confirm_windows=3,
                                        confirm_candidates=(), min_run_windows=3,
                                        min_run_candidates=(), split_level=0.0,
                                        split_level_candidates=()),
        routing=RoutingConfig(method='threshold', relative_threshold=math.inf))
    rec = OnlineRecognizer(cfg).fit(train)
    # the clip order of build_test_streams(seed=0) for this subject, first N_CLIPS clips
    order = np.random.default_rng(0).permutation(len(test))[:N_CLIPS]
    stream = concatenate_samples([test[i] for i in order], gap_s=0.0, fps=kard.nominal_fps)
    return rec, stream


def test_clips_without_rest_are_split_into_their_actions(kard_no_rest):
    rec, stream = kard_no_rest
    assert rec.segmenter_.split_level_ == 0.0
    decisions, _, rejected = run_stream(rec, stream)
    assert rejected == 0
    hits = match_decisions(decisions, stream.truth)[0]
    merged = rec.new_session(split_level=math.nan)
    unsplit = []
    for t, p in zip(stream.sequence.times, stream.sequence.positions, strict=True):
        unsplit += merged.push(0, float(t), p)
    unsplit += merged.flush(float(stream.sequence.times[-1]))
    unsplit_hits = match_decisions(unsplit, stream.truth)[0]
    print(f'{len(stream.truth)} clips back to back: {len(decisions)} decisions, '
          f'{len(hits)} correct with the split; {len(unsplit)}, {len(unsplit_hits)} without')
    assert any(decisions[i].reason.startswith('split') for i, _, _ in hits)
    assert len(hits) > len(unsplit_hits)
    assert len({stream.truth[j][0] for _, j, _ in hits}) >= 5
    assert all(d.t_decided >= d.t_end for d in decisions)
