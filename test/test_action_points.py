"""Action points: training repetitions, their scoring, the timeline picture, an MSRC-12 slice.

The derivation and scoring tests run on a SYNTHETIC point-annotated recording and
hand-made decisions (labelled so); the last test trains on two real MSRC-12 recordings.
"""

from __future__ import annotations

import dataclasses
import math
import shutil

import matplotlib.image as mpimg
import numpy as np
import pytest

from mhstp_ros.core.skeleton import N_JOINTS, Dataset, Sample, SkeletonSequence
from mhstp_ros.errors import ConfigError
from mhstp_ros.evaluation.online_reports import format_per_class, format_streams
from mhstp_ros.evaluation.stream_detection import StreamResult, build_test_streams, run_stream
from mhstp_ros.evaluation.timeline_plot import render_timeline
from mhstp_ros.io.datasets import load_dataset
from mhstp_ros.online.action_points import repetition_samples, stream_crops
from mhstp_ros.online.config import OnlineConfig, PointsConfig
from mhstp_ros.online.decision import UNKNOWN, Decision
from mhstp_ros.online.recognizer import OnlineRecognizer
from mhstp_ros.online.streams import match_instances, recording_stream
from mhstp_ros.online.training import training_sequences


def synthetic_recording(sequence_id: str = 'rec', points=(2.0, 5.0, 8.0), label: str = 'shoot',
                        first_tracked_s: float = 0.5) -> list[Sample]:
    """A SYNTHETIC 10 s recording at 30 fps (no skeleton before ``first_tracked_s``)."""
    times = np.arange(0.0, 10.0, 1 / 30)
    pos = np.random.default_rng(0).normal(size=(len(times), N_JOINTS, 3))
    pos[times < first_tracked_s] = np.nan
    seq = SkeletonSequence(times, pos)
    return [Sample(sequence_id, label, seq, subject='1', start_s=p, end_s=p) for p in points]


def decision(label: str, t_decided: float, t_start: float = 0.0, t_end: float = 0.0
             ) -> Decision:
    """A SYNTHETIC decision (only label and times matter here)."""
    return Decision(body=0, label=label, confidence=1.0, stage=1, t_start=t_start,
                    t_end=t_end, t_decided=t_decided, margin=math.inf, n_windows=3)


def spans(samples):
    return [(pytest.approx(s.start_s), pytest.approx(s.end_s), s.point_s) for s in samples]


def test_repetitions_span_a_lead_before_their_point_and_a_tail_after():
    reps = repetition_samples(synthetic_recording(), lead_s=1.5, tail_s=0.25)
    assert spans(reps) == [(0.5, 2.25, 2.0), (3.5, 5.25, 5.0), (6.5, 8.25, 8.0)]
    # the first lead is cut at the first tracked frame, a long lead at the previous end
    reps = repetition_samples(synthetic_recording(first_tracked_s=1.0), lead_s=2.5, tail_s=0.5)
    assert spans(reps) == [(1.0, 2.5, 2.0), (2.5, 5.5, 5.0), (5.5, 8.5, 8.0)]


def test_an_infinite_lead_reaches_back_to_the_previous_repetition():
    reps = repetition_samples(synthetic_recording(points=(4.0, 6.0, 9.0)), lead_s=math.inf,
                              tail_s=0.25)
    # first: the median spacing (2.5 s) before its point; then from the previous end
    assert spans(reps) == [(1.5, 4.25, 4.0), (4.25, 6.25, 6.0), (6.25, 9.25, 9.0)]


def test_repetitions_keep_order_other_samples_and_recordings_apart():
    a = synthetic_recording('a', points=(5.0, 2.0))            # labels.csv order kept
    b = synthetic_recording('b', points=(3.0,))
    clip = Sample('clip', 'bow', a[0].skeleton, subject='2')
    interval = dataclasses.replace(b[0], start_s=6.0, end_s=7.0)
    reps = repetition_samples([a[0], clip, b[0], a[1], interval], lead_s=1.5, tail_s=0.25)
    assert [s.point_s for s in reps] == [5.0, None, 3.0, 2.0, None]
    assert reps[1] is clip and reps[4] is interval
    assert (reps[0].start_s, reps[3].end_s) == (3.5, 2.25)
    assert reps[2].start_s == 1.5                              # b's own first point


def test_a_tail_never_reaches_past_the_next_point():
    reps = repetition_samples(synthetic_recording(points=(2.0, 2.1)), lead_s=1.0, tail_s=0.5)
    assert reps[0].end_s == pytest.approx(2.1) and reps[1].start_s == pytest.approx(2.1)


def test_stream_context_stops_at_neighbouring_instances():
    rec = synthetic_recording(points=(2.0, 5.0, 8.0))
    back_to_back = [dataclasses.replace(rec[0], start_s=1.0, end_s=3.0),
                    dataclasses.replace(rec[1], start_s=3.0, end_s=5.5),
                    dataclasses.replace(rec[2], start_s=7.0, end_s=8.0)]
    assert stream_crops(back_to_back, 1.0) == [(0.0, 3.0), (3.0, 6.5), (6.0, 9.0)]
    seqs = training_sequences(back_to_back)
    assert seqs[1][1] == (3.0, 5.5)
    assert seqs[1][0].times[0] >= 3.0 and seqs[1][0].times[-1] <= 6.5


def test_recording_streams_score_repetitions_against_their_points():
    reps = repetition_samples(synthetic_recording(), lead_s=1.5, tail_s=0.25)
    stream = recording_stream(reps)
    assert stream.truth == [('shoot', 2.0, 2.0), ('shoot', 5.0, 5.0), ('shoot', 8.0, 8.0)]
    assert len(stream.sequence) == len(reps[0].skeleton)
    decisions = [decision('shoot', 2.4), decision('shoot', 6.5), decision('bow', 8.0)]
    matches, false_pos, missed = match_instances(decisions, stream.truth, 1.0)
    assert [(i, j) for i, j, _ in matches] == [(0, 0)] and false_pos == [1, 2]
    assert missed == [1, 2]


def test_counting_and_f1_by_tolerance_per_class():
    res = StreamResult('test', '3b')
    shoot = [('shoot', 10.0, 10.0), ('shoot', 14.0, 14.0), ('shoot', 18.0, 18.0),
             ('shoot', 22.0, 22.0)]
    res.add([decision('shoot', 10.2), decision('shoot', 13.3), decision('shoot', 18.9),
             decision('shoot', 19.5), decision('shoot', 25.0), decision(UNKNOWN, 22.0)],
            shoot, np.zeros(5))
    bow = [('bow', 3.0, 3.0), ('bow', 6.0, 6.0)]
    res.add([decision('bow', 3.1)], bow, np.zeros(5))
    c = res.counting()
    assert c['ratio'] == pytest.approx(6 / 6)        # 5 shoot + 1 bow for 4 + 2 points
    assert c['within_10pct'] == 0.0 and c['streams'] == 2.0
    assert c['by_class'] == {'bow': 0.5, 'shoot': 1.25}
    # shoot: 3 matches (+0.2, -0.7, +0.9), 2 false (19.5, 25.0), 1 missed; unknown not a FP
    assert res.n_unknown == 1
    f1 = {t: res.per_class(t)['shoot']['f1'] for t in (0.25, 0.5, 1.0, 2.0)}
    assert f1 == pytest.approx({0.25: 2 / 9, 0.5: 2 / 9, 1.0: 6 / 9, 2.0: 6 / 9})
    table = format_per_class(res)
    assert table[0].split() == ['class', 'true', 'P', 'R', 'F1', 'F1<=1s', 'count']
    assert table[1].split() == ['bow', '2', '1.000', '0.500', '0.667', '0.667', '0.50']
    assert table[2].split()[-1] == '1.25'
    assert 'repetition counting on 2 action-point streams' in format_streams([res])


def test_a_model_file_without_the_points_section_loads_with_its_defaults():
    doc = OnlineConfig().to_dict()
    del doc['points']
    assert OnlineConfig.from_dict(doc).points == PointsConfig()
    doc['points'] = {'lead_s': 'inf', 'tail_s': 0.5}
    assert math.isinf(OnlineConfig.from_dict(doc).points.lead_s)
    doc['points'] = {'lead_s': 1.0}
    with pytest.raises(ConfigError, match='lacks points.tail_s'):
        OnlineConfig.from_dict(doc)
    with pytest.raises(ConfigError, match='points.tail_s must be seconds >= 0'):
        dataclasses.replace(OnlineConfig(), points=PointsConfig(1.0, -0.5)).validate()


def test_timeline_png_has_the_requested_size(tmp_path):
    truth = [('shoot', 2.0, 2.0), ('shoot', 5.0, 5.0), ('bow', 7.0, 9.0)]
    decisions = [decision('shoot', 2.4, 1.0, 2.1), decision('kick', 5.6, 4.0, 5.2),
                 decision(UNKNOWN, 9.5, 7.5, 9.0)]
    out = render_timeline(truth, decisions, tmp_path / 'sub' / 'timeline.png', 'SYNTHETIC',
                          width_px=800, height_px=300)
    image = mpimg.imread(out)
    assert image.shape[:2] == (300, 800)
    assert image[..., :3].std() > 0.05           # something drawn, not a blank canvas
    assert out.stat().st_size < 150_000


#: Two MSRC-12 gestures of two development subjects (training subjects of the
#: cross-subject protocol): goggles and throw of person 04 (train) and of person 19 (test).
SLICE_TRAIN = ('P1_2_4_p04', 'P1_2_8_p04')
SLICE_TEST = ('P1_1_4_p19', 'P1_1_8_p19')


def msrc12_slice(root, tmp_path):
    """A skeleton-csv folder holding only the slice's recordings (read faster than all)."""
    out = tmp_path / 'msrc12-slice'
    (out / 'sequences').mkdir(parents=True)
    shutil.copy(root / 'dataset.json', out / 'dataset.json')
    wanted = set(SLICE_TRAIN + SLICE_TEST)
    lines = (root / 'labels.csv').read_text().splitlines()
    (out / 'labels.csv').write_text('\n'.join(
        [lines[0]] + [x for x in lines[1:] if x.split(',')[0] in wanted]) + '\n')
    for name in wanted:
        shutil.copy(root / 'sequences' / f'{name}.csv', out / 'sequences' / f'{name}.csv')
    return load_dataset(str(out))


@pytest.mark.dataset
@pytest.mark.slow
def test_msrc12_slice_trains_on_repetitions_and_detects_points(datasets, tmp_path):
    """Real MSRC-12: train on one person's two recordings, replay another person's two."""
    ds = msrc12_slice(datasets / 'MSRC-12', tmp_path)
    train = [s for s in ds.samples if s.sequence_id in SLICE_TRAIN]
    test = [s for s in ds.samples if s.sequence_id in SLICE_TEST]
    assert {s.label for s in train} == {s.label for s in test} == {'goggles', 'throw'}
    cfg = OnlineConfig()
    cfg.segmentation = dataclasses.replace(cfg.segmentation, n_edge_candidates=(),
                                           confirm_candidates=(), min_run_candidates=())
    cfg.routing = dataclasses.replace(cfg.routing, method='threshold')
    rec = OnlineRecognizer(cfg).fit(train)
    assert rec.train_info_['n_runs'] >= 0.8 * len(train)      # about one run per repetition
    res = StreamResult('slice', cfg.mode)
    for stream in build_test_streams(Dataset(ds.name, test), range(len(test)), gap_s=0.0,
                                     seed=0):
        assert all(a == b for _, a, b in stream.truth)         # scored against the points
        decisions, cost, _ = run_stream(rec, stream)
        res.add(decisions, stream.truth, cost)
    assert res.n_truth == len(test)
    assert 0.5 <= res.counting()['ratio'] <= 2.5
    assert res.macro(2.0)['f1'] >= 0.5


def test_only_msr_action3d_gets_the_msr_subsets():
    from mhstp_ros.evaluation.protocols import subsets_for
    samples = synthetic_recording()
    assert [name for name, _ in subsets_for(Dataset('msrc12-p1', samples), 'cross-subject')] \
        == ['all']
    assert [name for name, _ in subsets_for(Dataset('msr3d', samples), 'cross-subject')] \
        == ['all', 'AS1', 'AS2', 'AS3']
