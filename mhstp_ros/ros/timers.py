"""Timers on the steady clock, so they fire without input and whatever the ROS time does.

A node's default clock follows ``/clock`` under ``use_sim_time``: with a paused or ended
bag its timers stop, and a stale body would never be forgotten (its pending action never
published). Housekeeping timers (stale bodies, diagnostics) therefore run on
``ClockType.STEADY_TIME``.
"""

from __future__ import annotations

from collections.abc import Callable

from rclpy.callback_groups import CallbackGroup
from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.node import Node
from rclpy.timer import Timer


def steady_clock() -> Clock:
    """A clock on the host's monotonic time (unaffected by ``use_sim_time``)."""
    return Clock(clock_type=ClockType.STEADY_TIME)


def steady_timer(node: Node, period_s: float, callback: Callable[[], object],
                 callback_group: CallbackGroup | None = None) -> Timer:
    """``node.create_timer`` on the steady clock (period in seconds)."""
    return node.create_timer(period_s, callback, callback_group=callback_group,
                             clock=steady_clock())
