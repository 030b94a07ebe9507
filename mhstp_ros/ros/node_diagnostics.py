"""``/diagnostics`` of one node: one status named by the node's fully qualified name.

The node records what happens (:meth:`NodeDiagnostics.received`, ``published``,
``processed``/``timed``, ``reject``, ``dropped``, ``condition``); a steady-clock timer
publishes one :class:`diagnostic_msgs.msg.DiagnosticStatus` per period (see
:mod:`mhstp_ros.ros.period_stats` for the levels). Subscriptions and publishers created
through :meth:`NodeDiagnostics.create_subscription` / ``create_publisher`` report an
incompatible-QoS peer as ERROR until that peer is gone, and lost messages (where the RMW
reports them) as dropped frames. The status values ``subscribers TOPIC`` (each such
publisher) and ``publishers TOPIC`` (each such subscription) count the peers matched to it
now: DDS has paired them, so what is published reaches them (a peer another node merely
sees on the graph may not be paired yet, and a volatile topic drops what is sent before).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import replace
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.event_handler import (
    PublisherEventCallbacks,
    SubscriptionEventCallbacks,
    UnsupportedEventTypeError,
)
from rclpy.node import Node
from rclpy.qos import QoSCompatibility, QoSProfile, qos_check_compatible, qos_policy_name_from_kind

from mhstp_ros.ros.period_stats import ERROR, OK, WARN, PeriodReport, PeriodStats
from mhstp_ros.ros.timers import steady_timer

__all__ = ['ERROR', 'OK', 'WARN', 'NodeDiagnostics']

#: Shortest interval between two log lines of one rejection reason (s).
LOG_THROTTLE_S = 5.0


class NodeDiagnostics:
    """Per-period health of one node on ``/diagnostics``.

    Args:
        node: the node whose status this is.
        period_s: publishing period (s, steady clock: also with a paused bag / sim time).
        no_input_warn_s: WARN when no input arrived for this long (s); 0 disables it.
        extra: called each period for additional key/values (e.g. tracked bodies).
    """

    def __init__(self, node: Node, *, period_s: float, no_input_warn_s: float,
                 extra: Callable[[], dict[str, Any]] | None = None) -> None:
        self.node = node
        self.stats = PeriodStats(time.monotonic(), no_input_warn_s)
        self.extra = extra
        self.last_report: PeriodReport | None = None
        #: (topic, 'subscription' | 'publisher') -> (our entity, QoS policy name)
        self._incompatible: dict[tuple[str, str], tuple[Any, str]] = {}
        #: rejection reason -> monotonic time it was last logged
        self._logged: dict[str, float] = {}
        #: publishers and subscriptions whose matched peers the status reports
        self._publishers: list[Any] = []
        self._subscriptions: list[Any] = []
        self._pub = node.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self._timer = steady_timer(node, period_s, self.publish)

    # -- recording ---------------------------------------------------------------------
    def received(self, n: int = 1) -> None:
        """``n`` input messages arrived (now)."""
        self.stats.received(time.monotonic(), n)

    def published(self, n: int = 1) -> None:
        """``n`` output messages were published."""
        self.stats.published(n)

    def processed(self, seconds: float) -> None:
        """One input took ``seconds`` to process."""
        self.stats.processed(seconds)

    @contextmanager
    def timed(self) -> Iterator[None]:
        """Record the processing time of the ``with`` block."""
        started = time.perf_counter()
        try:
            yield
        finally:
            self.stats.processed(time.perf_counter() - started)

    def reject(self, reason: str, detail: str = '', *, error: bool = False) -> None:
        """Count one rejected input under a short ``reason`` and log ``detail`` (throttled).

        ``error=True`` makes the period ERROR (e.g. a message from an unknown frame) and logs
        at error level. Each reason is logged at most once per :data:`LOG_THROTTLE_S`.
        """
        self.stats.reject(reason, error=error)
        now = time.monotonic()
        if now - self._logged.get(reason, -math.inf) < LOG_THROTTLE_S:
            return  # logged recently for this reason; still counted
        self._logged[reason] = now
        text = f'{reason}: {detail}' if detail else reason
        log = self.node.get_logger()
        if error:
            log.error(text)
        else:
            log.warn(text)

    def dropped(self, n: int) -> None:
        """``n`` input frames were lost before processing."""
        self.stats.dropped(n)

    def condition(self, key: str, level: int, message: str) -> None:
        """A condition that holds for the current period (WARN / ERROR, cleared after)."""
        self.stats.condition(key, level, message)

    # -- entities with QoS event reporting ---------------------------------------------
    def create_subscription(self, msg_type: Any, topic: str, callback: Callable, qos: QoSProfile,
                            **kwargs: Any) -> Any:
        """``node.create_subscription`` with incompatible-QoS and message-lost reporting."""
        holder: list[Any] = []

        def on_incompatible(event: Any) -> None:
            self._on_incompatible(holder[0], 'subscription', event)

        def on_lost(event: Any) -> None:
            self.dropped(int(event.total_count_change))

        try:
            events = SubscriptionEventCallbacks(incompatible_qos=on_incompatible,
                                                message_lost=on_lost)
            sub = self.node.create_subscription(msg_type, topic, callback, qos,
                                                event_callbacks=events, **kwargs)
        except UnsupportedEventTypeError:  # an RMW without message-lost events
            events = SubscriptionEventCallbacks(incompatible_qos=on_incompatible)
            sub = self.node.create_subscription(msg_type, topic, callback, qos,
                                                event_callbacks=events, **kwargs)
        holder.append(sub)
        self._subscriptions.append(sub)
        return sub

    def create_publisher(self, msg_type: Any, topic: str, qos: QoSProfile, **kwargs: Any) -> Any:
        """``node.create_publisher`` with incompatible-QoS reporting."""
        holder: list[Any] = []

        def on_incompatible(event: Any) -> None:
            self._on_incompatible(holder[0], 'publisher', event)

        pub = self.node.create_publisher(
            msg_type, topic, qos,
            event_callbacks=PublisherEventCallbacks(incompatible_qos=on_incompatible), **kwargs)
        holder.append(pub)
        self._publishers.append(pub)
        return pub

    def _on_incompatible(self, entity: Any, role: str, event: Any) -> None:
        policy = qos_policy_name_from_kind(event.last_policy_kind)
        self._incompatible[(entity.topic_name, role)] = (entity, policy)
        peer = 'publisher' if role == 'subscription' else 'subscriber'
        self.node.get_logger().error(
            f'a {peer} on {entity.topic_name} has an incompatible QoS ({policy}); no messages '
            f'pass between us (for driver input see the skeleton_qos parameter)')

    def _qos_conditions(self) -> dict[str, tuple[int, str]]:
        """Incompatible peers still on the graph (the condition clears when they leave)."""
        out = {}
        for (topic, role), (entity, policy) in list(self._incompatible.items()):
            if self._still_incompatible(entity, role):
                peer = 'publisher' if role == 'subscription' else 'subscriber'
                out[f'qos {topic}'] = (ERROR, f'incompatible QoS with a {peer} on {topic} '
                                              f'({policy})')
            else:
                del self._incompatible[(topic, role)]
        return out

    def _still_incompatible(self, entity: Any, role: str) -> bool:
        ours = entity.qos_profile
        try:
            if role == 'subscription':
                peers = self.node.get_publishers_info_by_topic(entity.topic_name)
                pairs = [(p.qos_profile, ours) for p in peers]
            else:
                peers = self.node.get_subscriptions_info_by_topic(entity.topic_name)
                pairs = [(ours, p.qos_profile) for p in peers]
        except Exception:  # noqa: BLE001 - graph query during shutdown; keep the report
            return True
        return any(qos_check_compatible(pub, sub)[0] == QoSCompatibility.ERROR
                   for pub, sub in pairs)

    # -- publishing --------------------------------------------------------------------
    def publish(self) -> PeriodReport:
        """Close the period and publish its status (the timer calls this); the status' report."""
        report = self.stats.close(time.monotonic(), self._qos_conditions())
        values = dict(report.values)
        values.update(self._matched())
        if self.extra is not None:
            values.update({k: str(v) for k, v in self.extra().items()})
        status = DiagnosticStatus(
            level=bytes([report.level]), name=self.node.get_fully_qualified_name(),
            message=report.message, hardware_id='mhstp',
            values=[KeyValue(key=k, value=v) for k, v in values.items()])
        diag = DiagnosticArray(status=[status])
        diag.header.stamp = self.node.get_clock().now().to_msg()
        self._pub.publish(diag)
        self.last_report = report = replace(report, values=values)   # what was published
        return report

    def _matched(self) -> dict[str, str]:
        out = {}
        try:
            for sub in self._subscriptions:
                out[f'publishers {sub.topic_name}'] = str(sub.get_publisher_count())
            for pub in self._publishers:
                out[f'subscribers {pub.topic_name}'] = str(pub.get_subscription_count())
        except Exception:  # noqa: BLE001 - an entity destroyed during shutdown
            pass
        return out

    def destroy(self) -> None:
        """Stop the timer (the node destroys the publisher with itself)."""
        self._timer.cancel()
        self.node.destroy_timer(self._timer)


#: Level names, e.g. for logs.
LEVEL_NAMES = {OK: 'OK', WARN: 'WARN', ERROR: 'ERROR'}
