"""ROS 2 node ``skeleton_adapter``: a Kinect driver's skeletons in, canonical skeletons out.

Subscribes the driver's topic (by ``driver``: ``body_tracking_data`` MarkerArray for azure,
kinect2 and canonical, ``body_poses`` PoseArray for kinect2_poses and pose_array, ``/tf``
TFMessage for nite), maps every body with the pure adapters of
:mod:`mhstp_ros.msg_adapters` (joints, units and axes from ``header.frame_id`` or the
``axes`` parameter) and publishes ``skeletons``: one ``sensor_msgs/PointCloud2`` per frame
with every body's canonical joints (Kinect v1 joints, metres, REP-103 ``camera_link``, the
source stamp; :mod:`mhstp_ros.msg_adapters.skeleton_cloud`). Each refused body is counted
by reason on ``/diagnostics`` (an unknown frame is ERROR), the other bodies of its message
are kept; a skeleton that does not look human over the last second raises WARN naming the
likely cause.
"""

from __future__ import annotations

import importlib
import time
from collections.abc import Callable
from typing import Any

from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message

from mhstp_ros.core.skeleton import JOINTS, N_JOINTS
from mhstp_ros.errors import ConfigError, DataError
from mhstp_ros.msg_adapters.adapted_frame import (
    DEFAULT_MIN_JOINTS,
    UNKNOWN_FRAME,
    AdaptedFrame,
    AdapterOptions,
    joint_map,
)
from mhstp_ros.msg_adapters.azure_kinect import azure_markers_to_frame
from mhstp_ros.msg_adapters.canonical import canonical_markers_to_frame
from mhstp_ros.msg_adapters.frames import AXES_PRESETS, UNITS
from mhstp_ros.msg_adapters.kinect2 import (
    KINECT2_JOINTS,
    KINECT2_TO_CANONICAL,
    kinect2_markers_to_frame,
    kinect2_pose_array_to_frame,
)
from mhstp_ros.msg_adapters.marker_cdr import read_marker_array
from mhstp_ros.msg_adapters.nite_tf import DEFAULT_MAX_SKEW_S, NiteTfAssembler
from mhstp_ros.msg_adapters.pose_array import pose_array_to_frame
from mhstp_ros.msg_adapters.skeleton_cloud import CloudClasses, encode_skeleton_cloud
from mhstp_ros.ros.node_support import (
    SKELETONS_QOS,
    WARN,
    ParameterError,
    declare,
    declare_diagnostics,
    declare_skeleton_qos,
    run_nodes,
)
from mhstp_ros.ros.plausibility_monitor import PlausibilityMonitor

#: driver -> (input topic, message type ``pkg.msg.Name``).
DRIVERS: dict[str, tuple[str, str]] = {
    'azure': ('body_tracking_data', 'visualization_msgs.msg.MarkerArray'),
    'kinect2': ('body_tracking_data', 'visualization_msgs.msg.MarkerArray'),
    'kinect2_poses': ('body_poses', 'geometry_msgs.msg.PoseArray'),
    'nite': ('/tf', 'tf2_msgs.msg.TFMessage'),
    'canonical': ('body_tracking_data', 'visualization_msgs.msg.MarkerArray'),
    'pose_array': ('body_poses', 'geometry_msgs.msg.PoseArray'),
}
#: Drivers that take a ``joint_order`` and their default order.
JOINT_ORDERS: dict[str, tuple[str, ...]] = {
    'kinect2': KINECT2_JOINTS, 'kinect2_poses': KINECT2_JOINTS, 'pose_array': JOINTS,
}
_IDENTITY: dict[str, str | None] = {j: j for j in JOINTS}
#: Output topic.
OUTPUT_TOPIC = 'skeletons'
#: Depth of the ``/tf`` subscription (one transform per joint and message).
TF_DEPTH = 200


def message_type(driver: str) -> type:
    """The rclpy message class a driver publishes; ``ConfigError`` if it is not installed."""
    module, _, name = DRIVERS[driver][1].rpartition('.')
    try:
        return getattr(importlib.import_module(module), name)
    except ImportError:
        if driver == 'nite':
            raise ConfigError(
                'driver nite needs tf2_msgs, which is not installed (it is not on PyPI: '
                'source a ROS 2 installation); a bag with /tf is read without it through '
                'rosbags (mhstp_ros.msg_adapters.nite_tf)') from None
        raise ConfigError(f'driver {driver} needs {module}, which is not installed') from None


class SkeletonAdapterNode(Node):
    """Maps a Kinect driver's skeletons onto canonical skeletons on ``skeletons``."""

    NODE_NAME = 'skeleton_adapter'

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(self.NODE_NAME, **kwargs)
        self.driver = declare(self, 'driver', 'azure',
                              'Driver convention of the input: azure (Azure Kinect ROS driver '
                              'MarkerArray, 32 joints), kinect2 (Kinect v2 MarkerArray, 25 '
                              'joints), kinect2_poses (Kinect v2 PoseArray), nite '
                              '(openni_tracker TF frames <joint>_<user>, needs tf2_msgs), '
                              'canonical (what `mhstp convert` writes), pose_array (generic '
                              'PoseArray in joint_order).', choices=tuple(DRIVERS))
        axes = declare(self, 'axes', '',
                       'Axis convention replacing the frame table for every frame: a preset '
                       f'({" | ".join(AXES_PRESETS)}) or signed message axes of internal x, '
                       "y, z such as '+z-x-y'; empty = read it from header.frame_id.")
        units = declare(self, 'units', '', 'Unit of the positions (m | cm | mm); empty = '
                        "the frame table's (metres), or metres with axes.",
                        choices=('', *UNITS))
        prefix = declare(self, 'frame_prefix', '',
                         'Prefix removed from header.frame_id before the frame table lookup '
                         "(the Azure Kinect driver's tf_prefix).")
        order = declare(self, 'joint_order', [],
                        'Joint names in the message index order for kinect2, kinect2_poses '
                        "and pose_array ('' ignores a slot); empty = the driver's default "
                        '(Kinect v2 SDK order, or the canonical joints for pose_array).',
                        type=Parameter.Type.STRING_ARRAY)
        min_joints = declare(self, 'min_joints', DEFAULT_MIN_JOINTS,
                             'Fewest mapped canonical joints of a body that is kept.',
                             range=(1, N_JOINTS))
        max_bodies = declare(self, 'max_bodies', 16, 'Most bodies kept per message; '
                             'further bodies are rejected (too_many_bodies).',
                             range=(1, 1000))
        max_items = declare(self, 'max_items', 1024,
                            'Most markers / poses / transforms per message; a larger message '
                            'is rejected whole before decoding (too_many_items).',
                            range=(1, 1_000_000))
        swap = declare(self, 'nite_swap_left_right', True,
                       "nite: map the tracker's left_* frames onto the person's right side "
                       '(openni_tracker names joints as in a mirror).')
        child_prefix = declare(self, 'nite_child_prefix', '',
                               'nite: prefix of the child frames before <joint>_<user>.')
        skew = declare(self, 'nite_max_skew_s', DEFAULT_MAX_SKEW_S,
                       "nite: largest spread of the stamps of one user's joints in one "
                       'frame (s).', range=(0.0, 1.0))
        input_qos = declare_skeleton_qos(
            self, depth=TF_DEPTH if self.driver == 'nite' else SKELETONS_QOS.depth)
        self.diag = declare_diagnostics(self)
        self.diag.extra = self._diagnostic_values

        if order and self.driver not in JOINT_ORDERS:
            raise ParameterError('joint_order', list(order),
                                 f'an empty list for driver {self.driver} (joint_order applies '
                                 f'to {", ".join(JOINT_ORDERS)})')
        self.joint_order = tuple(order) or JOINT_ORDERS.get(self.driver, ())
        try:
            self.options = AdapterOptions(axes=axes or None, units=units or None,
                                          frame_prefix=prefix, max_bodies=max_bodies,
                                          max_items=max_items, min_joints=min_joints)
            self._adapt = self._adapter(swap, child_prefix, skew)
        except ConfigError as exc:
            raise ConfigError(f'skeleton_adapter parameters: {exc}') from None
        msg_cls = message_type(self.driver)
        topic = DRIVERS[self.driver][0]
        self.classes = CloudClasses.for_rclpy()
        self.plausibility = PlausibilityMonitor()
        self.n_frames = 0
        self.n_bodies = 0
        self.pub = self.diag.create_publisher(
            self.classes.classes['sensor_msgs/msg/PointCloud2'], OUTPUT_TOPIC, SKELETONS_QOS)
        # MarkerArrays arrive as bytes and are read by marker_cdr (a fraction of rclpy's
        # conversion time); anything it cannot walk is deserialised the ordinary way
        self.raw_markers = msg_cls.__name__ == 'MarkerArray'
        self._msg_cls = msg_cls
        self.n_fallback = 0
        self.sub = self.diag.create_subscription(
            msg_cls, topic, self.on_raw_markers if self.raw_markers else self.on_message,
            input_qos, raw=self.raw_markers)
        self.get_logger().info(
            f'driver {self.driver}: {self.sub.topic_name} -> {self.pub.topic_name} '
            f'(axes {axes or "from frame_id"}, min_joints {min_joints}, '
            f'max_bodies {max_bodies})')

    def _adapter(self, swap: bool, child_prefix: str, skew: float
                 ) -> Callable[[Any], list[AdaptedFrame]]:
        """The message -> frames function of the configured driver (checks joint_order)."""
        opts, order = self.options, self.joint_order
        if self.driver == 'azure':
            return lambda m: [azure_markers_to_frame(m, options=opts)]
        if self.driver == 'canonical':
            return lambda m: [canonical_markers_to_frame(m, options=opts)]
        if order:
            names = KINECT2_TO_CANONICAL if self.driver != 'pose_array' else _IDENTITY
            joint_map(order, names, 'joint_order')  # ConfigError naming a bad name
        if self.driver == 'kinect2':
            return lambda m: [kinect2_markers_to_frame(m, joint_order=order, options=opts)]
        if self.driver == 'kinect2_poses':
            return lambda m: [kinect2_pose_array_to_frame(m, joint_order=order, options=opts)]
        if self.driver == 'pose_array':
            return lambda m: [pose_array_to_frame(m, joint_order=order, options=opts)]
        self.assembler = NiteTfAssembler(swap_left_right=swap, child_prefix=child_prefix,
                                         max_skew_s=skew, options=opts)
        return self.assembler.add

    # -- callbacks ---------------------------------------------------------------------
    def on_raw_markers(self, raw: bytes) -> None:
        """A serialised MarkerArray: read by :mod:`~mhstp_ros.msg_adapters.marker_cdr`."""
        self.diag.received()
        with self.diag.timed():
            try:
                msg = read_marker_array(raw, limit=self.options.max_items + 1)
                if msg is None:             # not a layout marker_cdr walks: rclpy's way
                    self.n_fallback += 1
                    msg = deserialize_message(raw, self._msg_cls)
            except Exception as exc:  # noqa: BLE001 - rcl's errors have no public type
                self.diag.reject('malformed_message', f'{type(exc).__name__}: {exc}')
                return
            self._adapt_and_emit(msg)

    def on_message(self, msg: Any) -> None:
        """Map one driver message and publish its bodies; refusals are counted, not fatal."""
        self.diag.received()
        with self.diag.timed():
            self._adapt_and_emit(msg)

    def _adapt_and_emit(self, msg: Any) -> None:
        try:
            frames = self._adapt(msg)
        except (DataError, ValueError, TypeError, AttributeError) as exc:
            self.diag.reject('malformed_message', f'{type(exc).__name__}: {exc}')
            return
        for frame in frames:
            self._emit(frame)

    def _emit(self, frame: AdaptedFrame) -> None:
        for r in frame.rejections:
            self.diag.reject(r.reason, r.detail, error=r.reason == UNKNOWN_FRAME)
        if not frame.bodies or frame.stamp_ns is None:
            return
        try:
            out = encode_skeleton_cloud(frame.stamp_ns, frame.bodies, self.classes)
        except DataError as exc:  # a stamp or body id the cloud cannot hold
            self.diag.reject('unencodable', str(exc))
            return
        self.pub.publish(out)
        self.diag.published()
        self.n_frames += 1
        self.n_bodies = len(frame.bodies)
        now = time.monotonic()
        for body, positions in frame.bodies.items():
            self.plausibility.add(body, frame.stamp_s, positions, now)
        for body, verdict in self.plausibility.implausible().items():
            self.diag.condition(f'plausibility {body}', WARN,
                                f'body {body} implausible ({verdict.cause}): {verdict.detail}')
            self.get_logger().warn(f'body {body} does not look human, likely {verdict.cause}: '
                                   f'{verdict.detail}', throttle_duration_sec=5.0)

    def _diagnostic_values(self) -> dict[str, Any]:
        return {'driver': self.driver, 'input_topic': self.sub.topic_name,
                'bodies_last_frame': self.n_bodies, 'frames_published': self.n_frames,
                'messages_deserialised_by_rclpy': self.n_fallback}

    def shutdown(self) -> None:
        """Publish the NiTE frames still being assembled (end of stream)."""
        assembler = getattr(self, 'assembler', None)
        if assembler is not None:
            for frame in assembler.flush():
                self._emit(frame)


def main(args: list[str] | None = None) -> None:
    """Entry point of the ``skeleton_adapter`` executable."""
    run_nodes([SkeletonAdapterNode], args, 'skeleton_adapter')


if __name__ == '__main__':
    main()
