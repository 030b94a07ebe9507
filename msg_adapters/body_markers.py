"""Skeleton arrays <-> ``visualization_msgs/MarkerArray`` (the only place they meet).

Convention (Azure Kinect ROS driver, ``/body_tracking_data``): one ``SPHERE`` marker per
tracked joint, ``id = body * 100 + joint_index`` (index into
:data:`mhstp_ros.core.skeleton.JOINTS`), ``header.stamp`` = frame time, ``header.frame_id`` = the
sensor frame (``camera_link``, REP-103: x forward, y left, z up, which is our internal frame, so
positions are copied unchanged, metres, float64). Missing joints are omitted.

Two small extensions keep a bag round trip exact and stay harmless for RViz and for any
consumer of the driver convention:

* a body that is present in a frame but has no observed joint is sent as one ``DELETE``
  marker with ``id = body * 100`` (RViz removes that sphere; :func:`markers_to_bodies`
  returns the body with all joints ``NaN``);
* frames synthesised by ``mhstp convert --gap-fill hold`` use the marker namespace
  :data:`FILL_NS`, real frames the empty namespace.

Everything here is duck-typed on field names, so it works with rclpy messages and with
rosbags message objects alike.
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
from rosbags.typesys import Stores, get_typestore

from mhstp_ros.core.skeleton import N_JOINTS
from mhstp_ros.errors import DataError

#: Marker id of joint ``j`` of body ``b`` is ``b * ID_STRIDE + j``.
ID_STRIDE = 100
#: Marker namespace of frames synthesised as gap filler (``mhstp convert --gap-fill hold``).
FILL_NS = 'mhstp_gap_fill'
#: Sphere diameter in metres (as the Azure Kinect driver).
MARKER_SCALE = 0.05
#: Marker lifetime in nanoseconds (0.25 s, as the Azure Kinect driver).
MARKER_LIFETIME_NS = 250_000_000
#: Body colours (r, g, b), chosen by ``body % len(BODY_COLORS)``.
BODY_COLORS: tuple[tuple[float, float, float], ...] = (
    (0.90, 0.10, 0.10), (0.10, 0.60, 0.90), (0.20, 0.80, 0.20),
    (0.95, 0.65, 0.10), (0.60, 0.30, 0.85), (0.10, 0.80, 0.75),
)

# Marker constants (identical in every ROS distribution).
SPHERE = 2
ADD = 0
DELETE = 2
DELETEALL = 3

_MARKER_TYPES = (
    'visualization_msgs/msg/MarkerArray', 'visualization_msgs/msg/Marker',
    'visualization_msgs/msg/MeshFile', 'sensor_msgs/msg/CompressedImage',
    'std_msgs/msg/Header', 'std_msgs/msg/ColorRGBA', 'builtin_interfaces/msg/Time',
    'builtin_interfaces/msg/Duration', 'geometry_msgs/msg/Pose', 'geometry_msgs/msg/Point',
    'geometry_msgs/msg/Quaternion', 'geometry_msgs/msg/Vector3',
)


def marker_id(body: int, joint: int) -> int:
    """The marker id of ``joint`` (index into ``JOINTS``) of ``body``."""
    return int(body) * ID_STRIDE + int(joint)


def stamp_to_ns(stamp: Any) -> int:
    """Nanoseconds of a ``builtin_interfaces/Time`` (``sec``, ``nanosec``)."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def markers_to_frame(msg: Any) -> tuple[int | None, dict[int, np.ndarray]]:
    """Decode a ``MarkerArray`` into its stamp and per-body joint positions.

    Args:
        msg: a ``visualization_msgs/MarkerArray`` (rclpy or rosbags object).

    Returns:
        ``(stamp_ns, bodies)``: the common ``header.stamp`` in nanoseconds (``None`` for an
        empty array) and ``{body_id: (20, 3) float64}`` in metres, ``NaN`` where a joint is
        missing, bodies in ascending id order.

    Raises:
        DataError: a marker id that is not ``body * 100 + joint`` with a joint index below 20,
            a joint given twice, markers of one array with different stamps, or a
            non-finite position.
    """
    stamp_ns: int | None = None
    bodies: dict[int, np.ndarray] = {}
    for marker in msg.markers:
        action = int(marker.action)
        if action == DELETEALL:
            continue
        ns = stamp_to_ns(marker.header.stamp)
        if stamp_ns is None:
            stamp_ns = ns
        elif ns != stamp_ns:
            raise DataError(f'markers of one MarkerArray have different stamps '
                            f'({stamp_ns} ns and {ns} ns)')
        mid = int(marker.id)
        body, joint = divmod(mid, ID_STRIDE)
        if mid < 0 or joint >= N_JOINTS:
            raise DataError(f'marker id {mid} is not body * {ID_STRIDE} + joint '
                            f'(joint index 0..{N_JOINTS - 1})')
        arr = bodies.get(body)
        if arr is None:
            arr = bodies[body] = np.full((N_JOINTS, 3), np.nan)
        if action == DELETE:
            continue
        if not math.isnan(arr[joint, 0]):
            raise DataError(f'marker id {mid} (body {body}, joint {joint}) appears twice')
        p = marker.pose.position
        xyz = (float(p.x), float(p.y), float(p.z))
        if not all(math.isfinite(v) for v in xyz):
            raise DataError(f'marker id {mid} has a non-finite position {xyz}')
        arr[joint] = xyz
    return stamp_ns, dict(sorted(bodies.items()))


def markers_to_bodies(msg: Any) -> tuple[float, dict[int, np.ndarray]]:
    """Stamp in seconds and ``{body_id: (20, 3)}`` joint positions of a ``MarkerArray``.

    Same as :func:`markers_to_frame` with the stamp in seconds (``NaN`` for an empty array,
    which has no header to take it from).
    """
    stamp_ns, bodies = markers_to_frame(msg)
    return (math.nan if stamp_ns is None else stamp_ns * 1e-9), bodies


def is_fill_frame(msg: Any) -> bool:
    """True when every marker of ``msg`` is synthesised gap filler (namespace ``FILL_NS``)."""
    return bool(msg.markers) and all(m.ns == FILL_NS for m in msg.markers)


class MarkerArrayBuilder:
    """Builds ``MarkerArray`` objects for one message backend (rosbags or rclpy).

    Use :meth:`for_rosbags` (objects for ``typestore.serialize_cdr``) or :meth:`for_rclpy`
    (objects for an rclpy publisher). With ``share_constants`` the markers of a builder share
    their constant parts (orientation, scale, colour, lifetime, empty texture and mesh) and
    the markers of one frame share their header: about twice as fast, for objects that are
    serialised and dropped (the rosbags writer), not edited afterwards.
    """

    def __init__(self, classes: Mapping[str, type], empty_bytes: Callable[[], Any], *,
                 share_constants: bool = False) -> None:
        self.classes = dict(classes)
        self.empty_bytes = empty_bytes
        self.share_constants = share_constants
        missing = [t for t in _MARKER_TYPES if t not in self.classes]
        if missing:
            raise TypeError(f'message classes missing: {missing}')
        self._shared: dict[str, Any] = {}
        self._colors: dict[int, Any] = {}

    @classmethod
    def for_rosbags(cls, typestore: Any = None) -> MarkerArrayBuilder:
        """Builder for rosbags objects (default typestore: ROS 2 Jazzy), constants shared."""
        if typestore is None:
            typestore = get_typestore(Stores.ROS2_JAZZY)
        return cls({t: typestore.types[t] for t in _MARKER_TYPES},
                   lambda: np.zeros(0, dtype=np.uint8), share_constants=True)

    @classmethod
    def for_rclpy(cls, *, share_constants: bool = False) -> MarkerArrayBuilder:
        """Builder for rclpy message objects (imports the message packages lazily).

        ``share_constants`` for messages that are published and dropped (a node's output).
        """
        classes = {}
        for t in _MARKER_TYPES:
            pkg, _, name = t.split('/')
            classes[t] = getattr(importlib.import_module(f'{pkg}.msg'), name)
        return cls(classes, bytes, share_constants=share_constants)

    def build(self, stamp_ns: int, bodies: Mapping[int, np.ndarray], *,
              frame_id: str = 'camera_link', fill: bool = False) -> Any:
        """One ``MarkerArray`` for a frame.

        Args:
            stamp_ns: frame time in nanoseconds (``header.stamp`` of every marker).
            bodies: ``{body_id: (20, 3)}`` positions in metres, internal frame; a joint with
                any non-finite coordinate counts as missing and is omitted.
            frame_id: ``header.frame_id`` of every marker.
            fill: mark the frame as synthesised gap filler (namespace :data:`FILL_NS`).
        """
        stamp_ns = int(stamp_ns)
        if stamp_ns < 0:
            raise ValueError(f'stamp must be >= 0 ns, got {stamp_ns}')
        sec, nanosec = divmod(stamp_ns, 1_000_000_000)
        c = self.classes
        time_cls = c['builtin_interfaces/msg/Time']
        header_cls = c['std_msgs/msg/Header']

        def header() -> Any:
            return header_cls(stamp=time_cls(sec=sec, nanosec=nanosec), frame_id=frame_id)

        frame_header = header() if self.share_constants else None
        ns = FILL_NS if fill else ''
        markers = []
        for body in sorted(bodies):
            if int(body) < 0:
                raise ValueError(f'body id must be >= 0, got {body}')
            pos = np.asarray(bodies[body], dtype=np.float64)
            if pos.shape != (N_JOINTS, 3):
                raise ValueError(f'body {body}: positions must be ({N_JOINTS}, 3), '
                                 f'got {pos.shape}')
            present = np.flatnonzero(np.isfinite(pos).all(axis=1))
            if present.size == 0:
                markers.append(self._marker(frame_header or header(), ns, marker_id(body, 0),
                                            DELETE, (0.0, 0.0, 0.0), int(body)))
                continue
            for j, xyz in zip(present.tolist(), pos[present].tolist(), strict=True):
                markers.append(self._marker(frame_header or header(), ns, marker_id(body, j),
                                            ADD, xyz, int(body)))
        return c['visualization_msgs/msg/MarkerArray'](markers=markers)

    def _constant(self, name: str) -> Any:
        """A constant sub-message (shared when ``share_constants``)."""
        if self.share_constants and name in self._shared:
            return self._shared[name]
        c = self.classes
        if name == 'orientation':
            obj = c['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=1.0)
        elif name == 'scale':
            obj = c['geometry_msgs/msg/Vector3'](x=MARKER_SCALE, y=MARKER_SCALE,
                                                 z=MARKER_SCALE)
        elif name == 'lifetime':
            obj = c['builtin_interfaces/msg/Duration'](sec=0, nanosec=MARKER_LIFETIME_NS)
        elif name == 'texture':
            obj = c['sensor_msgs/msg/CompressedImage'](
                header=c['std_msgs/msg/Header'](
                    stamp=c['builtin_interfaces/msg/Time'](sec=0, nanosec=0), frame_id=''),
                format='', data=self.empty_bytes())
        else:  # mesh_file
            obj = c['visualization_msgs/msg/MeshFile'](filename='', data=self.empty_bytes())
        if self.share_constants:
            self._shared[name] = obj
        return obj

    def _color(self, body: int) -> Any:
        if self.share_constants and body in self._colors:
            return self._colors[body]
        r, g, b = BODY_COLORS[body % len(BODY_COLORS)]
        obj = self.classes['std_msgs/msg/ColorRGBA'](r=r, g=g, b=b, a=1.0)
        if self.share_constants:
            self._colors[body] = obj
        return obj

    def _marker(self, header: Any, ns: str, mid: int, action: int, xyz: Any,
                body: int) -> Any:
        c = self.classes
        x, y, z = xyz
        return c['visualization_msgs/msg/Marker'](
            header=header, ns=ns, id=mid, type=SPHERE, action=action,
            pose=c['geometry_msgs/msg/Pose'](
                position=c['geometry_msgs/msg/Point'](x=x, y=y, z=z),
                orientation=self._constant('orientation')),
            scale=self._constant('scale'), color=self._color(body),
            lifetime=self._constant('lifetime'), frame_locked=False, points=[], colors=[],
            texture_resource='', texture=self._constant('texture'), uv_coordinates=[],
            text='', mesh_resource='', mesh_file=self._constant('mesh_file'),
            mesh_use_embedded_materials=False)
