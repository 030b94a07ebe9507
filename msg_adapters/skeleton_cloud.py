"""Canonical skeletons of one frame <-> ``sensor_msgs/PointCloud2`` (the ``skeletons`` topic).

``skeleton_adapter`` publishes every frame's bodies as one cloud and ``mhstp_features``
decodes it: one point per present canonical joint of every body, built and parsed as one
numpy record array (a ``MarkerArray`` with a full ``Marker`` per joint costs far more to
build, publish and read in rclpy). RViz shows the cloud as the skeletons' joints.

Layout: ``height`` 1, ``width`` = points, little endian, ``is_dense`` (every point finite),
``point_step`` :data:`POINT_STEP` (48 bytes, every field naturally aligned),
``header.stamp`` = the source stamp (nanoseconds exact), ``header.frame_id`` :data:`FRAME_ID`
(REP-103, metres, the internal frame). Fields (byte offset, type):

==========  ==========  =======  ===============================================================
field       offset      type     meaning
==========  ==========  =======  ===============================================================
x, y, z     0/4/8       FLOAT32  joint position (m), rounded to float32 (for RViz)
body        12          UINT32   body id
joint       16          UINT16   canonical joint index (:data:`~mhstp_ros.core.skeleton.JOINTS`)
px, py, pz  24/32/40    FLOAT64  the exact joint position (m): what the decoder reads
==========  ==========  =======  ===============================================================

Missing joints have no point. The encoder writes the points body by body, joints in index
order. The decoder validates each body on its own with the reasons of
:mod:`mhstp_ros.msg_adapters.adapted_frame`, exactly as
:func:`~mhstp_ros.msg_adapters.canonical.canonical_markers_to_frame` does for the canonical
``MarkerArray`` (``non_finite``, ``bad_id`` for a joint index of 20 or more, ``duplicate``,
``too_few_joints``, ``too_many_bodies``, ``unknown_frame``; ``too_many_items`` refuses the
whole message), and refuses a cloud whose fields or sizes do not match the layout with a
:class:`~mhstp_ros.errors.DataError` naming what is wrong.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from mhstp_ros.core.skeleton import N_JOINTS
from mhstp_ros.errors import DataError
from mhstp_ros.msg_adapters.adapted_frame import (
    BAD_ID,
    DUPLICATE,
    NON_FINITE,
    TOO_FEW_JOINTS,
    TOO_MANY_BODIES,
    TOO_MANY_ITEMS,
    UNKNOWN_FRAME,
    AdaptedFrame,
    AdapterOptions,
    BodyAccumulator,
    Rejection,
    refuse_message,
    stamp_to_ns,
)
from mhstp_ros.msg_adapters.short_mhstp import CloudClasses, read_points

__all__ = ['FIELDS', 'FRAME_ID', 'POINT_DTYPE', 'POINT_STEP', 'CloudClasses',
           'decode_skeleton_cloud', 'encode_skeleton_cloud', 'encode_skeleton_points',
           'skeleton_points']

#: ``header.frame_id`` of every message (REP-103, the internal frame).
FRAME_ID = 'camera_link'

# PointField datatypes (identical in every ROS distribution)
_UINT16, _UINT32, _FLOAT32, _FLOAT64 = 4, 6, 7, 8
_NP = {_UINT16: '<u2', _UINT32: '<u4', _FLOAT32: '<f4', _FLOAT64: '<f8'}
#: (name, byte offset, PointField datatype) of every field, in offset order.
FIELDS: tuple[tuple[str, int, int], ...] = (
    ('x', 0, _FLOAT32), ('y', 4, _FLOAT32), ('z', 8, _FLOAT32), ('body', 12, _UINT32),
    ('joint', 16, _UINT16), ('px', 24, _FLOAT64), ('py', 32, _FLOAT64), ('pz', 40, _FLOAT64),
)
#: Bytes per point.
POINT_STEP = 48
#: The numpy record of one point.
POINT_DTYPE = np.dtype({'names': [f[0] for f in FIELDS], 'formats': [_NP[f[2]] for f in FIELDS],
                        'offsets': [f[1] for f in FIELDS], 'itemsize': POINT_STEP})
_MAX_U32 = 0xFFFFFFFF
#: ``builtin_interfaces/Time.sec`` is an int32.
_MAX_STAMP_NS = (2**31) * 1_000_000_000 - 1
_IDENTITY = np.arange(N_JOINTS, dtype=np.intp)


def skeleton_points(bodies: Mapping[int, np.ndarray]) -> np.ndarray:
    """The points of ``bodies`` (``{id: (20, 3)}`` metres, NaN rows = missing joints).

    Raises:
        DataError: a body id outside 0..2**32-1, a shape other than (20, 3), or a joint
            that is neither fully finite nor fully NaN (naming the body and joint).
    """
    ids, blocks = [], []
    for body, positions in bodies.items():
        if isinstance(body, bool) or not isinstance(body, (int, np.integer)) \
                or not 0 <= int(body) <= _MAX_U32:
            raise DataError(f'body id {body!r} does not fit the skeletons body field (uint32)')
        pos = np.asarray(positions, dtype=np.float64)
        if pos.shape != (N_JOINTS, 3):
            raise DataError(f'body {body}: positions of shape {pos.shape}, need ({N_JOINTS}, 3)')
        finite = np.isfinite(pos)
        present = finite.all(axis=1)
        partial = ~present & ~np.isnan(pos).all(axis=1)
        if partial.any():
            j = int(np.flatnonzero(partial)[0])
            raise DataError(f'body {body}: joint {j} has a non-finite position {pos[j]}')
        ids.append(int(body))
        blocks.append((np.flatnonzero(present), pos[present]))
    n = sum(len(j) for j, _ in blocks)
    pts = np.zeros(n, dtype=POINT_DTYPE)  # zeroed padding: the same bytes every time
    at = 0
    for body, (joints, xyz) in zip(ids, blocks, strict=True):
        seg = pts[at:at + len(joints)]
        seg['body'] = body
        seg['joint'] = joints
        for a, (c, p) in enumerate((('x', 'px'), ('y', 'py'), ('z', 'pz'))):
            seg[c] = xyz[:, a]
            seg[p] = xyz[:, a]
        at += len(joints)
    return pts


def encode_skeleton_points(stamp_ns: int, points: np.ndarray, classes: CloudClasses) -> Any:
    """One ``PointCloud2`` (of ``classes``' backend) holding ``points`` as they are.

    ``points`` is a :data:`POINT_DTYPE` array (:func:`skeleton_points`); nothing is checked
    but the stamp, so tests can write any content.

    Raises:
        DataError: a stamp outside 0 .. 2**31 s.
    """
    if isinstance(stamp_ns, bool) or not 0 <= int(stamp_ns) <= _MAX_STAMP_NS:
        raise DataError(f'stamp {stamp_ns!r} ns outside 0..{_MAX_STAMP_NS} ns')
    pts = np.ascontiguousarray(points, dtype=POINT_DTYPE)
    c = classes.classes
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    header = c['std_msgs/msg/Header'](
        stamp=c['builtin_interfaces/msg/Time'](sec=sec, nanosec=nanosec), frame_id=FRAME_ID)
    field_cls = c['sensor_msgs/msg/PointField']
    return c['sensor_msgs/msg/PointCloud2'](
        header=header, height=1, width=len(pts),
        fields=[field_cls(name=n, offset=o, datatype=d, count=1) for n, o, d in FIELDS],
        is_bigendian=False, point_step=POINT_STEP, row_step=POINT_STEP * len(pts),
        data=classes.to_data(pts.tobytes()),
        is_dense=bool(np.isfinite(pts['px']).all() and np.isfinite(pts['py']).all()
                      and np.isfinite(pts['pz']).all()))


def encode_skeleton_cloud(stamp_ns: int, bodies: Mapping[int, np.ndarray],
                          classes: CloudClasses) -> Any:
    """The ``skeletons`` cloud of one frame: ``bodies`` ``{id: (20, 3)}`` at ``stamp_ns``.

    Raises:
        DataError: a stamp, body id or position that does not fit (see
            :func:`skeleton_points`).
    """
    return encode_skeleton_points(stamp_ns, skeleton_points(bodies), classes)


def _cloud_points(msg: Any) -> np.ndarray:
    """The points of a ``skeletons`` cloud (``DataError`` names what is wrong)."""
    return read_points(msg, layout='skeletons', fields=FIELDS, point_step=POINT_STEP,
                       dtype=POINT_DTYPE, allow_empty=True)


def _runs(body: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """Start and end of each body's run of points, or ``None`` if a body has two runs."""
    cut = np.flatnonzero(body[1:] != body[:-1]) + 1
    starts = np.concatenate(([0], cut))
    ends = np.concatenate((cut, [len(body)]))
    if len(np.unique(body[starts])) != len(starts):
        return None
    return starts, ends


def decode_skeleton_cloud(msg: Any, options: AdapterOptions | None = None) -> AdaptedFrame:
    """The canonical bodies of one ``skeletons`` cloud, validated body by body.

    Args:
        msg: ``sensor_msgs/PointCloud2`` (rclpy or rosbags object).
        options: limits and ``min_joints`` (default :class:`AdapterOptions`); ``axes`` /
            ``units`` apply as for any adapter (none: ``camera_link`` is the internal frame).

    Returns:
        The frame at ``header.stamp``: the bodies that passed, ascending ids, and one
        :class:`Rejection` per refused body (or the whole message, ``too_many_items``).

    Raises:
        DataError: fields, sizes or byte order that do not match the layout.
    """
    options = options or AdapterOptions()
    pts = _cloud_points(msg)
    try:
        stamp_ns = stamp_to_ns(msg.header.stamp)
        frame_id = str(msg.header.frame_id)
    except (AttributeError, TypeError, ValueError) as exc:
        raise DataError(f'PointCloud2 without a usable header: {exc}') from None
    if len(pts) > options.max_items:
        return refuse_message(TOO_MANY_ITEMS, f'{len(pts)} points, more than '
                                              f'max_items={options.max_items}', stamp_ns)
    if len(pts) == 0:
        return AdaptedFrame(stamp_ns, {}, [])
    body = pts['body'].astype(np.int64)
    joint = pts['joint'].astype(np.int64)
    xyz = np.stack([pts['px'], pts['py'], pts['pz']], axis=1)
    runs = _runs(body)
    if runs is None:            # a body's points not together: the general, per-point path
        acc = BodyAccumulator(N_JOINTS, _IDENTITY, _IDENTITY, options)
        acc.stamp_ns = stamp_ns
        for i in range(len(pts)):
            acc.add(int(body[i]), int(joint[i]), *map(float, xyz[i]), stamp_ns, frame_id)
        return acc.finish()
    rejections: list[Rejection] = []
    kept: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    for start, end in zip(*runs, strict=True):
        b = int(body[start])
        fault = _first_fault(joint[start:end], xyz[start:end], len(kept) >= options.max_bodies,
                             options.max_bodies)
        if fault is None:
            kept[b] = (joint[start:end], xyz[start:end])
        else:
            rejections.append(Rejection(fault[0], b, f'body {b}: {fault[1]}'))
    return _finish(stamp_ns, frame_id, kept, rejections, options)


def _finish(stamp_ns: int, frame_id: str, kept: dict[int, tuple[np.ndarray, np.ndarray]],
            rejections: list[Rejection], options: AdapterOptions) -> AdaptedFrame:
    """Convert and count the joints of the bodies that passed (as ``BodyAccumulator``)."""
    out: dict[int, np.ndarray] = {}
    try:
        conv = options.conversion(frame_id)
    except DataError as err:
        rejections += [Rejection(UNKNOWN_FRAME, b, f'body {b}: {err}') for b in sorted(kept)]
        return AdaptedFrame(stamp_ns, out, rejections)
    for b in sorted(kept):
        joints, xyz = kept[b]
        canonical = np.full((N_JOINTS, 3), np.nan)
        canonical[joints] = xyz
        canonical = conv.apply(canonical)
        n = int(np.isfinite(canonical).all(axis=1).sum())
        if n < options.min_joints:
            rejections.append(Rejection(TOO_FEW_JOINTS, b, f'body {b}: {n} canonical joints, '
                                        f'fewer than min_joints={options.min_joints}'))
            continue
        out[b] = canonical
    return AdaptedFrame(stamp_ns, out, rejections)


def _first_fault(joint: np.ndarray, xyz: np.ndarray, full: bool, max_bodies: int
                 ) -> tuple[str, str] | None:
    """The reason and detail of the first bad point of one body's run, in point order.

    The order of the checks per point is that of :class:`BodyAccumulator`: joint index,
    the body limit (at the body's first joint), finite position, duplicate.
    """
    bad_joint = joint >= N_JOINTS
    if bad_joint[0]:
        return BAD_ID, f'joint index {int(joint[0])} outside 0..{N_JOINTS - 1}'
    if full:
        return TOO_MANY_BODIES, f'more than {max_bodies} bodies'
    nonfinite = ~np.isfinite(xyz).all(axis=1) & ~bad_joint
    order = np.argsort(joint, kind='stable')
    dup_sorted = np.zeros(len(joint), dtype=bool)
    dup_sorted[1:] = joint[order][1:] == joint[order][:-1]
    dup = np.zeros(len(joint), dtype=bool)
    dup[order] = dup_sorted
    dup &= ~bad_joint & ~nonfinite
    fault = bad_joint | nonfinite | dup
    if not fault.any():
        return None
    i = int(np.argmax(fault))
    if bad_joint[i]:
        return BAD_ID, f'joint index {int(joint[i])} outside 0..{N_JOINTS - 1}'
    if nonfinite[i]:
        return NON_FINITE, f'joint {int(joint[i])} has a non-finite position {tuple(xyz[i])}'
    return DUPLICATE, f'joint {int(joint[i])} appears twice'
