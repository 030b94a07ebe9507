"""The short_mhstp PointCloud2 codec and the segments JSON: exact round trips and refusals.

Windows here are random (hypothesis) or hand-made edge cases: the codec is pure data layout,
so synthetic values exercise it fully; the real-data equivalence of the stage chain is in
``test_stage_feeds.py``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from rosbags.typesys import Stores, get_typestore

from mhstp_ros.core.stage_messages import SegmentEvent
from mhstp_ros.core.streaming import ShortWindow
from mhstp_ros.errors import DataError
from mhstp_ros.msg_adapters.short_mhstp import (
    FLUSH,
    FORGET,
    GAP,
    POINT_DTYPE,
    WINDOW,
    CloudClasses,
    WindowMessage,
    decode_segment_event,
    decode_window_message,
    encode_segment_event,
    encode_window_message,
    set_neutral,
)

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
ROSBAGS = CloudClasses.for_rosbags(TYPESTORE)
CLOUD = 'sensor_msgs/msg/PointCloud2'


def _via_cdr(msg):
    """What a bag or a DDS reader gives back for ``msg`` (rosbags CDR round trip)."""
    return TYPESTORE.deserialize_cdr(TYPESTORE.serialize_cdr(msg, CLOUD), CLOUD)


def _same(a, b) -> bool:
    """Window messages equal bit for bit (NaN equal to NaN)."""
    if (a.kind, a.body, a.neutral) != (b.kind, b.body, b.neutral):
        return False
    if not (a.t == b.t or (math.isnan(a.t) and math.isnan(b.t))):
        return False
    if a.window is None or b.window is None:
        return a.window is b.window
    x, y = a.window, b.window
    if (x.body, x.t_start, x.t_end, x.n_frames, x.index) != \
            (y.body, y.t_start, y.t_end, y.n_frames, y.index):
        return False
    grids = [(x.raw, y.raw), *zip(x.extra, y.extra, strict=True)]
    if len(x.extra) != len(y.extra) or any(
            p.dtype != np.float32 or q.dtype != np.float32 or not np.array_equal(p, q)
            for p, q in grids):
        return False
    if x.positions is None or y.positions is None:
        return x.positions is None and y.positions is None and y.times is None
    return np.array_equal(x.times, y.times) and \
        np.array_equal(x.positions, y.positions, equal_nan=True)


@st.composite
def _messages(draw):
    """A random window or event, and the grid shapes of its model."""
    shapes = [tuple(draw(st.integers(1, 6)) for _ in range(3))
              for _ in range(1 + draw(st.integers(0, 2)))]
    body = draw(st.integers(0, 2 ** 32 - 1))
    kind = draw(st.sampled_from([WINDOW, WINDOW, WINDOW, GAP, FORGET, FLUSH]))
    t = draw(st.floats(0, 1e9, allow_nan=False))
    neutral = float(draw(st.booleans()))
    if kind != WINDOW:
        return WindowMessage(kind, body, t, None, neutral), shapes
    rng = np.random.default_rng(draw(st.integers(0, 2 ** 32 - 1)))
    raws = []
    for shape in shapes:
        raw = np.zeros(shape, dtype=np.float32)
        occupied = rng.random(shape) < draw(st.floats(0, 1))
        raw[occupied] = rng.integers(1, 101, occupied.sum())   # whole frames of history
        if draw(st.booleans()):                                 # any non-zero float32 too
            raw[occupied] = rng.standard_normal(occupied.sum()).astype(np.float32) + 1e-3
        raws.append(raw)
    n = draw(st.integers(1, 6))
    times = positions = None
    t_start = t
    if draw(st.booleans()):
        times = t + np.cumsum(rng.random(n) + 1e-6) - 1e-6
        times[0] = t
        positions = rng.normal(0, 2, (n, 20, 3))
        positions[rng.random((n, 20)) < 0.2] = np.nan            # missing joints
        t_start, t = float(times[0]), float(times[-1])
    else:
        t = t + draw(st.floats(0, 10))
    win = ShortWindow(body, raws[0], t_start, t, n, draw(st.integers(0, 2 ** 40)),
                      tuple(raws[1:]), times, positions)
    return WindowMessage(WINDOW, body, t, win, neutral), shapes


@settings(max_examples=150, deadline=None)
@given(_messages())
def test_round_trip_is_exact(case):
    m, shapes = case
    out = decode_window_message(_via_cdr(encode_window_message(m, ROSBAGS)), shapes)
    assert _same(m, out)
    msg = encode_window_message(m, ROSBAGS)
    assert msg.header.frame_id == 'mhstp_grid' and msg.width == len(msg.data) // 64
    assert abs(msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9 - m.t) < 1e-6 * \
        max(1.0, m.t)
    flipped = decode_window_message(_via_cdr(set_neutral(msg, not m.neutral)), shapes)
    assert flipped.neutral == (0.0 if m.neutral else 1.0)
    assert _same(WindowMessage(m.kind, m.body, m.t, m.window, flipped.neutral), flipped)


def _window(n_frames=2, frames=True, body=3, extra=0, shape=(4, 4, 4)):
    raw = np.zeros(shape, dtype=np.float32)
    raw[1, 2, 3] = 7.0
    raw[0, 0, 0] = 100.0
    times = positions = None
    if frames:
        times = 10.0 + np.arange(n_frames) / 30.0
        positions = np.arange(n_frames * 60, dtype=np.float64).reshape(n_frames, 20, 3) / 7
    extras = tuple(np.ones((2, 2, 2), dtype=np.float32) for _ in range(extra))
    win = ShortWindow(body, raw, 10.0, float(times[-1]) if frames else 10.1, n_frames, 5,
                      extras, times, positions)
    return WindowMessage(WINDOW, body, win.t_end, win)


def test_rclpy_messages_round_trip_and_keep_their_class():
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import PointCloud2

    m = _window(extra=1)
    msg = encode_window_message(m, CloudClasses.for_rclpy())
    assert isinstance(msg, PointCloud2)
    back = deserialize_message(serialize_message(msg), PointCloud2)
    shapes = [(4, 4, 4), (2, 2, 2)]
    assert _same(decode_window_message(back, shapes), m)
    labelled = set_neutral(back, True)
    assert isinstance(labelled, PointCloud2) and labelled.header.stamp == msg.header.stamp
    assert decode_window_message(labelled, shapes).neutral == 1.0
    assert decode_window_message(back, shapes).neutral == 0.0     # the input is unchanged


def _points(msg):
    return np.frombuffer(bytes(msg.data), dtype=np.uint8).view(POINT_DTYPE).copy()


def _edit(msg, fn):
    """A copy of ``msg`` with its points changed by ``fn`` (width and sizes kept right)."""
    pts = fn(_points(msg)).astype(POINT_DTYPE)   # concatenate may pack the record
    out = _via_cdr(msg)
    out.width, out.row_step = len(pts), 64 * len(pts)
    out.data = np.frombuffer(pts.tobytes(), dtype=np.uint8).copy()
    return out


def _set(index, field, value):
    def fn(pts):
        pts[field][index] = value
        return pts
    return fn


SHAPES = [(4, 4, 4)]


@pytest.mark.parametrize(('edit', 'match'), [
    (lambda p: p[1:], 'first point is not the header point'),
    (lambda p: np.concatenate([p, p[:1]]), 'more header points'),
    (_set(0, 'i', 9), 'header kind 9 is not one of'),
    (_set(1, 'body', 4), r'points of bodies \[3, 4\]'),
    (_set(1, 'i', 4), r'grid 0: cell index beyond the model grid \(4, 4, 4\)'),
    (_set(1, 'grid', 7), r'grid ids \[7\] unknown: the model has 1 grid'),
    (lambda p: np.concatenate([p[:2], p[1:]]), 'grid 0: a cell is given twice'),
    (_set(1, 'value', np.nan), 'cell values must be finite and non-zero'),
    (lambda p: p[:-1], '39 joint points; a window of 2 frames has 40 or none'),
    (_set(-1, 't', 99.0), 'different or non-finite stamps'),
    (_set(-1, 'j', 20), 'joint point index beyond 2 frames x 20 joints'),
    (_set(0, 'j', 0), 'window of 0 frames'),
    (_set(0, 'py', 6.0), 'window index 6.0 does not match the header'),
    (_set(0, 't', np.nan), 'is not finite and ordered'),
])
def test_decoder_refuses_what_does_not_fit_and_names_it(edit, match):
    msg = encode_window_message(_window(), ROSBAGS)
    assert _same(decode_window_message(msg, SHAPES), _window())
    with pytest.raises(DataError, match=match):
        decode_window_message(_edit(msg, edit), SHAPES)


def test_decoder_refuses_a_cloud_of_another_layout():
    good = encode_window_message(_window(), ROSBAGS)
    field = TYPESTORE.types['sensor_msgs/msg/PointField']

    def changed(**kw):
        msg = encode_window_message(_window(), ROSBAGS)
        for k, v in kw.items():
            setattr(msg, k, v)
        return msg

    cases = [
        (changed(fields=good.fields[:-1]), 'fields do not match the short_mhstp layout'),
        (changed(fields=[*good.fields[:-1], field(name='pz', offset=56, datatype=7,
                                                  count=1)]), 'pz@56:7x1'),
        (changed(is_bigendian=True), 'big-endian'),
        (changed(height=2), 'cloud of 2 x'),
        (changed(point_step=60), 'point_step 60'),
        (changed(data=good.data[:-1]), 'data holds'),
        (changed(width=0, row_step=0, data=good.data[:0]), 'cloud of 1 x 0 points'),
    ]
    for msg, match in cases:
        with pytest.raises(DataError, match=match):
            decode_window_message(msg, SHAPES)
    with pytest.raises(DataError, match='not a PointCloud2'):
        decode_window_message(object(), SHAPES)
    with pytest.raises(DataError, match=r'grid ids \[1\] unknown: the model has 1 grid'):
        decode_window_message(encode_window_message(_window(extra=1), ROSBAGS), SHAPES)
    with pytest.raises(DataError, match=r'grid 0: cell index beyond the model grid'):
        decode_window_message(good, [(3, 3, 3)])


def test_events_carry_no_points_and_time_survives():
    for kind in (GAP, FORGET, FLUSH):
        m = WindowMessage(kind, 12, 1234.000000001)
        msg = encode_window_message(m, ROSBAGS)
        assert msg.width == 1
        assert _same(decode_window_message(_via_cdr(msg), SHAPES), m)
    event = encode_window_message(WindowMessage(GAP, 1, 5.0), ROSBAGS)
    with pytest.raises(DataError, match='gap event with 1 further points'):
        decode_window_message(_edit(event, _two_points), SHAPES)
    with pytest.raises(DataError, match='flush event at non-finite time'):
        decode_window_message(encode_window_message(WindowMessage(FLUSH, 1, math.nan),
                                                    ROSBAGS), SHAPES)


def _two_points(p):
    q = np.concatenate([p, p])
    q['grid'][1] = 0
    return q


def test_encoder_refuses_values_that_do_not_fit():
    with pytest.raises(DataError, match='body id -1 does not fit'):
        encode_window_message(WindowMessage(GAP, -1, 1.0), ROSBAGS)
    with pytest.raises(DataError, match='body id 4294967296 does not fit'):
        encode_window_message(WindowMessage(GAP, 2 ** 32, 1.0), ROSBAGS)
    with pytest.raises(ValueError, match='a window message carries a window'):
        WindowMessage(WINDOW, 1, 1.0)
    with pytest.raises(ValueError, match='kind must be one of'):
        WindowMessage(7, 1, 1.0)


def test_segment_events_round_trip_and_bad_text_is_refused():
    for ev in (SegmentEvent(3, 'start', 1.5, 1.2, 1.5, 'motion'),
               SegmentEvent(0, 'end', 9.0, 1.2, 8.7, 'neutral+short'),
               SegmentEvent(7, 'end', math.nan, math.nan, math.nan, 'forget')):
        text = encode_segment_event(ev)
        assert '"schema": 1' in text and 'NaN' not in text
        back = decode_segment_event(text)
        assert (back.body, back.event, back.reason) == (ev.body, ev.event, ev.reason)
        for a, b in ((back.stamp, ev.stamp), (back.t_start, ev.t_start),
                     (back.t_end, ev.t_end)):
            assert a == b or (math.isnan(a) and math.isnan(b))
    good = encode_segment_event(SegmentEvent(3, 'start', 1.5, 1.2, 1.5, 'motion'))
    for text, match in [('{', 'not JSON'), ('[]', 'not a JSON object'),
                        (good.replace('"schema": 1', '"schema": 2'), 'schema 2'),
                        (good.replace('"body": 3', '"body": -3'), 'body -3'),
                        (good.replace('"start"', '"middle"'), "event 'middle'"),
                        (good.replace('"stamp": 1.5', '"stamp": "x"'), "stamp 'x'"),
                        (good.replace('"motion"', '5'), 'reason 5')]:
        with pytest.raises(DataError, match=match):
            decode_segment_event(text)
