"""Cutting a run at a motion minimum (:class:`MotionSplitter`): window speeds and the cut
on a labelled SYNTHETIC window stream (a body that moves, slows down and moves again
without ever being called neutral)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mhstp_ros.core.streaming import ShortWindow
from mhstp_ros.online.run_split import MotionSplitter, window_speed
from mhstp_ros.online.runs import RunTracker

FPS = 30.0


def _window(i: int, speed: float, frames: int = 5) -> ShortWindow:
    """SYNTHETIC window ``i``: every joint moves along x at ``speed`` m/s."""
    times = (i * frames + np.arange(frames)) / FPS
    pos = np.zeros((frames, 20, 3))
    pos[:, :, 0] = speed * times[:, None]
    return ShortWindow(0, np.zeros((2, 2, 2), dtype=np.float32), float(times[0]),
                       float(times[-1]), frames, i, times=times, positions=pos)


def test_window_speed_is_the_joint_speed_and_ignores_untracked_joints():
    w = _window(0, 0.8)
    assert window_speed(w.positions, w.times) == pytest.approx(0.8)
    pos = w.positions.copy()
    pos[:, 3] = np.nan                       # one joint never tracked
    assert window_speed(pos, w.times) == pytest.approx(0.8)
    assert math.isnan(window_speed(None, None))
    assert math.isnan(window_speed(np.full((5, 20, 3), np.nan), w.times))


def _feed(tracker: RunTracker, speeds) -> list:
    out = []
    for i, v in enumerate(speeds):
        out += tracker.push_window(0, _window(i, v), np.zeros(2), v < 0.02)
    return out


#: rest, a repetition, a slow turn (never neutral), the next repetition, rest
SPEEDS = [0, 0, 0.6, 0.7, 0.8, 0.7, 0.6, 0.2, 0.05, 0.2, 0.6, 0.7, 0.8, 0.7, 0.6, 0, 0, 0]


def _tracker(max_speed: float, min_part: int = 3) -> RunTracker:
    return RunTracker(confirm_windows=2, min_run_windows=min_part, max_run_windows=200,
                      splitter=MotionSplitter(max_speed=max_speed, min_part=min_part))


def test_a_motion_minimum_between_two_repetitions_cuts_the_run():
    runs = _feed(_tracker(0.3), SPEEDS)
    assert [r.reason for r in runs] == ['split', 'neutral']
    first, second = runs
    # the cut is at the slowest window (8): it opens the second part
    assert first.t_end == _window(7, 0).t_end and second.t_start == _window(8, 0).t_start
    # decided once min_part windows follow the minimum, before the rest
    assert first.t_decided == _window(11, 0).t_end


def test_a_minimum_faster_than_max_speed_or_too_close_to_the_start_does_not_cut():
    assert [r.reason for r in _feed(_tracker(0.05), SPEEDS)] == ['neutral']
    assert [r.reason for r in _feed(_tracker(0.3, min_part=7), SPEEDS)] == ['neutral']


def test_min_before_asks_a_longer_part_before_the_minimum_only():
    # 6 non-neutral windows before the minimum at window 8 (2-6 fast, 7 slowing down)
    assert [r.reason for r in _feed(RunTracker(
        confirm_windows=2, min_run_windows=3, max_run_windows=200,
        splitter=MotionSplitter(max_speed=0.3, min_part=3, min_before=7)), SPEEDS)] == \
        ['neutral']
    runs = _feed(RunTracker(confirm_windows=2, min_run_windows=3, max_run_windows=200,
                            splitter=MotionSplitter(max_speed=0.3, min_part=3, min_before=6)),
                 SPEEDS)
    assert [r.reason for r in runs] == ['split', 'neutral']
    assert runs[0].t_decided == _window(11, 0).t_end


def test_either_splitter_cuts_at_the_earlier_of_a_dip_and_a_motion_minimum():
    from mhstp_ros.online.run_split import EitherSplitter, RunSplitter

    def score(vecs):
        return np.asarray(vecs)[:, 0]

    # the neutral score dips at window 12, the motion minimum is at window 8
    scores = [1, 1] + [-2] * 9 + [-0.2, 0.6, -0.2] + [-2] * 4 + [1, 1, 1]
    speeds = SPEEDS[:15] + [0.6, 0.7, 0.8, 0, 0, 0]
    both = EitherSplitter(RunSplitter(score, level=0.0, min_part=3),
                          MotionSplitter(max_speed=0.3, min_part=3))
    tracker = RunTracker(confirm_windows=2, min_run_windows=3, max_run_windows=200,
                         splitter=both)
    runs = []
    for i, (sc, v) in enumerate(zip(scores, speeds, strict=True)):
        runs += tracker.push_window(0, _window(i, v), np.array([sc, 0.0]), sc > 0)
    assert [r.reason for r in runs] == ['split', 'split', 'neutral']
    assert [r.t_start for r in runs[1:]] == [_window(8, 0).t_start, _window(12, 0).t_start]


def test_windows_without_frames_never_cut_and_bad_speeds_are_refused():
    split = MotionSplitter(max_speed=0.3, min_part=2)
    bare = ShortWindow(0, np.zeros((2, 2, 2), dtype=np.float32), 0.0, 0.1, 5, 0)
    assert split.mark_window(bare, np.zeros(2)) == -math.inf
    for bad in (0.0, -1.0, math.nan, math.inf):
        with pytest.raises(ValueError, match='max_speed'):
            MotionSplitter(max_speed=bad, min_part=2)


# ---------------------------------------------------------------- a model that cuts at motion
# the SYNTHETIC back-to-back stream of test_run_split: rest, a raise of the right arm, 8
# frames of rest (too few for the neutral SVM to end the run), a raise of the left arm, rest


@pytest.fixture(scope='module')
def motion_model():
    from test_online import _config, _sample
    from test_run_split import FIXED_RULES

    from mhstp_ros.online.recognizer import OnlineRecognizer

    rng = np.random.default_rng(0)
    samples = [_sample(side, i, rng) for side in ('right', 'left') for i in range(10)]
    cfg = _config(segmentation={**FIXED_RULES, 'split_on': 'motion', 'split_speed': 0.3,
                                'split_speed_candidates': []})
    return OnlineRecognizer(cfg).fit(samples)


def test_a_motion_split_model_decides_both_actions_and_saves_its_splitter(motion_model,
                                                                          tmp_path):
    from test_online import _run
    from test_run_split import _back_to_back

    from mhstp_ros.online.recognizer import OnlineRecognizer

    assert isinstance(motion_model.new_tracker().splitter, MotionSplitter)
    assert motion_model.segmenter_.split_level_ == pytest.approx(0.3)
    pos, times, truth = _back_to_back(np.random.default_rng(3))
    assert len(_run(motion_model.new_session(split_level=math.nan), pos, times)) == 1
    decisions = _run(motion_model.new_session(), pos, times)
    # a split run ends at the slow pass between the two actions and is decided within a
    # second; the left raise is decided on its own. (The slow turn at the top of the first
    # raise is a motion minimum too: that run is cut there as well, so the right raise is
    # decided twice; a real stream's max_speed is chosen on training subjects.)
    cut = [d for d in decisions if d.reason.startswith('split')
           and truth[0][2] - 5 / 30 <= d.t_end <= truth[1][1]]
    assert len(cut) == 1 and cut[0].label == truth[0][0]
    assert 0 <= cut[0].t_decided - truth[0][2] <= 1.0
    assert decisions[-1].label == truth[1][0] and decisions[-1].t_start >= truth[0][2]
    back = OnlineRecognizer.load(motion_model.save(tmp_path / 'm.npz'))
    assert isinstance(back.new_tracker().splitter, MotionSplitter)
    assert [d.label for d in _run(back.new_session(), pos, times)] == \
        [d.label for d in decisions]


def test_split_on_is_validated_and_a_file_without_it_loads_with_the_neutral_split(
        motion_model, tmp_path):
    import json

    from test_online import _config

    from mhstp_ros.errors import ConfigError
    from mhstp_ros.online.recognizer import OnlineRecognizer
    from mhstp_ros.online.run_split import RunSplitter

    with pytest.raises(ConfigError, match='split_on'):
        _config(segmentation={'split_on': 'speed'}).validate()
    with pytest.raises(ConfigError, match='split_speed'):
        _config(segmentation={'split_speed_candidates': [0.1, 0.0]}).validate()
    with pytest.raises(ConfigError, match="stage2.features 'batch'"):
        _config(segmentation={'split_on': 'motion'},
                stage2={'features': 'superposed'}).validate()
    path = motion_model.save(tmp_path / 'm.npz')
    with np.load(path) as npz:
        arrays = dict(npz)
    key = next(k for k in arrays if arrays[k].dtype.kind == 'U' and arrays[k].shape == ())
    meta = json.loads(str(arrays[key]))
    for name in ('split_on', 'split_speed', 'split_speed_candidates'):
        del meta['config']['segmentation'][name]
    arrays[key] = np.array(json.dumps(meta))
    np.savez(tmp_path / 'old.npz', **arrays)
    old = OnlineRecognizer.load(tmp_path / 'old.npz')
    assert old.config.segmentation.split_on == 'neutral'
    splitter = old.new_tracker().splitter
    assert isinstance(splitter, RunSplitter) and not isinstance(splitter, MotionSplitter)


def test_split_on_both_builds_both_splitters(motion_model):
    import copy

    from mhstp_ros.online.run_split import EitherSplitter, RunSplitter

    seg = copy.deepcopy(motion_model.segmenter_)
    seg.config.split_on = 'both'
    seg.split_level_ = 0.0
    split = seg.new_tracker().splitter
    assert isinstance(split, EitherSplitter)
    assert type(split.first) is RunSplitter and split.first.level == 0.0
    assert isinstance(split.second, MotionSplitter)
    assert split.second.max_speed == seg.config.split_speed
    assert seg.new_tracker(split_level=math.nan).splitter is None


def test_the_node_chain_through_the_message_codec_cuts_as_the_session(motion_model,
                                                                      tmp_path):
    # the segmenter and the classifier nodes each hold a copy of the model and see the
    # windows (with their frames) through the short_mhstp codec: the same motion cuts
    from rosbags.typesys import Stores, get_typestore
    from test_online import _run
    from test_run_split import _back_to_back, node_chain_decisions

    from mhstp_ros.msg_adapters.short_mhstp import (
        CloudClasses,
        decode_window_message,
        encode_window_message,
    )

    store = get_typestore(Stores.ROS2_JAZZY)
    classes = CloudClasses.for_rosbags(store)
    cloud = 'sensor_msgs/msg/PointCloud2'

    def wire(m):
        if m.window is None:
            return m
        shapes = [m.window.raw.shape, *(e.shape for e in m.window.extra)]
        msg = store.deserialize_cdr(store.serialize_cdr(encode_window_message(m, classes),
                                                        cloud), cloud)
        return decode_window_message(msg, shapes)

    pos, times, _ = _back_to_back(np.random.default_rng(3))
    out = node_chain_decisions(motion_model, tmp_path, pos, times, wire)
    session = _run(motion_model.new_session(), pos, times)
    assert any(d.reason.startswith('split') for d in out)
    assert [(d.label, d.t_start, d.t_end, d.t_decided, d.reason) for d in out] == \
        [(d.label, d.t_start, d.t_end, d.t_decided, d.reason) for d in session]
