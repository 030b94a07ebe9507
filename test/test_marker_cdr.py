"""marker_cdr: a MarkerArray read from its CDR bytes equals rclpy's deserialisation.

Synthetic markers (random, labelled): every variable-length field of ``Marker`` (strings,
points, colours, texture, uv coordinates, mesh file) gets random lengths, including empty,
so each alignment case of the walk is met; rclpy (Fast CDR) and rosbags serialise them.
"""

from __future__ import annotations

import random

import pytest
from geometry_msgs.msg import Point
from rclpy.serialization import serialize_message
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray, UVCoordinate

from mhstp_ros.errors import DataError
from mhstp_ros.io.bag_format import MARKER_ARRAY, jazzy_typestore
from mhstp_ros.msg_adapters.marker_cdr import read_marker_array


def random_marker(rng: random.Random) -> Marker:
    m = Marker()
    m.header.stamp.sec = rng.randint(0, 2**31 - 1)
    m.header.stamp.nanosec = rng.randint(0, 999_999_999)
    m.header.frame_id = 'f' * rng.randint(0, 7)
    m.ns = 'n' * rng.randint(0, 5)
    m.id, m.type = rng.randint(-5, 3000), rng.randint(0, 11)
    m.action = rng.choice([0, 2, 3])
    m.pose.position.x, m.pose.position.y, m.pose.position.z = (rng.uniform(-5, 5)
                                                               for _ in range(3))
    m.frame_locked = rng.random() < 0.5
    m.points = [Point(x=1.0) for _ in range(rng.choice([0, 0, 1, 3]))]
    m.colors = [ColorRGBA() for _ in range(rng.choice([0, 1, 2]))]
    m.texture_resource = 'r' * rng.randint(0, 3)
    m.texture.header.frame_id = 't' * rng.randint(0, 3)
    m.texture.format = 'png'[:rng.randint(0, 3)]
    m.texture.data = bytes(rng.randint(0, 5))
    m.uv_coordinates = [UVCoordinate() for _ in range(rng.choice([0, 1, 3]))]
    m.text = 'x' * rng.randint(0, 9)
    m.mesh_resource = 'm' * rng.randint(0, 4)
    m.mesh_file.filename = 'q' * rng.randint(0, 4)
    m.mesh_file.data = bytes(rng.randint(0, 6))
    m.mesh_use_embedded_materials = rng.random() < 0.5
    return m


def _fields(m) -> tuple:
    p = m.pose.position
    return (m.header.stamp.sec, m.header.stamp.nanosec, m.header.frame_id, m.ns, m.id,
            m.type, m.action, p.x, p.y, p.z)


@pytest.mark.parametrize('writer', ['rclpy', 'rosbags'])
def test_random_markers_read_as_deserialised(writer):
    rng = random.Random(7)
    ts = jazzy_typestore()
    for _ in range(150):
        arr = MarkerArray(markers=[random_marker(rng) for _ in range(rng.randint(0, 6))])
        raw = serialize_message(arr)
        if writer == 'rosbags':
            raw = bytes(ts.serialize_cdr(ts.deserialize_cdr(raw, MARKER_ARRAY), MARKER_ARRAY))
        view = read_marker_array(raw)
        assert view is not None and view.n_markers == len(arr.markers)
        assert [_fields(m) for m in view.markers] == [_fields(m) for m in arr.markers]


def test_limit_truncation_and_other_encodings():
    rng = random.Random(3)
    arr = MarkerArray(markers=[random_marker(rng) for _ in range(5)])
    raw = bytes(serialize_message(arr))
    view = read_marker_array(raw, limit=2)
    assert view.n_markers == 5 and [_fields(m) for m in view.markers] == \
        [_fields(m) for m in arr.markers[:2]]
    assert read_marker_array(raw[:-9]) is None                  # ends early
    assert read_marker_array(raw + bytes(8)) is None            # does not end where it should
    assert read_marker_array(b'\x00\x00' + raw[2:]) is None     # big-endian CDR: not walked
    with pytest.raises(DataError, match='6 bytes'):
        read_marker_array(raw[:6])
