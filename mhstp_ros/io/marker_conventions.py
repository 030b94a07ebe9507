"""The skeleton conventions a converted bag can be written in, and how each is read back.

* ``canonical`` (default): the project's own convention
  (:mod:`mhstp_ros.msg_adapters.canonical`): ``id = body * 100 + joint``, ``joint`` an index
  into :data:`~mhstp_ros.core.skeleton.JOINTS`, metres, ``header.frame_id`` ``camera_link``
  (REP-103, the internal frame, positions copied unchanged).
* ``azure``: what the Azure Kinect ROS driver publishes on ``body_tracking_data``
  (:mod:`mhstp_ros.msg_adapters.azure_kinect`): ``id = body * 100 + k4abt_joint``, metres, in
  ``depth_camera_link`` axes (x right, y down, z forward). Each canonical joint goes to the
  K4ABT joint the adapter maps onto it (the inverse of
  :data:`~mhstp_ros.msg_adapters.azure_kinect.K4ABT_TO_CANONICAL`); K4ABT joints without a
  canonical counterpart (clavicles, hand tips, thumbs, ``spine_chest``, face) are not
  published, and neither are joints the recording lacks. Positions go through the inverse
  of the frame table's conversion (:meth:`AxisConversion.invert`), so
  :func:`~mhstp_ros.msg_adapters.azure_kinect.azure_markers_to_frame` returns the recorded
  skeleton again (axes are only permuted and negated: exact in float64).

The convention of a bag is stored in its metadata (custom data :data:`CONVENTION_KEY`), so
:mod:`mhstp_ros.io.bag_reader` decodes either without being told.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from mhstp_ros.core.skeleton import JOINT_INDEX, N_JOINTS
from mhstp_ros.errors import ConfigError, DataError
from mhstp_ros.msg_adapters.adapted_frame import AdapterOptions
from mhstp_ros.msg_adapters.azure_kinect import (
    FRAME_ID as AZURE_FRAME_ID,
)
from mhstp_ros.msg_adapters.azure_kinect import (
    K4ABT_JOINTS,
    K4ABT_TO_CANONICAL,
    azure_markers_to_frame,
)
from mhstp_ros.msg_adapters.body_markers import DELETE, ID_STRIDE, markers_to_frame
from mhstp_ros.msg_adapters.frames import resolve_frame

CANONICAL = 'canonical'
AZURE = 'azure'
#: Conventions ``mhstp convert --convention`` writes.
CONVENTIONS: tuple[str, ...] = (CANONICAL, AZURE)
#: Bag metadata (``custom_data``) key naming the convention of the skeleton topic.
CONVENTION_KEY = 'mhstp.convention'
#: ``header.frame_id`` each convention writes by default.
DEFAULT_FRAME_IDS: dict[str, str] = {CANONICAL: 'camera_link', AZURE: AZURE_FRAME_ID}

#: (20,) K4ABT joint index of each canonical joint (every canonical joint has one).
CANONICAL_TO_K4ABT = np.full(N_JOINTS, -1, dtype=np.int64)
for _k, _name in enumerate(K4ABT_JOINTS):
    if K4ABT_TO_CANONICAL[_name] is not None:
        CANONICAL_TO_K4ABT[JOINT_INDEX[K4ABT_TO_CANONICAL[_name]]] = _k
if (CANONICAL_TO_K4ABT < 0).any():  # pragma: no cover - a broken joint table
    raise ImportError('the K4ABT joint table leaves a canonical joint unmapped')

#: Reading a bag back: keep every body and joint the writer wrote (a bag is not a live
#: driver; a dropped body would silently change the recording).
_READ_OPTIONS = AdapterOptions(max_bodies=10_000, max_items=1_000_000, min_joints=1)


def check_convention(convention: str, frame_id: str) -> None:
    """Raise ``ConfigError`` for an unknown convention or a frame it cannot be read back in.

    The Azure adapter reads positions through the frame table, so the frame must be one
    the table knows (``depth_camera_link``, ``camera_base``, ``camera_body``, ...).
    """
    if convention not in CONVENTIONS:
        raise ConfigError(f'convention must be one of {CONVENTIONS}, got {convention!r}')
    if convention == AZURE:
        try:
            resolve_frame(frame_id)
        except DataError as exc:
            raise ConfigError(f'--frame-id {frame_id!r} for the azure convention: '
                              f'{exc.reason}') from None


def to_source_bodies(bodies: Mapping[int, np.ndarray], convention: str,
                     frame_id: str) -> dict[int, np.ndarray]:
    """Canonical ``{body: (20, 3)}`` internal metres -> positions in ``frame_id``'s axes.

    The joint order stays canonical; :func:`relabel_ids` renumbers the markers afterwards.
    """
    if convention == CANONICAL:
        return dict(bodies)
    conv = resolve_frame(frame_id)
    return {b: conv.invert(p) for b, p in bodies.items()}


def relabel_ids(msg: Any, convention: str) -> Any:
    """Renumber the markers of a canonical-order ``MarkerArray`` to ``convention`` (in place).

    ``body * 100 + canonical_joint`` becomes ``body * 100 + k4abt_joint`` for ``azure``; a
    body's ``DELETE`` marker (a body without any observed joint) keeps joint slot 0
    (``pelvis``).
    """
    if convention == CANONICAL:
        return msg
    for marker in msg.markers:
        body, joint = divmod(int(marker.id), ID_STRIDE)
        if int(marker.action) != DELETE:
            marker.id = body * ID_STRIDE + int(CANONICAL_TO_K4ABT[joint])
    return msg


def decode_frame(msg: Any, convention: str) -> tuple[int | None, dict[int, np.ndarray]]:
    """Stamp (ns) and canonical ``{body: (20, 3)}`` of a message of a converted bag.

    Raises:
        DataError: a message that does not follow ``convention`` (the reason names why).
    """
    if convention == CANONICAL:
        return markers_to_frame(msg)
    if convention != AZURE:
        raise DataError(f'unknown skeleton convention {convention!r} in the bag metadata '
                        f'(known: {", ".join(CONVENTIONS)})')
    frame = azure_markers_to_frame(msg, options=_READ_OPTIONS)
    if frame.rejections:
        r = frame.rejections[0]
        raise DataError(f'not an Azure Kinect driver skeleton: {r.detail} ({r.reason})')
    bodies = dict(frame.bodies)
    for marker in msg.markers:  # bodies present without a joint
        if int(marker.action) == DELETE:
            bodies.setdefault(int(marker.id) // ID_STRIDE, np.full((N_JOINTS, 3), np.nan))
    return frame.stamp_ns, dict(sorted(bodies.items()))
