"""The fall rule inside ``danger_alert``: canonical skeletons in, fall actions out.

:class:`FallWatch` subscribes the node to ``skeletons`` (the adapter's canonical
``PointCloud2``), feeds every valid body of each frame to the pure
:class:`~mhstp_ros.online.falls.FallDetector`, forgets a body not received for
``body_timeout_s`` (steady clock, so a paused bag or a dead driver still ends it: a body
lost while falling is a ``lost`` fall) and hands every fall to the node as an action dict,
which raises it like any danger action (label :data:`FALL_LABEL`, ``stage`` 0: the rule, not
a classifier). Falls need no trained class and no ``danger_labels`` entry.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from rclpy.node import Node

from mhstp_ros.msg_adapters.adapted_frame import AdapterOptions
from mhstp_ros.msg_adapters.short_mhstp import CloudClasses
from mhstp_ros.online.falls import FallDetector, FallEvent
from mhstp_ros.ros.node_diagnostics import NodeDiagnostics
from mhstp_ros.ros.node_support import SKELETONS_QOS, decode_skeletons, steady_timer

__all__ = ['FALL_LABEL', 'FALL_STAGE', 'FallWatch', 'fall_action']

#: The label of a fall alert.
FALL_LABEL = 'fall'
#: ``stage`` of a fall alert: the kinematic rule (the classifier's stages are 1 and 2).
FALL_STAGE = 0


def fall_action(event: FallEvent) -> dict[str, Any]:
    """The action dict of one fall, as ``actions`` messages carry decisions."""
    return {'schema': 1, 'body': int(event.body), 'label': FALL_LABEL, 'confidence': 1.0,
            'stage': FALL_STAGE, 't_start': float(event.t_start),
            't_end': float(event.t_impact), 't_decided': float(event.t_detected),
            'reason': f'fall_rule:{event.kind}', 'danger': True}


class FallWatch:
    """Skeleton subscription, body timeouts and the fall detector of one node.

    Args:
        node: the node that owns the subscription and timer.
        diag: its diagnostics (inputs and rejections are counted there).
        on_fall: called with :func:`fall_action` of every fall.
        body_timeout_s: forget a body not received for this long (s, steady clock).
    """

    def __init__(self, node: Node, diag: NodeDiagnostics,
                 on_fall: Callable[[dict[str, Any]], None], body_timeout_s: float) -> None:
        self.node = node
        self.diag = diag
        self.on_fall = on_fall
        self.body_timeout_s = float(body_timeout_s)
        self.detector = FallDetector()
        self.options = AdapterOptions()
        self.received_at: dict[int, float] = {}
        self.n_falls = 0
        cloud = CloudClasses.for_rclpy().classes['sensor_msgs/msg/PointCloud2']
        self.sub = diag.create_subscription(cloud, 'skeletons', self.on_skeletons,
                                            SKELETONS_QOS)
        self.timer = steady_timer(node, min(0.25, self.body_timeout_s / 4), self.on_timer)

    def on_skeletons(self, msg: Any) -> None:
        """Feed one frame's valid bodies; raise the falls they complete."""
        self.diag.received()
        with self.diag.timed():
            frame = decode_skeletons(self.diag, msg, self.options)
            if frame is None:
                return
            if frame.stamp_ns is None or not frame.bodies:
                return
            now = time.monotonic()
            for body in frame.bodies:
                self.received_at[body] = now
            try:
                events = self.detector.push_frame(frame.stamp_s, frame.bodies)
            except Exception as exc:  # noqa: BLE001 - a rule bug must not stop the alerts
                self.diag.reject('internal_error', f'fall rule: {type(exc).__name__}: {exc}')
                return
            self._raise(events)

    def on_timer(self) -> None:
        """Forget the bodies not received for ``body_timeout_s``; a fall if one was falling."""
        now = time.monotonic()
        for body in [b for b, t in self.received_at.items()
                     if now - t >= self.body_timeout_s]:
            del self.received_at[body]
            self._raise(self.detector.forget(body))

    def _raise(self, events: list[FallEvent]) -> None:
        for e in events:
            self.n_falls += 1
            self.node.get_logger().warn(
                f'fall of body {e.body} ({e.kind}) at t={e.t_impact:.2f} s, detected at '
                f't={e.t_detected:.2f} s')
            self.on_fall(fall_action(e))
