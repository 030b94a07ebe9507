"""The skeletons PointCloud2 codec: exact round trips, the marker adapter's checks, refusals.

Bodies here are random (hypothesis) or hand-made edge cases (synthetic): the codec is pure
data layout, so synthetic values exercise it fully; real KARD frames cross it in
``test_skeleton_adapter_node.py`` and ``test_stage_nodes.py``.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from rosbags.typesys import Stores, get_typestore

from mhstp_ros.core.skeleton import N_JOINTS
from mhstp_ros.errors import DataError
from mhstp_ros.msg_adapters.adapted_frame import AdapterOptions
from mhstp_ros.msg_adapters.canonical import canonical_markers_to_frame
from mhstp_ros.msg_adapters.skeleton_cloud import (
    FRAME_ID,
    POINT_DTYPE,
    POINT_STEP,
    CloudClasses,
    decode_skeleton_cloud,
    encode_skeleton_cloud,
    encode_skeleton_points,
    skeleton_points,
)

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
ROSBAGS = CloudClasses.for_rosbags(TYPESTORE)
CLOUD = 'sensor_msgs/msg/PointCloud2'


def _via_cdr(msg):
    """What a bag or a DDS reader gives back for ``msg`` (rosbags CDR round trip)."""
    return TYPESTORE.deserialize_cdr(TYPESTORE.serialize_cdr(msg, CLOUD), CLOUD)


def _same_bodies(a: dict, b: dict) -> bool:
    return list(a) == list(b) and all(
        a[k].dtype == b[k].dtype == np.float64 and np.array_equal(a[k], b[k], equal_nan=True)
        for k in a)


@st.composite
def _bodies(draw):
    """Up to 5 bodies of random float64 positions, some joints missing."""
    rng = np.random.default_rng(draw(st.integers(0, 2 ** 32 - 1)))
    ids = draw(st.lists(st.integers(0, 2 ** 32 - 1), max_size=5, unique=True))
    out = {}
    for b in ids:
        p = rng.normal(0, 3, (N_JOINTS, 3)) * 10.0 ** rng.integers(-3, 3)
        p[rng.random(N_JOINTS) < draw(st.floats(0, 0.5))] = np.nan
        out[b] = p
    return out


@settings(max_examples=150, deadline=None)
@given(_bodies(), st.integers(0, 2 ** 31 * 10 ** 9 - 1))
def test_round_trip_through_cdr_is_exact(bodies, stamp_ns):
    msg = encode_skeleton_cloud(stamp_ns, bodies, ROSBAGS)
    assert msg.header.frame_id == FRAME_ID and msg.point_step == POINT_STEP
    assert msg.width == sum(int(np.isfinite(p).all(axis=1).sum()) for p in bodies.values())
    frame = decode_skeleton_cloud(_via_cdr(msg), AdapterOptions(min_joints=1))
    assert frame.stamp_ns == stamp_ns
    expected = {b: p for b, p in sorted(bodies.items()) if np.isfinite(p).all(axis=1).any()}
    assert _same_bodies(frame.bodies, expected)
    assert frame.rejections == []
    pts = np.frombuffer(bytes(msg.data), dtype=POINT_DTYPE)    # float32 copy for RViz
    np.testing.assert_array_equal(pts['x'], pts['px'].astype(np.float32))


@st.composite
def _points(draw):
    """Arbitrary points: repeated, interleaved or grouped bodies, bad joints, NaN, inf."""
    n = draw(st.integers(0, 60))
    rng = np.random.default_rng(draw(st.integers(0, 2 ** 32 - 1)))
    pts = np.zeros(n, dtype=POINT_DTYPE)
    body = rng.integers(0, draw(st.integers(1, 6)), n)
    if draw(st.booleans()):
        body = np.sort(body)                      # grouped as the encoder writes them
    pts['body'] = body
    pts['joint'] = rng.integers(0, draw(st.sampled_from([N_JOINTS, N_JOINTS + 3, 99])), n)
    xyz = rng.normal(0, 1, (n, 3))
    xyz[rng.random((n, 3)) < draw(st.sampled_from([0.0, 0.01, 0.1]))] = np.nan
    xyz[rng.random((n, 3)) < 0.01] = np.inf
    for a, (c, p) in enumerate((('x', 'px'), ('y', 'py'), ('z', 'pz'))):
        pts[c] = xyz[:, a]
        pts[p] = xyz[:, a]
    options = AdapterOptions(max_bodies=draw(st.integers(1, 6)), min_joints=draw(
        st.integers(1, N_JOINTS)), max_items=draw(st.sampled_from([30, 1024])))
    return pts, options


def _as_markers(stamp_ns: int, pts: np.ndarray) -> SimpleNamespace:
    """The same points as a canonical MarkerArray (``id = body * 100 + joint``), in order.

    Duck-typed on the fields the marker adapter reads (it takes rclpy and rosbags objects).
    """
    sec, nanosec = divmod(stamp_ns, 1_000_000_000)
    header = SimpleNamespace(stamp=SimpleNamespace(sec=sec, nanosec=nanosec), frame_id=FRAME_ID)
    return SimpleNamespace(markers=[SimpleNamespace(
        action=0, header=header, id=int(p['body']) * 100 + int(p['joint']),
        pose=SimpleNamespace(position=SimpleNamespace(x=float(p['px']), y=float(p['py']),
                                                      z=float(p['pz'])))) for p in pts])


@settings(max_examples=200, deadline=None)
@given(_points())
def test_validation_is_that_of_the_canonical_marker_adapter(case):
    pts, options = case
    stamp_ns = 1_700_000_000_123_456_789
    frame = decode_skeleton_cloud(_via_cdr(encode_skeleton_points(stamp_ns, pts, ROSBAGS)),
                                  options)
    reference = canonical_markers_to_frame(_as_markers(stamp_ns, pts), options=options)
    assert _same_bodies(frame.bodies, reference.bodies)
    assert [(r.reason, r.body) for r in frame.rejections] == \
        [(r.reason, r.body) for r in reference.rejections]
    if len(pts):
        assert frame.stamp_ns == stamp_ns


def _one_body(changes=None):
    p = np.arange(N_JOINTS * 3, dtype=np.float64).reshape(N_JOINTS, 3) / 7.0
    pts = skeleton_points({4: p, 8: p + 1.0})
    for (i, name), value in (changes or {}).items():
        pts[name][i] = value
    return encode_skeleton_points(5_000_000_123, pts, ROSBAGS)


@pytest.mark.parametrize(('change', 'reason'), [
    ({(3, 'px'): math.nan}, 'non_finite'),
    ({(3, 'joint'): N_JOINTS}, 'bad_id'),
    ({(3, 'joint'): 2}, 'duplicate'),
])
def test_a_bad_joint_drops_its_body_only_with_its_reason(change, reason):
    frame = decode_skeleton_cloud(_one_body(change))
    assert list(frame.bodies) == [8]
    assert [(r.reason, r.body) for r in frame.rejections] == [(reason, 4)]
    assert frame.rejections[0].detail.startswith('body 4: ')


def test_limits_refuse_bodies_or_the_whole_message():
    msg = _one_body()
    few = decode_skeleton_cloud(msg, AdapterOptions(max_bodies=1))
    assert list(few.bodies) == [4] and few.counts == {'too_many_bodies': 1}
    whole = decode_skeleton_cloud(msg, AdapterOptions(max_items=39))
    assert whole.bodies == {} and whole.counts == {'too_many_items': 1}
    assert whole.stamp_ns == 5_000_000_123
    p = np.full((N_JOINTS, 3), np.nan)
    p[:5] = 1.0
    sparse = decode_skeleton_cloud(encode_skeleton_cloud(1, {2: p}, ROSBAGS))
    assert sparse.counts == {'too_few_joints': 1}
    moved = _via_cdr(_one_body())
    moved.header.frame_id = 'my_camera'
    assert decode_skeleton_cloud(moved).counts == {'unknown_frame': 2}


@pytest.mark.parametrize(('edit', 'match'), [
    (lambda m: setattr(m, 'point_step', 40), 'point_step 40'),
    (lambda m: setattr(m, 'row_step', m.row_step + 1), 'row_step'),
    (lambda m: setattr(m, 'is_bigendian', True), 'big-endian'),
    (lambda m: setattr(m, 'height', 2), '2 x 40'),
    (lambda m: setattr(m, 'fields', m.fields[:-1]), 'fields do not match'),
    (lambda m: setattr(m.fields[4], 'datatype', 6), r'joint@16:6x1'),
    (lambda m: setattr(m, 'data', m.data[:-1]), 'data holds 1919 bytes'),
    (lambda m: setattr(m, 'fields', None), 'not a PointCloud2'),
])
def test_a_cloud_off_the_layout_is_refused_naming_the_problem(edit, match):
    msg = _via_cdr(_one_body())
    edit(msg)
    with pytest.raises(DataError, match=match):
        decode_skeleton_cloud(msg)


@pytest.mark.parametrize(('stamp', 'bodies', 'match'), [
    (-1, {0: np.zeros((N_JOINTS, 3))}, 'stamp -1'),
    (2 ** 31 * 10 ** 9, {0: np.zeros((N_JOINTS, 3))}, 'stamp'),
    (0, {-1: np.zeros((N_JOINTS, 3))}, 'body id -1'),
    (0, {2 ** 32: np.zeros((N_JOINTS, 3))}, 'body id'),
    (0, {1: np.zeros((15, 3))}, r'shape \(15, 3\)'),
    (0, {1: np.array([[0.0, math.nan, 0.0]] * N_JOINTS)}, 'joint 0 has a non-finite'),
    (0, {1: np.full((N_JOINTS, 3), math.inf)}, 'non-finite'),
])
def test_the_encoder_refuses_what_does_not_fit(stamp, bodies, match):
    with pytest.raises(DataError, match=match):
        encode_skeleton_cloud(stamp, bodies, ROSBAGS)


def test_rclpy_messages_round_trip_exactly_and_keep_their_class():
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import PointCloud2

    rng = np.random.default_rng(7)
    bodies = {b: rng.normal(0, 1, (N_JOINTS, 3)) for b in (0, 3, 11, 2 ** 32 - 1)}
    bodies[3][[2, 9]] = np.nan
    stamp_ns = 1_734_000_000_999_999_999
    msg = encode_skeleton_cloud(stamp_ns, bodies, CloudClasses.for_rclpy())
    assert isinstance(msg, PointCloud2)
    back = deserialize_message(serialize_message(msg), PointCloud2)
    for m in (msg, back):
        frame = decode_skeleton_cloud(m)
        assert frame.stamp_ns == stamp_ns and frame.rejections == []
        assert _same_bodies(frame.bodies, dict(sorted(bodies.items())))
    # the same bytes as the rosbags encoding
    assert bytes(back.data) == bytes(encode_skeleton_cloud(stamp_ns, bodies, ROSBAGS).data)
