"""What the robot sees, as one ``visualization_msgs/MarkerArray`` for RViz (``scene_markers``).

Per tracked body, two markers in the skeletons' frame:

* namespace :data:`NS_SKELETON`, id = body: a ``LINE_LIST`` of the body's bones, each
  present joint joined to its nearest present ancestor of the kinematic tree (so layouts
  without wrists, ankles or hip centre, e.g. NiTE, still draw a whole body), in the body's
  colour (:data:`SCENE_COLORS`: never the red of a danger);
* namespace :data:`NS_LABEL`, id = body: a ``TEXT_VIEW_FACING`` marker
  :data:`LABEL_HEIGHT_M` above the head with the body's last decision, red for a danger
  (an alert) and white otherwise; absent while the body has no decision to show.

Markers carry a lifetime, so a body that leaves disappears from RViz by itself. The short
MH-STP of each body is not drawn here: the ``short_mhstp`` ``PointCloud2`` of the features
stage is directly viewable in RViz.

Pure: message classes come in a mapping (rclpy classes, whose omitted fields take their
defaults), nothing here imports a message package.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from mhstp_ros.core.normalization import nearest_present_ancestors
from mhstp_ros.core.skeleton import JOINT_INDEX, N_JOINTS
from mhstp_ros.msg_adapters.body_markers import BODY_COLORS

__all__ = ['BodyLabel', 'DANGER_RGB', 'LABEL_HEIGHT_M', 'NS_LABEL', 'NS_SKELETON',
           'SCENE_COLORS', 'SCENE_TYPES', 'bone_segments', 'body_color', 'scene_markers']

NS_SKELETON = 'skeleton'
NS_LABEL = 'label'
#: Height of the label above the head (m) and of its letters.
LABEL_HEIGHT_M = 0.35
TEXT_SIZE_M = 0.15
LINE_WIDTH_M = 0.03
#: Colour of a danger label (r, g, b); other labels are white.
DANGER_RGB = (1.0, 0.1, 0.1)
#: Body colours of the scene: the driver palette without its red.
SCENE_COLORS = BODY_COLORS[1:]
#: ``visualization_msgs/Marker`` constants.
LINE_LIST = 5
TEXT_VIEW_FACING = 9
ADD = 0
#: The message types :func:`scene_markers` needs, by ROS name.
SCENE_TYPES = ('visualization_msgs/msg/MarkerArray', 'visualization_msgs/msg/Marker',
               'std_msgs/msg/Header', 'std_msgs/msg/ColorRGBA', 'builtin_interfaces/msg/Time',
               'builtin_interfaces/msg/Duration', 'geometry_msgs/msg/Point',
               'geometry_msgs/msg/Vector3')

_HEAD = JOINT_INDEX['head']
_ROOT, _SPINE = JOINT_INDEX['hip_center'], JOINT_INDEX['spine']
_HIPS = (JOINT_INDEX['hip_left'], JOINT_INDEX['hip_right'])


@dataclass(frozen=True)
class BodyLabel:
    """The decision shown above one body: ``text`` and whether it is a danger."""

    text: str
    danger: bool = False


def bone_segments(positions: np.ndarray) -> np.ndarray:
    """(B, 2, 3) bone end points of ``positions`` (20, 3).

    Each present joint is joined to its nearest present ancestor; without a hip centre, the
    hips are joined to each other and the spine to their midpoint.
    """
    pos = np.asarray(positions, dtype=np.float64)
    if pos.shape != (N_JOINTS, 3):
        raise ValueError(f'positions must be ({N_JOINTS}, 3), got {pos.shape}')
    ok = np.isfinite(pos).all(axis=1)
    anc = nearest_present_ancestors(ok)
    joints = np.flatnonzero(ok & (anc >= 0))
    segs = [np.stack([pos[anc[joints]], pos[joints]], axis=1)]
    left, right = _HIPS
    if not ok[_ROOT] and ok[left] and ok[right]:
        segs.append(pos[[left, right]][None])
        if ok[_SPINE]:
            segs.append(np.stack([pos[_SPINE], 0.5 * (pos[left] + pos[right])])[None])
    return np.concatenate(segs)


def body_color(body: int) -> tuple[float, float, float]:
    """The scene colour (r, g, b) of ``body``."""
    return SCENE_COLORS[int(body) % len(SCENE_COLORS)]


def _top(pos: np.ndarray) -> np.ndarray | None:
    """Where a label goes: above the head, else above the highest present joint."""
    if np.isfinite(pos[_HEAD]).all():
        return pos[_HEAD]
    ok = np.isfinite(pos).all(axis=1)
    if not ok.any():
        return None
    return pos[ok][np.argmax(pos[ok, 2])]


def scene_markers(stamp_ns: int, frame_id: str, bodies: Mapping[int, np.ndarray],
                  labels: Mapping[int, BodyLabel], classes: Mapping[str, type], *,
                  lifetime_ns: int = 500_000_000) -> Any:
    """The ``MarkerArray`` of one frame: every body's bones and its label, if any.

    Args:
        stamp_ns: the skeleton frame's stamp (ns).
        frame_id: the skeletons' frame.
        bodies: ``{body: (20, 3)}`` canonical positions (m), missing joints NaN.
        labels: ``{body: BodyLabel}``; bodies without an entry get no label.
        classes: message classes by :data:`SCENE_TYPES` name.
        lifetime_ns: how long RViz keeps a marker that is not refreshed.
    """
    c = classes
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    header = c['std_msgs/msg/Header'](
        stamp=c['builtin_interfaces/msg/Time'](sec=sec, nanosec=nanosec), frame_id=frame_id)
    life = c['builtin_interfaces/msg/Duration'](
        sec=int(lifetime_ns // 1_000_000_000), nanosec=int(lifetime_ns % 1_000_000_000))
    point, color = c['geometry_msgs/msg/Point'], c['std_msgs/msg/ColorRGBA']
    marker = c['visualization_msgs/msg/Marker']
    out = []
    for body in sorted(bodies):
        pos = np.asarray(bodies[body], dtype=np.float64)
        segs = bone_segments(pos)
        r, g, b = body_color(body)
        if len(segs):
            out.append(marker(
                header=header, ns=NS_SKELETON, id=int(body), type=LINE_LIST, action=ADD,
                scale=c['geometry_msgs/msg/Vector3'](x=LINE_WIDTH_M, y=0.0, z=0.0),
                color=color(r=r, g=g, b=b, a=1.0), lifetime=life,
                points=[point(x=x, y=y, z=z) for x, y, z in segs.reshape(-1, 3).tolist()]))
        label, top = labels.get(body), _top(pos)
        if label is None or top is None:
            continue
        lr, lg, lb = DANGER_RGB if label.danger else (1.0, 1.0, 1.0)
        m = marker(header=header, ns=NS_LABEL, id=int(body), type=TEXT_VIEW_FACING,
                   action=ADD, text=label.text,
                   scale=c['geometry_msgs/msg/Vector3'](x=0.0, y=0.0, z=TEXT_SIZE_M),
                   color=color(r=lr, g=lg, b=lb, a=1.0), lifetime=life)
        m.pose.position = point(x=float(top[0]), y=float(top[1]),
                                z=float(top[2]) + LABEL_HEIGHT_M)
        m.pose.orientation.w = 1.0
        out.append(m)
    return c['visualization_msgs/msg/MarkerArray'](markers=out)
