"""Short MH-STP windows and body events <-> ``sensor_msgs/PointCloud2``; segment events <-> JSON.

The ``short_mhstp`` and ``labelled_mhstp`` topics carry one
:class:`~mhstp_ros.core.stage_messages.WindowMessage` per message: a sparse cloud of the
occupied cells of the window's grids (RViz shows them in a unit cube), the window's frames
as joint points (the classifier's stage 2 reads them, so it needs no second subscription)
and one header point, first, that says what the message is.

Layout: ``height`` 1, ``width`` = points, little endian, ``is_dense`` False,
``point_step`` :data:`POINT_STEP` (64 bytes, every field naturally aligned),
``header.stamp`` = the message time (the window's last frame or the event time, source
clock), ``header.frame_id`` :data:`FRAME_ID`. Fields (byte offset, type):

=======  ======  =======  =====================================================================
field    offset  type     meaning
=======  ======  =======  =====================================================================
x, y, z  0/4/8   FLOAT32  grid point: cell centre ``(i + 0.5) / n_i - 0.5`` (unit cube); joint
                          point: position (m); header point: NaN
value    12      FLOAT32  grid point: raw motion-history value (whole frames, exact); header
                          point: neutral verdict (``labelled_mhstp``: 1.0 neutral, else 0.0)
grid     16      UINT8    0 = main grid, 1.. = extra grids (arm grid), 200 = joint point,
                          255 = header point
i, j, k  18/20/  UINT16   grid point: cell index; joint point: (frame in window, joint, 0);
         22               header point: (kind, frames in window, window index mod 65536)
body     24      UINT32   body id (every point)
t        32      FLOAT64  joint point: frame stamp (s); header point: window ``t_start`` (kind
                          window) or the event time (gap, forget, flush)
px, py,  40/48/  FLOAT64  joint point: exact position (m); header point: ``px`` = message time
pz       56               ``t`` (window ``t_end``, event time), ``py`` = window index (both
                          exact); else NaN
=======  ======  =======  =====================================================================

Kinds (``i`` of the header point): :data:`WINDOW`, :data:`GAP`, :data:`FORGET`,
:data:`FLUSH`. The decoder checks everything against the model's grid shapes and refuses a
message that does not fit with a :class:`~mhstp_ros.errors.DataError` naming what is wrong.
Encoding and decoding round-trip exactly (float32 raw values, float64 stamps and positions).

``segments`` events are JSON text, schema :data:`SEGMENTS_SCHEMA`:
``{"schema": 1, "body": B, "event": "start"|"end", "stamp": t, "t_start": .., "t_end": ..,
"reason": ..}`` (non-finite times as ``null``).
"""

from __future__ import annotations

import array
import importlib
import json
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from rosbags.typesys import Stores, get_typestore

from mhstp_ros.core.skeleton import N_JOINTS
from mhstp_ros.core.stage_messages import (
    EVENTS,
    FLUSH,
    FORGET,
    GAP,
    KIND_NAMES,
    WINDOW,
    SegmentEvent,
    WindowMessage,
)
from mhstp_ros.core.streaming import ShortWindow
from mhstp_ros.errors import DataError

__all__ = ['FLUSH', 'FORGET', 'FRAME_ID', 'GAP', 'POINT_DTYPE', 'POINT_STEP', 'SEGMENTS_SCHEMA',
           'WINDOW', 'CloudClasses', 'WindowMessage', 'decode_segment_event',
           'decode_window_message', 'encode_segment_event', 'encode_window_message',
           'set_neutral']

#: ``header.frame_id`` of every message.
FRAME_ID = 'mhstp_grid'
#: ``grid`` of a joint point and of the header point.
JOINT_POINT = 200
HEADER_POINT = 255
#: Schema number of the ``segments`` JSON.
SEGMENTS_SCHEMA = 1

# PointField datatypes (identical in every ROS distribution)
_UINT8, _UINT16, _UINT32, _FLOAT32, _FLOAT64 = 2, 4, 6, 7, 8
_NP = {_UINT8: '<u1', _UINT16: '<u2', _UINT32: '<u4', _FLOAT32: '<f4', _FLOAT64: '<f8'}
#: (name, byte offset, PointField datatype) of every field, in offset order.
FIELDS: tuple[tuple[str, int, int], ...] = (
    ('x', 0, _FLOAT32), ('y', 4, _FLOAT32), ('z', 8, _FLOAT32), ('value', 12, _FLOAT32),
    ('grid', 16, _UINT8), ('i', 18, _UINT16), ('j', 20, _UINT16), ('k', 22, _UINT16),
    ('body', 24, _UINT32), ('t', 32, _FLOAT64), ('px', 40, _FLOAT64), ('py', 48, _FLOAT64),
    ('pz', 56, _FLOAT64),
)
#: Bytes per point.
POINT_STEP = 64
#: The numpy record of one point.
POINT_DTYPE = np.dtype({'names': [f[0] for f in FIELDS], 'formats': [_NP[f[2]] for f in FIELDS],
                        'offsets': [f[1] for f in FIELDS], 'itemsize': POINT_STEP})
_MAX_EXTRA_GRIDS = JOINT_POINT - 1
_MAX_U16 = 0xFFFF
_MAX_U32 = 0xFFFFFFFF
_CLOUD_TYPES = ('sensor_msgs/msg/PointCloud2', 'sensor_msgs/msg/PointField',
                'std_msgs/msg/Header', 'builtin_interfaces/msg/Time')


@dataclass(frozen=True)
class CloudClasses:
    """The message classes of one backend, and how that backend holds ``data`` bytes.

    Use :meth:`for_rclpy` (objects for an rclpy publisher) or :meth:`for_rosbags` (objects
    for ``typestore.serialize_cdr``).
    """

    classes: Mapping[str, type]
    to_data: Callable[[bytes], Any]

    @classmethod
    def for_rosbags(cls, typestore: Any = None) -> CloudClasses:
        """Classes of rosbags (default typestore: ROS 2 Jazzy); ``data`` as a uint8 array."""
        if typestore is None:
            typestore = get_typestore(Stores.ROS2_JAZZY)
        return cls({t: typestore.types[t] for t in _CLOUD_TYPES},
                   lambda b: np.frombuffer(b, dtype=np.uint8).copy())

    @classmethod
    def for_rclpy(cls) -> CloudClasses:
        """Classes of rclpy (message packages imported lazily); ``data`` as ``array('B')``.

        An ``array('B')`` is what the generated setter stores without checking each byte
        in Python.
        """
        classes = {}
        for t in _CLOUD_TYPES:
            pkg, _, name = t.split('/')
            classes[t] = getattr(importlib.import_module(f'{pkg}.msg'), name)
        return cls(classes, lambda b: array.array('B', b))


def _stamp(classes: Mapping[str, type], t: float) -> Any:
    ns = round(t * 1e9) if math.isfinite(t) and t > 0 else 0
    sec, nanosec = divmod(int(ns), 1_000_000_000)
    return classes['builtin_interfaces/msg/Time'](sec=sec, nanosec=nanosec)


def _check_body(body: int) -> int:
    if isinstance(body, bool) or not 0 <= int(body) <= _MAX_U32:
        raise DataError(f'body id {body!r} does not fit the short_mhstp body field (uint32)')
    return int(body)


def _points(m: WindowMessage) -> np.ndarray:
    """The points of one message (header point first)."""
    body = _check_body(m.body)
    win = m.window
    raws: list[np.ndarray] = []
    if win is not None:
        raws = [np.asarray(win.raw), *(np.asarray(e) for e in win.extra)]
        if len(raws) - 1 > _MAX_EXTRA_GRIDS:
            raise DataError(f'{len(raws) - 1} extra grids; short_mhstp holds at most '
                            f'{_MAX_EXTRA_GRIDS}')
        if not 1 <= win.n_frames <= _MAX_U16:
            raise DataError(f'window of {win.n_frames} frames does not fit (1..{_MAX_U16})')
    cells = [np.nonzero(r) for r in raws]
    n_cells = sum(len(c[0]) for c in cells)
    frames = 0 if win is None or win.positions is None else int(win.n_frames)
    pts = np.zeros(1 + n_cells + frames * N_JOINTS, dtype=POINT_DTYPE)
    nan = np.nan
    pts['t'] = pts['px'] = pts['py'] = pts['pz'] = nan
    pts['body'] = body
    head = {'x': nan, 'y': nan, 'z': nan, 'grid': HEADER_POINT, 'i': m.kind,
            'value': np.float32(m.neutral), 'px': m.t, 't': m.t}
    if win is not None:
        head.update(j=win.n_frames, k=int(win.index) & _MAX_U16, t=win.t_start, py=win.index)
    for name, value in head.items():
        pts[name][0] = value
    at = 1
    for g, (raw, idx) in enumerate(zip(raws, cells, strict=True)):
        n = len(idx[0])
        if raw.ndim != 3:
            raise DataError(f'grid {g} has shape {raw.shape}; short_mhstp holds 3-d grids')
        if max(raw.shape) > _MAX_U16 + 1:
            raise DataError(f'grid {g} of shape {raw.shape} does not fit uint16 indices')
        seg = pts[at:at + n]
        seg['grid'] = g
        for axis, (name, coord) in enumerate((('i', 'x'), ('j', 'y'), ('k', 'z'))):
            seg[name] = idx[axis]
            seg[coord] = (idx[axis] + 0.5) / raw.shape[axis] - 0.5
        seg['value'] = raw[idx]
        at += n
    if frames:
        times = np.asarray(win.times, dtype=np.float64)
        pos = np.asarray(win.positions, dtype=np.float64)
        if times.shape != (frames,) or pos.shape != (frames, N_JOINTS, 3):
            raise DataError(f'window frames of shapes {times.shape} and {pos.shape}; need '
                            f'({frames},) and ({frames}, {N_JOINTS}, 3)')
        seg = pts[at:]
        seg['grid'] = JOINT_POINT
        seg['i'] = np.repeat(np.arange(frames), N_JOINTS)
        seg['j'] = np.tile(np.arange(N_JOINTS), frames)
        seg['k'] = 0
        seg['t'] = np.repeat(times, N_JOINTS)
        flat = pos.reshape(-1, 3)
        for a, (c, p) in enumerate((('x', 'px'), ('y', 'py'), ('z', 'pz'))):
            seg[c] = flat[:, a]
            seg[p] = flat[:, a]
    return pts


def encode_window_message(m: WindowMessage, classes: CloudClasses) -> Any:
    """One ``PointCloud2`` (of ``classes``' backend) holding ``m`` (see the module docstring).

    Raises:
        DataError: a value that does not fit the layout (body id, frame count, grid).
    """
    pts = _points(m)
    c = classes.classes
    field_cls = c['sensor_msgs/msg/PointField']
    header = c['std_msgs/msg/Header'](stamp=_stamp(c, m.t), frame_id=FRAME_ID)
    return c['sensor_msgs/msg/PointCloud2'](
        header=header, height=1, width=len(pts),
        fields=[field_cls(name=n, offset=o, datatype=d, count=1) for n, o, d in FIELDS],
        is_bigendian=False, point_step=POINT_STEP, row_step=POINT_STEP * len(pts),
        data=classes.to_data(pts.tobytes()), is_dense=False)


def read_points(msg: Any, *, layout: str, fields: Sequence[tuple[str, int, int]],
                point_step: int, dtype: np.dtype, allow_empty: bool = False) -> np.ndarray:
    """The points of a 1 x N cloud after checking it has ``layout``'s fields and sizes.

    Shared by the ``short_mhstp`` and ``skeletons`` codecs; ``allow_empty`` accepts a
    cloud without points (1 x 0 or 0 x 0). Raises :class:`DataError` naming what does not match.
    """
    try:
        have_fields = sorted(((str(f.name), int(f.offset), int(f.datatype), int(f.count))
                              for f in msg.fields), key=lambda f: f[1])
        height, width = int(msg.height), int(msg.width)
        step, row = int(msg.point_step), int(msg.row_step)
        big = bool(msg.is_bigendian)
        data = msg.data
    except (AttributeError, TypeError, ValueError) as exc:
        raise DataError(f'not a PointCloud2: {exc}') from None
    if have_fields != [(n, o, d, 1) for n, o, d in fields]:
        have = ', '.join(f'{n}@{o}:{d}x{k}' for n, o, d, k in have_fields) or 'none'
        raise DataError(f'fields do not match the {layout} layout (have {have})')
    if big:
        raise DataError(f'big-endian cloud; {layout} is little endian')
    if allow_empty:
        if height != 1 and not (height == 0 and width == 0):
            raise DataError(f'cloud of {height} x {width} points; {layout} is 1 x N')
    elif height != 1 or width < 1:
        raise DataError(f'cloud of {height} x {width} points; {layout} is 1 x N, N >= 1')
    if step != point_step or row != point_step * width:
        raise DataError(f'point_step {step} / row_step {row}; need {point_step} / '
                        f'{point_step * width}')
    buf = data if isinstance(data, (bytes, bytearray, memoryview, np.ndarray, array.array)) \
        else bytes(data)
    raw = np.frombuffer(buf, dtype=np.uint8)
    if raw.size != row:
        raise DataError(f'data holds {raw.size} bytes; {width} points need {row}')
    return raw.view(dtype)


def _cloud_points(msg: Any) -> np.ndarray:
    """The points of a ``short_mhstp`` cloud (``DataError`` names what is wrong)."""
    return read_points(msg, layout='short_mhstp', fields=FIELDS, point_step=POINT_STEP,
                       dtype=POINT_DTYPE)


def decode_window_message(msg: Any, grid_shapes: Sequence[tuple[int, int, int]]
                          ) -> WindowMessage:
    """The :class:`WindowMessage` of one ``short_mhstp`` / ``labelled_mhstp`` cloud.

    Args:
        msg: ``sensor_msgs/PointCloud2`` (rclpy or rosbags object).
        grid_shapes: the model's grid shapes, main grid first, then each extra grid.

    Raises:
        DataError: layout, kinds, body ids, indices or frames that do not fit, named.
    """
    shapes = [tuple(int(n) for n in s) for s in grid_shapes]
    if not shapes:
        raise ValueError('grid_shapes needs at least the main grid')
    pts = _cloud_points(msg)
    head = pts[0]
    if int(head['grid']) != HEADER_POINT:
        raise DataError(f'first point is not the header point (grid {int(head["grid"])}, '
                        f'need {HEADER_POINT})')
    grid = pts['grid']
    if (grid[1:] == HEADER_POINT).any():
        raise DataError(f'{int((grid[1:] == HEADER_POINT).sum())} more header points; a '
                        'message has exactly one')
    kind, body = int(head['i']), int(head['body'])
    if kind not in KIND_NAMES:
        raise DataError(f'header kind {kind} is not one of {sorted(KIND_NAMES)}')
    if (pts['body'] != body).any():
        raise DataError(f'points of bodies {sorted(set(pts["body"].tolist()))} in one '
                        f'message of body {body}')
    neutral = float(head['value'])
    t = float(head['px'])
    if kind != WINDOW:
        if len(pts) != 1:
            raise DataError(f'{KIND_NAMES[kind]} event with {len(pts) - 1} further points')
        if not math.isfinite(t) and kind != FORGET:
            raise DataError(f'{KIND_NAMES[kind]} event at non-finite time {t}')
        return WindowMessage(kind, body, t, None, neutral)
    n_frames = int(head['j'])
    index_f = float(head['py'])
    if n_frames < 1:
        raise DataError('window of 0 frames')
    if not (math.isfinite(index_f) and index_f >= 0 and index_f == int(index_f)
            and int(index_f) & _MAX_U16 == int(head['k'])):
        raise DataError(f'window index {index_f} does not match the header (k {int(head["k"])})')
    t_start = float(head['t'])
    if not (math.isfinite(t_start) and math.isfinite(t) and t_start <= t):
        raise DataError(f'window span {t_start} .. {t} s is not finite and ordered')
    bad = (grid != HEADER_POINT) & (grid != JOINT_POINT) & (grid >= len(shapes))
    if bad.any():
        raise DataError(f'grid ids {sorted(set(grid[bad].tolist()))} unknown: the model has '
                        f'{len(shapes)} grid(s)')
    raws = _grids(pts, grid, shapes)
    times, positions = _frames(pts[grid == JOINT_POINT], n_frames, t_start, t)
    win = ShortWindow(body, raws[0], t_start, t, n_frames, int(index_f), tuple(raws[1:]),
                      times, positions)
    return WindowMessage(WINDOW, body, t, win, neutral)


def _grids(pts: np.ndarray, grid: np.ndarray, shapes: list[tuple[int, ...]]
           ) -> list[np.ndarray]:
    raws = []
    for g, shape in enumerate(shapes):
        sel = pts[grid == g]
        raw = np.zeros(shape, dtype=np.float32)
        if len(sel):
            idx = [sel[a].astype(np.int64) for a in ('i', 'j', 'k')]
            out = [a for a, n in zip(idx, shape, strict=True) if (a >= n).any()]
            if out:
                raise DataError(f'grid {g}: cell index beyond the model grid {shape}')
            flat = np.ravel_multi_index(idx, shape)
            if len(np.unique(flat)) != len(flat):
                raise DataError(f'grid {g}: a cell is given twice')
            values = sel['value']
            if not np.isfinite(values).all() or (values == 0).any():
                raise DataError(f'grid {g}: cell values must be finite and non-zero')
            raw.reshape(-1)[flat] = values
        raws.append(raw)
    return raws


def _frames(joints: np.ndarray, n_frames: int, t_start: float, t_end: float
            ) -> tuple[np.ndarray | None, np.ndarray | None]:
    if len(joints) == 0:
        return None, None
    if len(joints) != n_frames * N_JOINTS:
        raise DataError(f'{len(joints)} joint points; a window of {n_frames} frames has '
                        f'{n_frames * N_JOINTS} or none')
    f = joints['i'].astype(np.int64)
    j = joints['j'].astype(np.int64)
    if (f >= n_frames).any() or (j >= N_JOINTS).any() or (joints['k'] != 0).any():
        raise DataError(f'joint point index beyond {n_frames} frames x {N_JOINTS} joints')
    flat = f * N_JOINTS + j
    if len(np.unique(flat)) != len(flat):
        raise DataError('a joint point is given twice')
    order = np.argsort(flat, kind='stable')
    joints = joints[order]
    stamps = joints['t'].reshape(n_frames, N_JOINTS)
    times = stamps[:, 0].copy()
    if not (stamps == times[:, None]).all() or not np.isfinite(times).all():
        raise DataError('joint points of one frame have different or non-finite stamps')
    if times[0] != t_start or times[-1] != t_end:
        raise DataError(f'frames span {times[0]} .. {times[-1]} s, the header '
                        f'{t_start} .. {t_end} s')
    positions = np.stack([joints['px'], joints['py'], joints['pz']], axis=-1)
    return times, positions.reshape(n_frames, N_JOINTS, 3)


def set_neutral(msg: Any, neutral: bool) -> Any:
    """A copy of a ``short_mhstp`` cloud with the header point's neutral verdict set.

    The copy is of the same class as ``msg`` (rclpy or rosbags); its ``data`` is new, the
    rest is shared. Raises :class:`DataError` when ``msg`` is not a short_mhstp cloud.
    """
    pts = _cloud_points(msg).copy()
    if int(pts[0]['grid']) != HEADER_POINT:
        raise DataError('first point is not the header point')
    pts[0]['value'] = 1.0 if neutral else 0.0
    data = pts.tobytes()
    if isinstance(msg.data, np.ndarray):
        data = np.frombuffer(data, dtype=np.uint8).copy()
    else:
        data = array.array('B', data)
    return type(msg)(header=msg.header, height=msg.height, width=msg.width,
                     fields=msg.fields, is_bigendian=msg.is_bigendian,
                     point_step=msg.point_step, row_step=msg.row_step, data=data,
                     is_dense=msg.is_dense)


def _time_or_none(v: float) -> float | None:
    return float(v) if math.isfinite(v) else None


def encode_segment_event(ev: SegmentEvent) -> str:
    """The ``segments`` JSON text of one event (schema :data:`SEGMENTS_SCHEMA`)."""
    return json.dumps({'schema': SEGMENTS_SCHEMA, 'body': int(ev.body), 'event': ev.event,
                       'stamp': _time_or_none(ev.stamp), 't_start': _time_or_none(ev.t_start),
                       't_end': _time_or_none(ev.t_end), 'reason': str(ev.reason)},
                      sort_keys=True, allow_nan=False)


def decode_segment_event(text: str) -> SegmentEvent:
    """The :class:`SegmentEvent` of one ``segments`` JSON text.

    Raises:
        DataError: not JSON, another schema, or a missing or mistyped field (named).
    """
    try:
        doc = json.loads(text)
    except (TypeError, ValueError) as exc:
        raise DataError(f'segments event is not JSON: {exc}') from None
    if not isinstance(doc, dict):
        raise DataError('segments event is not a JSON object')
    if doc.get('schema') != SEGMENTS_SCHEMA:
        raise DataError(f'segments schema {doc.get("schema")!r}; this reader knows '
                        f'{SEGMENTS_SCHEMA}')
    body = doc.get('body')
    if isinstance(body, bool) or not isinstance(body, int) or body < 0:
        raise DataError(f'segments body {body!r} is not a body id')
    if doc.get('event') not in EVENTS:
        raise DataError(f'segments event {doc.get("event")!r} is not one of {EVENTS}')
    times = []
    for key in ('stamp', 't_start', 't_end'):
        v = doc.get(key, 'missing')
        if v is None:
            times.append(math.nan)
        elif isinstance(v, (int, float)) and not isinstance(v, bool):
            times.append(float(v))
        else:
            raise DataError(f'segments {key} {v!r} is not a time')
    if not isinstance(doc.get('reason'), str):
        raise DataError(f'segments reason {doc.get("reason")!r} is not text')
    return SegmentEvent(body, doc['event'], *times, doc['reason'])
