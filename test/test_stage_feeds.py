"""The stage objects of the node pipeline against the one-process session, on real KARD data.

A held-out subject's recordings become one stream of two bodies (tracking gaps between
some recordings, one body forgotten at the end, the rest flushed). The stream goes through
:class:`RecognitionSession` and through the chain the nodes run: ``WindowFeed`` ->
short_mhstp encode / CDR / decode -> ``SegmentFeed`` (neutral computed) -> labelled_mhstp
encode / CDR / decode -> ``SegmentFeed`` (neutral given) -> ``RunDecider``. Both must give
the same decisions, field by field.
"""

from __future__ import annotations

import math
from dataclasses import astuple

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore

from mhstp_ros.core.stage_messages import FLUSH, FORGET, GAP, WINDOW
from mhstp_ros.msg_adapters.short_mhstp import (
    CloudClasses,
    decode_segment_event,
    decode_window_message,
    encode_segment_event,
    encode_window_message,
    set_neutral,
)
from mhstp_ros.online.feeds import RunDecider, SegmentFeed, WindowFeed

pytestmark = [pytest.mark.dataset, pytest.mark.slow]

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
CLOUD = 'sensor_msgs/msg/PointCloud2'
KEEP = ('bend',)


def _cdr(msg):
    return TYPESTORE.deserialize_cdr(TYPESTORE.serialize_cdr(msg, CLOUD), CLOUD)


def two_body_stream(held_out, bodies=(0, 5)):
    """Frames ``(t, body, positions)`` in time order: recordings alternate between the two
    bodies, each body's recordings one after another with 2.0 s (a tracking gap, longer
    than the model's ``max_gap_s``) or 0.3 s between them."""
    frames = []
    clock = dict.fromkeys(bodies, 100.0)
    for k, sample in enumerate(held_out):
        body = bodies[k % len(bodies)]
        seq = sample.skeleton
        t0 = clock[body] - float(seq.times[0])
        frames += [(t0 + float(t), body, p) for t, p in zip(seq.times, seq.positions,
                                                               strict=True)]
        clock[body] = t0 + float(seq.times[-1]) + (2.0 if k % 4 < 2 else 0.3)
    frames.sort(key=lambda f: (f[0], f[1]))
    return frames


def _same(a, b) -> bool:
    return all(x == y or (isinstance(x, float) and math.isnan(x) and math.isnan(y))
               for x, y in zip(astuple(a), astuple(b), strict=True))


def test_stage_chain_over_the_wire_decides_as_the_session(kard_stage_model):
    rec, _, held_out = kard_stage_model
    frames = two_body_stream(held_out)
    shapes = rec.windows_.grid_shapes()
    classes = CloudClasses.for_rosbags(TYPESTORE)

    session = rec.new_session(keep_short_labels=KEEP)
    expected = []
    for t, body, p in frames:
        expected += session.push(body, t, p)
    expected += session.forget(5)
    expected += session.flush(frames[-1][0])

    feed, segmenter = WindowFeed(rec), SegmentFeed(rec)
    classifier, decider = SegmentFeed(rec), RunDecider(rec, KEEP)
    got, seg_runs, cls_runs, events, kinds = [], [], [], [], []

    def through(messages):
        for m in messages:
            kinds.append(m.kind)
            wire = decode_window_message(_cdr(encode_window_message(m, classes)), shapes)
            vec = neutral = None
            if wire.kind == WINDOW:
                vec, neutral = segmenter.classify(wire.window)
            runs, evs = segmenter.feed(wire, neutral, vec=vec)
            seg_runs.extend(runs)
            events.extend(decode_segment_event(encode_segment_event(e)) for e in evs)
            labelled = encode_window_message(wire, classes)
            if wire.kind == WINDOW:
                labelled = set_neutral(labelled, neutral)
            m2 = decode_window_message(_cdr(labelled), shapes)
            runs, _ = classifier.feed(m2, neutral=bool(m2.neutral))
            cls_runs.extend(runs)
            got.extend(decider.decide(runs))

    for t, body, p in frames:
        through(feed.push(body, t, p))
    through(feed.forget(5))
    through(feed.flush(frames[-1][0]))

    assert len(expected) >= 4
    assert len(got) == len(expected)
    assert all(_same(a, b) for a, b in zip(got, expected, strict=True))
    # the stream exercised every kind of message, and both bodies were decided
    assert {WINDOW, GAP, FORGET, FLUSH} <= set(kinds)
    assert {d.body for d in expected} == {0, 5}
    assert {d.reason.split('+')[0] for d in expected} >= {'neutral', 'gap'}
    # the segmenter and the classifier held the same runs
    assert [(r.body, r.t_start, r.t_end, r.t_decided, r.reason) for r in seg_runs] == \
        [(r.body, r.t_start, r.t_end, r.t_decided, r.reason) for r in cls_runs]
    # one start and one end event per run, in order per body
    ends = [e for e in events if e.event == 'end']
    assert [(e.body, e.t_start, e.t_end, e.stamp) for e in ends] == \
        [(r.body, r.t_start, r.t_end, r.t_decided) for r in seg_runs]
    for body in (0, 5):
        seq = [e.event for e in events if e.body == body]
        assert seq == ['start', 'end'] * (len(seq) // 2), seq
    starts = [e for e in events if e.event == 'start']
    assert all(e.t_start <= e.stamp for e in starts)
    assert np.all([e.reason == 'motion' for e in starts])


def test_window_feed_events(kard_stage_model):
    """Gap, forget and flush events carry the body's last frame time."""
    rec, _, held_out = kard_stage_model
    seq = held_out[0].skeleton
    feed = WindowFeed(rec)
    out = []
    for t, p in zip(seq.times[:12], seq.positions[:12], strict=True):
        out += feed.push(2, float(t), p)
    assert [m.kind for m in out] == [WINDOW, WINDOW]
    assert out[-1].t == out[-1].window.t_end == float(seq.times[9])
    last = float(seq.times[11])
    gap = feed.push(2, last + 5.0, seq.positions[12])
    assert [(m.kind, m.t) for m in gap] == [(GAP, last)]
    assert [(m.kind, m.body, m.t) for m in feed.flush()] == [(FLUSH, 2, last + 5.0)]
    assert [(m.kind, m.t) for m in feed.flush(7.0)] == [(FLUSH, 7.0)]
    assert [(m.kind, m.t) for m in feed.forget(2)] == [(FORGET, last + 5.0)]
    assert feed.forget(2) == [] and feed.flush() == []


def test_lost_windows_end_the_run_in_progress_at_the_last_window_that_arrived(
        kard_stage_model):
    """A block of windows lost on the way (a restarted stage, an overflowed queue) is a gap:
    the run in progress is decided on what arrived, not joined to the motion after it."""
    rec, _, held_out = kard_stage_model
    sample = next(s for s in held_out if s.label == 'bend')
    seq = sample.skeleton
    feed = WindowFeed(rec)
    messages = []
    for t, p in zip(seq.times, seq.positions, strict=True):
        messages += feed.push(0, float(t), p)
    windows = [m for m in messages if m.kind == WINDOW]
    segmenter = SegmentFeed(rec)
    verdicts = [segmenter.neutral(m.window) for m in windows]
    moving = [i for i, v in enumerate(verdicts) if not v]
    assert len(moving) >= 4, 'the recording has too little motion for this test'
    cut = moving[len(moving) // 2]          # lose two windows in the middle of the action
    kept = [i for i in range(len(windows)) if i not in (cut, cut + 1)]

    whole, lossy = SegmentFeed(rec), SegmentFeed(rec)
    whole_runs = [r for i in range(len(windows))
                  for r in whole.feed(windows[i], verdicts[i])[0]]
    lossy_runs, events = [], []
    for i in kept:
        runs, evs = lossy.feed(windows[i], verdicts[i])
        lossy_runs += runs
        events += evs
    assert lossy.n_missing_windows == 2 and whole.n_missing_windows == 0
    first = lossy_runs[0]
    assert first.reason == 'gap'
    assert first.t_decided == windows[cut - 1].window.t_end   # the last window that arrived
    assert first.t_end <= windows[cut - 1].window.t_end
    assert not any(r.reason == 'gap' for r in whole_runs)
    assert [e.reason for e in events if e.event == 'end'][0] == 'gap'
    # the first window of a body seen by a (re)started stage is accepted with any number
    fresh = SegmentFeed(rec)
    assert fresh.feed(windows[cut + 2], verdicts[cut + 2])[0] == []
    assert fresh.n_missing_windows == 0


def test_runs_decided_ahead_give_the_decisions_of_the_session(kard_stage_model):
    """The classifier node decides a run once its inputs are final (its context windows
    after it arrived) and publishes that outcome when the end is confirmed: the decisions
    must be those of the session, field by field, with most of them taken from ahead."""
    rec, _, held_out = kard_stage_model
    frames = two_body_stream(held_out)
    confirm = int(rec.config.stage2.context) + 1    # one window between final and confirmed
    session = rec.new_session(keep_short_labels=KEEP, confirm_windows=confirm)
    expected = []
    for t, body, p in frames:
        expected += session.push(body, t, p)
    expected += session.flush(frames[-1][0])

    feed, segments = WindowFeed(rec), SegmentFeed(rec, confirm_windows=confirm)
    decider = RunDecider(rec, KEEP)
    got, ahead = [], 0
    for t, body, p in [*frames, (None, None, None)]:
        messages = feed.push(body, t, p) if body is not None else feed.flush(frames[-1][0])
        for m in messages:
            runs, _ = segments.feed(m)
            got += decider.decide(runs)
            if not runs and m.kind == WINDOW:
                ending = segments.tracker.ending_run(m.body)
                if ending is not None:
                    assert math.isnan(ending.t_decided) and ending.reason == 'neutral'
                    ahead += decider.prepare(ending)

    assert len(expected) >= 4 and len(got) == len(expected)
    assert all(_same(a, b) for a, b in zip(got, expected, strict=True))
    neutral_ends = sum(d.reason.startswith('neutral') for d in expected)
    assert neutral_ends >= 2
    assert decider.n_prepared == ahead >= neutral_ends
    # every run that ended at its confirming neutral windows was decided ahead (none
    # went on after its snapshot and was decided otherwise, or the count would be short)
    assert decider.n_prepared_used >= neutral_ends


def test_a_run_decided_ahead_that_goes_on_is_decided_afresh(kard_stage_model):
    """A prepared outcome whose run continued (a neutral blip) is not used."""
    rec, _, held_out = kard_stage_model
    sample = next(s for s in held_out if s.label == 'bend')
    seq = sample.skeleton
    feed = WindowFeed(rec)
    windows = [m for t, p in zip(seq.times, seq.positions, strict=True)
               for m in feed.push(0, float(t), p) if m.kind == WINDOW]
    segments = SegmentFeed(rec)
    verdicts = [segments.neutral(m.window) for m in windows]
    first_moving = verdicts.index(False)
    decider = RunDecider(rec, KEEP)
    tracker = SegmentFeed(rec, confirm_windows=100).tracker
    for m, v in zip(windows[:first_moving + 1], verdicts, strict=False):
        tracker.push_window(0, m.window, rec.window_vector(m.window.raw), v)
    assert tracker.ending_run(0) is None          # no neutral window pending yet
    # pretend the next windows are neutral: the run is final after `context` of them
    n = max(int(rec.config.stage2.context), 1)
    later = windows[first_moving + 1:first_moving + 1 + n + 1]
    for m in later[:n]:
        tracker.push_window(0, m.window, rec.window_vector(m.window.raw), True)
    ending = tracker.ending_run(0)
    assert ending is not None and decider.prepare(ending)
    # ...but the motion goes on: the run grows, the prepared outcome no longer fits it
    tracker.push_window(0, later[n].window, rec.window_vector(later[n].window.raw), False)
    assert tracker.ending_run(0) is None
    run = tracker.flush(later[n].window.t_end)[0]
    assert len(run.raws) > len(ending.raws)
    d = decider.decide([run])[0]
    assert decider.n_prepared_used == 0
    fresh = RunDecider(rec, KEEP).decide([run])[0]
    assert _same(d, fresh)
