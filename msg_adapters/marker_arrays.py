"""``visualization_msgs/MarkerArray`` skeletons with ``id = body * stride + joint``.

The message layout the Azure Kinect ROS driver made common (``body_tracking_data``): one
marker per joint, the joint's position in ``pose.position``, ``header`` per marker. The
canonical, Azure Kinect and Kinect v2 adapters differ only in the joint table and the frames;
this is the decoding they share. Markers whose ``action`` is not ``ADD`` (``DELETE``,
``DELETEALL``) carry no joint and are skipped.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mhstp_ros.msg_adapters.adapted_frame import (
    BAD_ID,
    TOO_MANY_ITEMS,
    AdaptedFrame,
    AdapterOptions,
    BodyAccumulator,
    refuse_message,
    stamp_to_ns,
)

#: ``visualization_msgs/Marker.ADD`` (``MODIFY`` is the same value).
ADD = 0
#: Marker id of joint ``j`` of body ``b`` is ``b * DEFAULT_ID_STRIDE + j`` (Azure Kinect driver).
DEFAULT_ID_STRIDE = 100


def decode_marker_array(msg: Any, *, n_source: int, source_index: np.ndarray,
                        canonical_index: np.ndarray, options: AdapterOptions,
                        id_stride: int = DEFAULT_ID_STRIDE) -> AdaptedFrame:
    """Decode a marker-array skeleton message into canonical bodies.

    Args:
        msg: a ``visualization_msgs/MarkerArray`` (rclpy or rosbags object, or any object
            with the same fields, e.g. a
            :class:`~mhstp_ros.msg_adapters.marker_cdr.MarkerArrayView`).
        n_source: joints of the convention; a marker whose ``id % id_stride`` is not below it
            drops its body (``bad_id``).
        source_index: source joint indices of the joint map (``adapted_frame.joint_map``).
        canonical_index: the canonical joint index of each of them.
        options: frame conversion, limits and ``min_joints``.
        id_stride: ``id = body * id_stride + joint``.
    """
    markers = msg.markers
    acc = BodyAccumulator(n_source, source_index, canonical_index, options)
    # a MarkerArrayView (marker_cdr) read only the first markers of an oversized message
    n_markers = getattr(msg, 'n_markers', None) or len(markers)
    if n_markers > options.max_items:
        first = stamp_to_ns(markers[0].header.stamp)
        return refuse_message(TOO_MANY_ITEMS, f'{n_markers} markers, more than '
                                                  f'max_items={options.max_items}', first)
    for marker in markers:
        if int(marker.action) != ADD:
            continue
        header = marker.header
        stamp_ns = stamp_to_ns(header.stamp)
        if acc.stamp_ns is None:
            acc.stamp_ns = stamp_ns  # the first marker's stamp is the message's
        mid = int(marker.id)
        if mid < 0:
            acc.reject(BAD_ID, None, f'marker id {mid} is negative')
            continue
        body, joint = divmod(mid, id_stride)
        if joint >= n_source:
            acc.reject(BAD_ID, body, f'body {body}: marker id {mid} is not body * {id_stride} '
                                     f'+ joint (joint index 0..{n_source - 1})')
            continue
        p = marker.pose.position
        acc.add(body, joint, float(p.x), float(p.y), float(p.z), stamp_ns, header.frame_id)
    return acc.finish()
