"""A ``visualization_msgs/MarkerArray`` read straight from its CDR bytes: the fields skeletons use.

rclpy turns each received ``Marker`` into about fifteen Python message objects (header,
pose, scale, colour, lifetime, texture image, mesh file, ...), whose constructors check
every field, and rosbags' generic CDR reader also builds every field; for a driver that
sends one marker per joint and body this conversion dominates the skeleton adapter's time
(docs/results.md, "The node graph"). A subscription created with ``raw=True`` hands over
the serialised bytes instead; :func:`read_marker_array` walks them once and keeps, per
marker, only what :func:`~mhstp_ros.msg_adapters.marker_arrays.decode_marker_array` reads
(header stamp and ``frame_id``, ``id``, ``action``, ``pose.position``) in light objects with
the same attribute names, so the adapters take them as they take rclpy or rosbags messages.

The layout is the ROS 2 Jazzy ``Marker`` definition in plain CDR (XCDR1), little endian
(encapsulation ``00 01``, what Fast DDS and Cyclone DDS send on x86 and ARM): fields in
declaration order, each primitive aligned to its size relative to the payload start,
strings as ``uint32`` length (terminating NUL included) and bytes, sequences as ``uint32``
count and elements. The walk checks every length against the bytes left and that the
message ends where the bytes do (up to 3 padding bytes); anything else (another
encapsulation, a message that does not end there) gives ``None``, and the caller then
deserialises the message the ordinary way, so an unexpected layout costs time, never a
wrong joint.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

from mhstp_ros.errors import DataError

__all__ = ['CDR_LE', 'MarkerArrayView', 'MarkerView', 'read_marker_array']

#: Encapsulation header of plain little-endian CDR.
CDR_LE = b'\x00\x01'

_U32 = struct.Struct('<I')
_STAMP = struct.Struct('<iI')
_ID_TYPE_ACTION = struct.Struct('<iii')
_POSITION = struct.Struct('<3d')
# after the position: orientation (4 doubles) and scale (3 doubles), colour (4 floats),
# lifetime (int32, uint32), frame_locked (1 byte)
_AFTER_POSITION = 7 * 8 + 16 + 8 + 1


@dataclass(frozen=True, slots=True)
class _Stamp:
    sec: int
    nanosec: int


@dataclass(frozen=True, slots=True)
class _Header:
    stamp: _Stamp
    frame_id: str


@dataclass(frozen=True, slots=True)
class _Point:
    x: float
    y: float
    z: float


@dataclass(frozen=True, slots=True)
class _Pose:
    position: _Point


@dataclass(frozen=True, slots=True)
class MarkerView:
    """The fields of one ``Marker`` a skeleton adapter reads (same names as the message)."""

    header: _Header
    ns: str
    id: int
    type: int
    action: int
    pose: _Pose


@dataclass(frozen=True, slots=True)
class MarkerArrayView:
    """``markers`` read (at most the limit asked for) and how many the message holds."""

    markers: list[MarkerView]
    n_markers: int


class _Truncated(Exception):
    """A length or count runs past the end of the bytes."""


def _string(buf: bytes, pos: int, end: int) -> tuple[str, int]:
    pos = (pos + 3) & ~3
    if pos + 4 > end:
        raise _Truncated
    n = _U32.unpack_from(buf, pos)[0]
    start = pos + 4
    if n == 0 or start + n > end:      # a CDR string holds at least its NUL
        raise _Truncated
    return buf[start:start + n - 1].decode('utf-8', 'replace'), start + n


def _skip_string(buf: bytes, pos: int, end: int) -> int:
    return _string(buf, pos, end)[1]


def _skip_sequence(buf: bytes, pos: int, end: int, size: int, align: int) -> int:
    pos = (pos + 3) & ~3
    if pos + 4 > end:
        raise _Truncated
    n = _U32.unpack_from(buf, pos)[0]
    pos += 4
    if n:
        pos = (pos + align - 1) & ~(align - 1)
        pos += n * size
        if pos > end:
            raise _Truncated
    return pos


def read_marker_array(raw: bytes, limit: int | None = None) -> MarkerArrayView | None:
    """The markers of a serialised ``MarkerArray`` (see the module docstring).

    Args:
        raw: the serialised message (encapsulation header first).
        limit: read at most this many markers (``n_markers`` still says how many there
            are), so an oversized message is refused without walking it all.

    Returns:
        The markers, or ``None`` when ``raw`` is not little-endian plain CDR or does not
        walk as a Jazzy MarkerArray (deserialise it the ordinary way then).

    Raises:
        DataError: fewer than the 8 bytes of an encapsulation header and a count.
    """
    buf = bytes(raw)
    if len(buf) < 8:
        raise DataError(f'a serialised MarkerArray of {len(buf)} bytes')
    if buf[:2] != CDR_LE:
        return None
    # CDR alignment is relative to the payload after the 4-byte encapsulation header
    payload = buf[4:]
    end = len(payload)
    n = _U32.unpack_from(payload, 0)[0]
    want = n if limit is None else min(n, max(int(limit), 0))
    pos = 4
    markers: list[MarkerView] = []
    try:
        for _ in range(want):
            pos, marker = _marker(payload, pos, end)
            markers.append(marker)
    except (_Truncated, struct.error):
        return None
    if want == n and not 0 <= end - pos < 4:
        return None                     # not where a Jazzy MarkerArray ends
    return MarkerArrayView(markers, n)


def _marker(buf: bytes, pos: int, end: int) -> tuple[int, MarkerView]:
    pos = (pos + 3) & ~3
    if pos + 8 > end:
        raise _Truncated
    sec, nanosec = _STAMP.unpack_from(buf, pos)
    frame_id, pos = _string(buf, pos + 8, end)
    ns, pos = _string(buf, pos, end)
    pos = (pos + 3) & ~3
    mid, mtype, action = _ID_TYPE_ACTION.unpack_from(buf, pos)
    pos = (pos + 12 + 7) & ~7
    if pos + 24 + _AFTER_POSITION > end:
        raise _Truncated
    x, y, z = _POSITION.unpack_from(buf, pos)
    pos += 24 + _AFTER_POSITION
    pos = _skip_sequence(buf, pos, end, 24, 8)       # points
    pos = _skip_sequence(buf, pos, end, 16, 4)       # colors
    pos = _skip_string(buf, pos, end)                # texture_resource
    pos = ((pos + 3) & ~3) + 8                       # texture.header.stamp
    pos = _skip_string(buf, pos, end)                # texture.header.frame_id
    pos = _skip_string(buf, pos, end)                # texture.format
    pos = _skip_sequence(buf, pos, end, 1, 1)        # texture.data
    pos = _skip_sequence(buf, pos, end, 8, 4)        # uv_coordinates
    pos = _skip_string(buf, pos, end)                # text
    pos = _skip_string(buf, pos, end)                # mesh_resource
    pos = _skip_string(buf, pos, end)                # mesh_file.filename
    pos = _skip_sequence(buf, pos, end, 1, 1)        # mesh_file.data
    pos += 1                                         # mesh_use_embedded_materials
    if pos > end:
        raise _Truncated
    return pos, MarkerView(_Header(_Stamp(sec, nanosec), frame_id), ns, mid, mtype, action,
                           _Pose(_Point(x, y, z)))
