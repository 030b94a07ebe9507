"""ROS 2 node ``scene_visualizer``: what the robot sees, for RViz.

Subscribes ``skeletons`` (canonical ``PointCloud2``), ``actions`` and ``alerts``
(``std_msgs/String`` JSON) and publishes ``scene_markers`` (``visualization_msgs/MarkerArray``,
:mod:`mhstp_ros.msg_adapters.scene_markers`): every tracked body's bones in its colour and its
last decision as text above the head, red when it raised an alert. A decision stays shown for
``label_hold_s``; frames are drawn at most ``max_rate_hz`` times a second. The node is
optional (``mhstp bringup --visualize``) and reads nothing the other stages need.

Bad input (a malformed cloud or JSON) is rejected, counted by reason on ``/diagnostics``, and
the node keeps serving.
"""

from __future__ import annotations

import importlib
import json
import math
import time
from typing import Any

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

from mhstp_ros.msg_adapters.adapted_frame import AdapterOptions
from mhstp_ros.msg_adapters.scene_markers import SCENE_TYPES, BodyLabel, scene_markers
from mhstp_ros.msg_adapters.short_mhstp import CloudClasses
from mhstp_ros.ros.node_support import (
    ACTIONS_QOS,
    ALERTS_QOS,
    SKELETONS_QOS,
    declare,
    declare_diagnostics,
    decode_skeletons,
    run_nodes,
)

OUTPUT_TOPIC = 'scene_markers'
#: RViz's default subscription: reliable, a few frames deep.
MARKERS_QOS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE,
                         history=HistoryPolicy.KEEP_LAST, depth=5)


def _classes() -> dict[str, type]:
    out = {}
    for name in SCENE_TYPES:
        pkg, _, cls = name.split('/')
        out[name] = getattr(importlib.import_module(f'{pkg}.msg'), cls)
    return out


def parse_decision(text: str) -> tuple[int, BodyLabel] | str:
    """``(body, label)`` of an ``actions`` / ``alerts`` JSON message, else why it is refused."""
    try:
        data = json.loads(text, parse_constant=lambda c: math.nan)
    except (json.JSONDecodeError, RecursionError) as exc:
        return f'malformed_json: {exc}'
    if not isinstance(data, dict):
        return f'not_an_object: a JSON {type(data).__name__}'
    body, label = data.get('body'), data.get('label')
    if isinstance(body, bool) or not isinstance(body, int) or body < 0:
        return f'bad_body: "body" {body!r} is not a body id'
    if not isinstance(label, str) or not label:
        return f'missing_label: no string "label" in {text[:80]!r}'
    confidence = data.get('confidence')
    text_out = label if not isinstance(confidence, (int, float)) or isinstance(
        confidence, bool) or not math.isfinite(confidence) else f'{label} {confidence:.2f}'
    return body, BodyLabel(text_out, danger=bool(data.get('danger', False)))


class SceneVisualizerNode(Node):
    """Skeleton lines and decision labels for RViz on ``scene_markers``."""

    NODE_NAME = 'scene_visualizer'

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(self.NODE_NAME, **kwargs)
        self.label_hold_s = declare(self, 'label_hold_s', 10.0,
                                    'How long a decision stays shown above its body (s).',
                                    range=(0.1, 3600.0))
        rate = declare(self, 'max_rate_hz', 15.0,
                       'Most marker arrays published per second (frames in between are '
                       'skipped).', range=(0.1, 120.0))
        self.min_period_s = 1.0 / rate
        self.diag = declare_diagnostics(self)
        self.options = AdapterOptions()
        self.classes = _classes()
        cloud = CloudClasses.for_rclpy().classes['sensor_msgs/msg/PointCloud2']
        #: body -> (label, monotonic time it was decided)
        self.labels: dict[int, tuple[BodyLabel, float]] = {}
        self.last_publish = -math.inf
        self.n_published = 0
        self.pub = self.diag.create_publisher(
            self.classes['visualization_msgs/msg/MarkerArray'], OUTPUT_TOPIC, MARKERS_QOS)
        self.sub = self.diag.create_subscription(cloud, 'skeletons', self.on_skeletons,
                                                 SKELETONS_QOS)
        self.actions_sub = self.diag.create_subscription(
            String, 'actions', lambda m: self.on_decision(m, alert=False), ACTIONS_QOS)
        self.alerts_sub = self.diag.create_subscription(
            String, 'alerts', lambda m: self.on_decision(m, alert=True), ALERTS_QOS)
        self.diag.extra = lambda: {'marker_arrays_total': self.n_published,
                                   'labels_shown': len(self.labels)}

    def on_decision(self, msg: String, *, alert: bool) -> None:
        """Remember the decision (an alert always shows as a danger)."""
        self.diag.received()
        parsed = parse_decision(msg.data)
        if isinstance(parsed, str):
            reason, _, detail = parsed.partition(': ')
            self.diag.reject(reason, detail)
            return
        body, label = parsed
        if alert:
            label = BodyLabel(label.text, danger=True)
        elif body in self.labels and self.labels[body][0].danger \
                and self.labels[body][0].text == label.text:
            return    # the alert of this decision already arrived: keep it red
        self.labels[body] = (label, time.monotonic())

    def on_skeletons(self, msg: Any) -> None:
        """Publish one marker array for the frame (rate-limited; every message is checked)."""
        self.diag.received()
        with self.diag.timed():
            frame = decode_skeletons(self.diag, msg, self.options)
            if frame is None:
                return
            now = time.monotonic()
            if frame.stamp_ns is None or now - self.last_publish < self.min_period_s:
                return
            self.labels = {b: v for b, v in self.labels.items()
                           if now - v[1] <= self.label_hold_s}
            shown = {b: v[0] for b, v in self.labels.items()}
            self.pub.publish(scene_markers(frame.stamp_ns, msg.header.frame_id, frame.bodies,
                                           shown, self.classes))
            self.last_publish = now
            self.n_published += 1
            self.diag.published()


def main(args: list[str] | None = None) -> None:
    """Entry point of the ``scene_visualizer`` executable."""
    run_nodes([SceneVisualizerNode], args, 'scene_visualizer')


if __name__ == '__main__':
    main()
