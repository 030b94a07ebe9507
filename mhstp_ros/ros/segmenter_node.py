"""ROS 2 node ``segmenter``: short MH-STP windows in, neutral-labelled windows and run events out.

Subscribes ``short_mhstp``, runs the neutral-pose SVM on every window and republishes the
message unchanged but for the header point's neutral verdict on ``labelled_mhstp``; body
events (gap, forget, flush) pass through as they are. The pure
:class:`~mhstp_ros.online.feeds.SegmentFeed` tracks each body's runs, and every run start
and end goes out on ``segments`` (``std_msgs/String`` JSON, schema 1) for observers. A
message that does not fit the model's grids is refused, counted and not passed on.
"""

from __future__ import annotations

from typing import Any

from rclpy.node import Node
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import String

from mhstp_ros.core.stage_messages import WINDOW
from mhstp_ros.errors import DataError, MhstpError
from mhstp_ros.msg_adapters.short_mhstp import (
    decode_window_message,
    encode_segment_event,
    set_neutral,
)
from mhstp_ros.online.feeds import SegmentFeed
from mhstp_ros.ros.node_support import EVENTS_QOS, MHSTP_QOS, declare_diagnostics, run_nodes
from mhstp_ros.ros.stage_params import (
    declare_model,
    declare_segmentation,
    grid_shapes,
    wait_acked,
)

INPUT_TOPIC = 'short_mhstp'
OUTPUT_TOPIC = 'labelled_mhstp'
SEGMENTS_TOPIC = 'segments'


class SegmenterNode(Node):
    """Neutral-pose segmentation: labels each window, reports run starts and ends."""

    NODE_NAME = 'segmenter'

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(self.NODE_NAME, **kwargs)
        overrides = declare_segmentation(self)
        self.diag = declare_diagnostics(self)
        self.diag.extra = self._diagnostic_values
        recognizer = declare_model(self)
        self.shapes = grid_shapes(recognizer)
        self.segments = SegmentFeed(recognizer, **overrides)
        self.n_neutral = 0
        self.n_starts = 0
        self.n_ends = 0
        self.pub = self.diag.create_publisher(PointCloud2, OUTPUT_TOPIC, MHSTP_QOS)
        self.events_pub = self.diag.create_publisher(String, SEGMENTS_TOPIC, EVENTS_QOS)
        self.sub = self.diag.create_subscription(PointCloud2, INPUT_TOPIC, self.on_window,
                                                 MHSTP_QOS)
        t = self.segments.tracker
        self.get_logger().info(
            f'{self.sub.topic_name} -> {self.pub.topic_name}, {self.events_pub.topic_name}: '
            f'confirm_windows {t.confirm_windows}, min_run_windows {t.min_run_windows}, '
            f'max_run_windows {t.max_run_windows}')

    def on_window(self, msg: PointCloud2) -> None:
        """Label one window (or pass an event on) and publish the run events it caused."""
        self.diag.received()
        with self.diag.timed():
            try:
                m = decode_window_message(msg, self.shapes)
            except DataError as exc:
                self.diag.reject('bad_short_mhstp', str(exc))
                return
            vec = neutral = None
            if m.kind == WINDOW:
                vec, neutral = self.segments.classify(m.window)
                self.n_neutral += neutral
                msg = set_neutral(msg, neutral)
            try:
                _, events = self.segments.feed(m, neutral, vec=vec)
            except MhstpError as exc:  # e.g. a window without the frames the model needs
                self.diag.reject('bad_window', str(exc))
                return
            self.pub.publish(msg)
            self.diag.published()
            for ev in events:
                self.events_pub.publish(String(data=encode_segment_event(ev)))
                if ev.event == 'start':
                    self.n_starts += 1
                else:
                    self.n_ends += 1

    def shutdown(self) -> None:
        """Nothing is held back (each message is passed on as it arrives): wait for acks."""
        wait_acked(self, self.pub)
        wait_acked(self, self.events_pub)

    def _diagnostic_values(self) -> dict[str, Any]:
        return {'bodies': len(self.segments.tracker.bodies), 'windows': self.segments.n_windows,
                'windows_missing': self.segments.n_missing_windows,
                'neutral_windows': self.n_neutral, 'run_starts': self.n_starts,
                'run_ends': self.n_ends}


def main(args: list[str] | None = None) -> None:
    """Entry point of the ``segmenter`` executable."""
    run_nodes([SegmenterNode], args, 'segmenter')


if __name__ == '__main__':
    main()
