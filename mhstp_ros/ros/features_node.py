"""ROS 2 node ``mhstp_features``: canonical skeletons in, short MH-STP windows out.

Subscribes ``skeletons`` (one ``sensor_msgs/PointCloud2`` of canonical joints per frame, what
``skeleton_adapter`` publishes), validates each body on its own
(:func:`~mhstp_ros.msg_adapters.skeleton_cloud.decode_skeleton_cloud`: a bad body is dropped
and counted, the other bodies of the message kept), feeds the pure
:class:`~mhstp_ros.online.feeds.WindowFeed` and publishes each window and body event on
``short_mhstp`` (``sensor_msgs/PointCloud2``, :mod:`mhstp_ros.msg_adapters.short_mhstp`). A
body not received for ``body_timeout_s`` on the receive clock (a steady timer, so it fires
with a paused bag too) is forgotten: a ``forget`` event tells the downstream stages to decide
its pending run. At shutdown every body gets a ``flush`` event.
"""

from __future__ import annotations

import time
from typing import Any

from rclpy.node import Node

from mhstp_ros.errors import DataError
from mhstp_ros.msg_adapters.adapted_frame import DEFAULT_MIN_JOINTS, AdapterOptions
from mhstp_ros.msg_adapters.short_mhstp import CloudClasses, encode_window_message
from mhstp_ros.online.feeds import WindowFeed
from mhstp_ros.ros.node_support import (
    MHSTP_QOS,
    SKELETONS_QOS,
    declare,
    declare_diagnostics,
    decode_skeletons,
    run_nodes,
    steady_timer,
)
from mhstp_ros.ros.stage_params import declare_model, wait_acked

#: Topics (relative, so ``-r __ns:=/robot1`` moves them).
INPUT_TOPIC = 'skeletons'
OUTPUT_TOPIC = 'short_mhstp'


class FeaturesNode(Node):
    """Short MH-STP windows per body from canonical skeletons, on ``short_mhstp``."""

    NODE_NAME = 'mhstp_features'

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(self.NODE_NAME, **kwargs)
        self.body_timeout_s = declare(
            self, 'body_timeout_s', 2.0,
            'Forget a body not received for this long (s, receive clock); the downstream '
            'stages decide its pending action.', range=(0.1, 60.0))
        min_joints = declare(self, 'min_joints', DEFAULT_MIN_JOINTS,
                             'Fewest canonical joints of a body that is tracked.',
                             range=(1, 20))
        max_bodies = declare(self, 'max_bodies', 16,
                             'Most bodies per message; further bodies are rejected.',
                             range=(1, 1000))
        max_items = declare(self, 'max_items', 1024,
                            'Most joint points per message; a larger message is rejected whole.',
                            range=(1, 1_000_000))
        self.diag = declare_diagnostics(self)
        self.diag.extra = self._diagnostic_values
        recognizer = declare_model(self)
        self.options = AdapterOptions(min_joints=min_joints, max_bodies=max_bodies,
                                      max_items=max_items)
        self.feed = WindowFeed(recognizer)
        self.classes = CloudClasses.for_rclpy()
        #: body id -> monotonic time its last frame was received
        self.received_at: dict[int, float] = {}
        self.n_windows = 0
        self.n_events = 0
        self.pub = self.diag.create_publisher(
            self.classes.classes['sensor_msgs/msg/PointCloud2'], OUTPUT_TOPIC, MHSTP_QOS)
        self.sub = self.diag.create_subscription(
            self.classes.classes['sensor_msgs/msg/PointCloud2'], INPUT_TOPIC, self.on_skeletons,
            SKELETONS_QOS)
        self.stale_timer = steady_timer(self, min(0.25, self.body_timeout_s / 4),
                                        self.on_stale_timer)
        self.get_logger().info(
            f'{self.sub.topic_name} -> {self.pub.topic_name}: windows of '
            f'{recognizer.config.windows.frames} frames, body timeout {self.body_timeout_s} s')

    # -- callbacks ---------------------------------------------------------------------
    def on_skeletons(self, msg: Any) -> None:
        """Feed every valid body of one message; publish the windows and events."""
        self.diag.received()
        with self.diag.timed():
            frame = decode_skeletons(self.diag, msg, self.options)
            if frame is None:
                return
            now = time.monotonic()
            for body, positions in frame.bodies.items():
                try:
                    messages = self.feed.push(body, frame.stamp_s, positions)
                except DataError as exc:       # counted by the core's reason too
                    self.diag.reject(str(exc).split(':')[0], f'body {body}: {exc}')
                    continue
                except Exception as exc:  # noqa: BLE001 - a core bug must not stop the node
                    self.diag.reject('internal_error', f'body {body}: {type(exc).__name__}: '
                                                       f'{exc}')
                    continue
                self.received_at[body] = now
                self._publish(messages)

    def on_stale_timer(self) -> None:
        """Forget the bodies not received for ``body_timeout_s`` (receive clock)."""
        now = time.monotonic()
        for body, seen in list(self.received_at.items()):
            if now - seen > self.body_timeout_s:
                del self.received_at[body]
                self._publish(self.feed.forget(body))

    def shutdown(self) -> None:
        """End of stream: a flush event per body at its last frame (pending runs decided)."""
        self._publish(self.feed.flush())
        self.received_at.clear()
        wait_acked(self, self.pub)

    # -- helpers -----------------------------------------------------------------------
    def _publish(self, messages: list) -> None:
        for m in messages:
            try:
                out = encode_window_message(m, self.classes)
            except DataError as exc:
                self.diag.reject('unencodable', f'body {m.body}: {exc}')
                continue
            self.pub.publish(out)
            self.diag.published()
            if m.window is None:
                self.n_events += 1
            else:
                self.n_windows += 1

    def _diagnostic_values(self) -> dict[str, Any]:
        return {'bodies': len(self.received_at), 'windows': self.n_windows,
                'events': self.n_events,
                **{f'frames rejected: {k}': v for k, v in sorted(self.feed.rejected.items())}}


def main(args: list[str] | None = None) -> None:
    """Entry point of the ``mhstp_features`` executable."""
    run_nodes([FeaturesNode], args, 'mhstp_features')


if __name__ == '__main__':
    main()
