"""Run splitting between actions without rest: the dip rule, the tracker's cut, a live
session on a labelled SYNTHETIC stream of two actions back to back, and the thesis preset.

The synthetic body of :mod:`test_online` raises one arm sideways and lowers it; here the
next raise follows at once, with the arm at rest for 8 frames only (a run ends after 15).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_online import FPS, LABELS, SMALL, _config, _raise, _rest, _run, _sample, _to_sensor

from mhstp_ros.configuration import from_dict
from mhstp_ros.core.streaming import ShortWindow
from mhstp_ros.online.config import OnlineConfig, preset
from mhstp_ros.online.recognizer import OnlineRecognizer
from mhstp_ros.online.run_split import RunSplitter
from mhstp_ros.online.runs import RunTracker


def _score(vecs):
    """Neutral score of the test vectors: their first entry."""
    return np.asarray(vecs)[:, 0]


def _window(i, frames=5):
    times = (i * frames + np.arange(frames)) / FPS
    return ShortWindow(0, np.zeros((2, 2, 2), dtype=np.float32), float(times[0]),
                       float(times[-1]), frames, i, times=times,
                       positions=np.full((frames, 20, 3), float(i)))


def _feed(tracker, scores):
    """Windows with these neutral scores (> 0 neutral); the runs ended, in order."""
    out = []
    for i, s in enumerate(scores):
        out += tracker.push_window(0, _window(i), np.array([s, 0.0]), s > 0)
    return out


def _tracker(level=0.0, min_part=3, confirm=3, context=1):
    split = None if level is None else RunSplitter(_score, level=level, min_part=min_part)
    return RunTracker(confirm_windows=confirm, min_run_windows=min_part, max_run_windows=200,
                      context=context, keep_frames=True, splitter=split)


#: rest, an action, a pass through rest that the SVM calls neutral for one window only,
#: the next action, rest
SCORES = [1, 1, -2, -2, -2, -2, -2, -0.2, 0.6, -0.2, -2, -2, -2, -2, -2, 1, 1, 1]


def test_a_dip_between_two_actions_cuts_the_run_and_both_parts_are_runs():
    runs = _feed(_tracker(), SCORES)
    assert [r.reason for r in runs] == ['split', 'neutral']
    first, second = runs
    # the cut is at the dip (window 8): before it windows 2-7, from it on 8-14
    assert first.t_end == _window(7).t_end and second.t_start == _window(8).t_start
    assert len(first.vecs) == 6 and len(second.vecs) == 6    # the neutral dip: no vector
    assert len(first.raws) == 6 and len(second.raws) == 7    # ... but history for stage 2
    # decided when the second part has min_part non-neutral windows, not at the next rest
    assert first.t_decided == _window(11).t_end
    # context: the window before the run; after the first part, the dip window
    assert [f[0, 0, 0] for f in first.frames] == list(range(1, 8))
    assert [f[0, 0, 0] for f in first.after] == [8]
    assert [f[0, 0, 0] for f in second.frames][:2] == [7, 8]


def test_no_split_without_a_splitter_below_the_level_or_before_min_part():
    assert [r.reason for r in _feed(_tracker(level=None), SCORES)] == ['neutral']
    assert [r.reason for r in _feed(_tracker(level=0.5), SCORES)] == ['neutral']
    # a dip after two non-neutral windows is no boundary of a min_part-3 action
    early = [1, -2, -0.1, 0.6, -0.1, -2, -2, -2, -2, -2, 1, 1, 1]
    assert [r.reason for r in _feed(_tracker(), early)] == ['neutral']


def test_the_tail_after_a_pause_is_not_cut_off():
    # a dip, then only two non-neutral windows before rest: one run, never a fragment
    tail = [1, -2, -2, -2, -2, -0.1, 0.6, -0.1, -2, 1, 1, 1]
    runs = _feed(_tracker(), tail)
    assert [(r.reason, len(r.vecs)) for r in runs] == [('neutral', 7)]


def test_splitter_validates_its_level():
    with pytest.raises(ValueError, match='level'):
        RunSplitter(_score, level=math.nan, min_part=2)


def _back_to_back(rng, order=('right', 'left')):
    """Rest, then the actions one after the other with 8 frames of rest between them."""
    parts, truth, n = [_rest(30, rng)], [], 30
    for k, side in enumerate(order):
        act = _raise(side, 30, rng)
        truth.append((LABELS[side], n / FPS, (n + len(act) - 1) / FPS))
        parts.append(act)
        n += len(act)
        pause = 30 if k == len(order) - 1 else 8
        parts.append(_rest(pause, rng))
        n += pause
    pos = _to_sensor(np.concatenate(parts))
    return pos, np.arange(len(pos)) / FPS, truth


@pytest.fixture(scope='module')
def samples():
    rng = np.random.default_rng(0)
    return [_sample(side, i, rng) for side in ('right', 'left') for i in range(10)]


FIXED_RULES = {'n_edge_candidates': [], 'confirm_windows': 3, 'confirm_candidates': [],
               'min_run_windows': 3, 'min_run_candidates': []}


@pytest.fixture(scope='module')
def split_model(samples):
    """SYNTHETIC model with the split fixed at level 0 and the other run rules fixed."""
    cfg = _config(segmentation={**FIXED_RULES, 'split_level': 0.0,
                                'split_level_candidates': []})
    return OnlineRecognizer(cfg).fit(samples)


def test_two_actions_without_rest_are_split_and_both_decided(split_model):
    pos, times, truth = _back_to_back(np.random.default_rng(3))
    merged = _run(split_model.new_session(split_level=math.nan), pos, times)
    assert len(merged) == 1                       # the neutral SVM alone joins them
    decisions = _run(split_model.new_session(), pos, times)
    assert [d.label for d in decisions] == [lab for lab, _, _ in truth]
    assert decisions[0].reason.startswith('split')
    first_end = truth[0][2]
    # the first action is decided within a second of its end, not at the next rest
    assert 0 <= decisions[0].t_decided - first_end <= 1.0
    assert decisions[0].t_end <= truth[1][1] + 2 * 5 / FPS


def test_split_level_is_calibrated_on_inner_folds_and_saved(samples, tmp_path):
    cfg = _config(segmentation={'n_edge_candidates': [], 'confirm_candidates': [],
                                'min_run_candidates': [],
                                'split_level_candidates': [0.5, 0.0]})
    rec = OnlineRecognizer(cfg).fit(samples)
    report = rec.segmenter_.segmentation_cv_['split']
    assert set(report['stream_f1']) == {'0.5', '0', 'none'}
    level = rec.segmenter_.split_level_
    assert report['chosen'] == ('none' if math.isnan(level) else f'{level:g}')
    back = OnlineRecognizer.load(rec.save(tmp_path / 'm.npz'))
    assert back.segmenter_.split_level_ == level or (math.isnan(level) and
                                                     math.isnan(back.segmenter_.split_level_))


def test_thesis_preset_never_splits(samples, tmp_path):
    thesis = from_dict(OnlineConfig, SMALL, base=preset('thesis'))
    assert thesis.segmentation.split is False
    rec = OnlineRecognizer(thesis).fit(samples)
    assert math.isnan(rec.segmenter_.split_level_) and rec.new_tracker().splitter is None
    # a model without the split saves (no NaN in its JSON metadata) and loads without it
    assert rec.train_info_['split_level'] is None
    back = OnlineRecognizer.load(rec.save(tmp_path / 'm.npz'))
    assert math.isnan(back.segmenter_.split_level_) and back.new_tracker().splitter is None
    pos, times, _ = _back_to_back(np.random.default_rng(3))
    assert not any(d.reason.startswith('split') for d in _run(rec.new_session(), pos, times))
    # split off, the other rules as the split model's: the two actions stay one run
    off = OnlineRecognizer(_config(segmentation={**FIXED_RULES, 'split': False})).fit(samples)
    assert len(_run(off.new_session(), pos, times)) == 1


def test_a_model_file_from_before_the_split_loads_without_it(split_model, tmp_path):
    import json
    path = split_model.save(tmp_path / 'm.npz')
    with np.load(path) as npz:
        arrays = dict(npz)
    key = next(k for k in arrays if arrays[k].dtype.kind == 'U' and arrays[k].shape == ())
    meta = json.loads(str(arrays[key]))
    for name in ('split', 'split_level', 'split_level_candidates'):
        del meta['config']['segmentation'][name]
    del arrays['segmentation__split_level_']
    arrays[key] = np.array(json.dumps(meta))
    old = tmp_path / 'old.npz'
    np.savez(old, **arrays)
    rec = OnlineRecognizer.load(old)
    assert rec.config.segmentation.split is False and math.isnan(rec.segmenter_.split_level_)


def test_segment_events_of_a_split_run_end_it_and_start_its_rest(split_model):
    from mhstp_ros.online.feeds import SegmentFeed

    pos, times, _ = _back_to_back(np.random.default_rng(3))
    feed = SegmentFeed(split_model)
    events = []
    for w in split_model.sample_windows(times, pos)[0]:
        events += feed.feed_window(0, w)[1]
    events += feed.flush_all(float(times[-1]))[1]
    assert [(e.event, e.reason) for e in events] == [
        ('start', 'motion'), ('end', 'split'), ('start', 'split'), ('end', 'neutral')]
    end, start = events[1], events[2]
    assert start.stamp == end.stamp and start.t_start > end.t_end


def node_chain_decisions(model, tmp_path, pos, times, wire=None) -> list:
    """What the segmenter and classifier nodes decide, each with its own copy of ``model``.

    The segmenter computes the verdicts, the classifier gets them with the windows;
    ``wire`` (default: none) carries every message as a node would send it.
    """
    from mhstp_ros.core.stage_messages import WINDOW, WindowMessage
    from mhstp_ros.online.feeds import RunDecider, SegmentFeed, WindowFeed

    wire = wire or (lambda m: m)
    path = model.save(tmp_path / 'm.npz')
    features, segmenter, classifier = (OnlineRecognizer.load(path) for _ in range(3))
    feed, seg, cls = WindowFeed(features), SegmentFeed(segmenter), SegmentFeed(classifier)
    decider = RunDecider(classifier)
    out = []
    for t, p in zip(times, pos, strict=True):
        for m in feed.push(0, float(t), p):
            m = wire(m)
            neutral = seg.classify(m.window)[1] if m.kind == WINDOW else None
            seg.feed(m, neutral)
            out += decider.decide(cls.feed(wire(WindowMessage(m.kind, m.body, m.t, m.window,
                                                              neutral)), neutral)[0])
    return out + decider.decide(cls.flush_all(float(times[-1]))[0])


def test_the_node_chain_splits_as_the_session(split_model, tmp_path):
    pos, times, _ = _back_to_back(np.random.default_rng(3))
    out = node_chain_decisions(split_model, tmp_path, pos, times)
    session = _run(split_model.new_session(), pos, times)
    assert any(d.reason.startswith('split') for d in out)
    assert [(d.label, d.t_start, d.t_end, d.t_decided, d.reason) for d in out] == \
        [(d.label, d.t_start, d.t_end, d.t_decided, d.reason) for d in session]


def test_the_stream_report_names_the_split_level_and_counts_split_decisions():
    from mhstp_ros.evaluation.online_reports import format_streams, results_json
    from mhstp_ros.evaluation.stream_detection import StreamResult
    from mhstp_ros.online.decision import Decision

    res = StreamResult('t', '3b')
    res.split_levels += [0.0, math.nan]
    res.add([Decision(0, 'walk', 1.0, 2, 0.0, 1.0, 1.5, 0.0, 5, reason='split+routed'),
             Decision(0, 'bend', 1.0, 2, 1.5, 3.0, 3.5, 0.0, 5, reason='neutral+routed')],
            [('walk', 0.0, 1.2), ('bend', 1.3, 3.0)], np.zeros(4))
    assert 'run split level (fitted per model): 0, none; 1 decisions of split runs' in \
        format_streams([res])
    (item,) = results_json([], [res], 'cross-subject', {})['results']
    assert item['split_levels'] == [0.0, None] and item['n_split_decisions'] == 1
