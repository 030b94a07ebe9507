"""What every mhstp node shares, in one import.

- parameters: :func:`declare` (description, range / choices, read-only) and
  :class:`ParameterError` (:mod:`mhstp_ros.ros.parameters`);
- the executable's ``main``: :func:`run_nodes` (:mod:`mhstp_ros.ros.run`);
- timers that fire with a paused bag or ``use_sim_time``: :func:`steady_timer`
  (:mod:`mhstp_ros.ros.timers`);
- ``/diagnostics`` per node: :class:`NodeDiagnostics` (:mod:`mhstp_ros.ros.node_diagnostics`);
- QoS of every topic and the ``skeleton_qos`` parameter (:mod:`mhstp_ros.ros.qos`).

Parameters every stage node declares the same way: :func:`declare_diagnostics`.
"""

from __future__ import annotations

from typing import Any

from rclpy.node import Node
from rclpy.qos import QoSProfile

from mhstp_ros.errors import DataError
from mhstp_ros.msg_adapters.adapted_frame import AdaptedFrame, AdapterOptions
from mhstp_ros.msg_adapters.skeleton_cloud import decode_skeleton_cloud
from mhstp_ros.ros.node_diagnostics import ERROR, OK, WARN, NodeDiagnostics
from mhstp_ros.ros.parameters import ParameterError, ParamSpec, declare, format_value, given
from mhstp_ros.ros.qos import (
    ACKS_QOS,
    ACTIONS_QOS,
    ALERTS_QOS,
    EVENTS_QOS,
    MHSTP_QOS,
    OPEN_ALERTS_QOS,
    SKELETON_QOS_CHOICES,
    SKELETONS_QOS,
    skeleton_qos,
)
from mhstp_ros.ros.run import request_stop, run_nodes, spin_for
from mhstp_ros.ros.timers import steady_clock, steady_timer

__all__ = [
    'ACKS_QOS', 'ACTIONS_QOS', 'ALERTS_QOS', 'ERROR', 'EVENTS_QOS', 'MHSTP_QOS', 'OK',
    'OPEN_ALERTS_QOS', 'SKELETONS_QOS',
    'SKELETON_QOS_CHOICES', 'WARN', 'NodeDiagnostics', 'ParamSpec', 'ParameterError',
    'declare', 'declare_diagnostics', 'declare_skeleton_qos', 'decode_skeletons',
    'format_value', 'given',
    'request_stop',
    'run_nodes', 'skeleton_qos', 'spin_for', 'steady_clock', 'steady_timer',
]


def declare_diagnostics(node: Node, *, no_input_warn_s: float = 5.0) -> NodeDiagnostics:
    """Declare ``diagnostics_period_s`` and ``no_input_warn_s`` and start the diagnostics.

    Args:
        node: the node.
        no_input_warn_s: default of the parameter (s); a node whose input is naturally
            sparse (actions, alerts) uses a larger one or 0 (off).
    """
    period = declare(node, 'diagnostics_period_s', 1.0,
                     "Period of this node's /diagnostics status (s, steady clock); rates, "
                     'processing-time percentiles and rejections cover one period.',
                     range=(0.1, 60.0))
    silent = declare(node, 'no_input_warn_s', float(no_input_warn_s),
                     'Diagnostics WARN when no input message arrived for this long (s); '
                     '0 disables the warning.', range=(0.0, 3600.0))
    return NodeDiagnostics(node, period_s=period, no_input_warn_s=silent)


def declare_skeleton_qos(node: Node, depth: int = 600) -> QoSProfile:
    """Declare ``skeleton_qos`` and return the driver-side subscription QoS (``depth``)."""
    name = declare(node, 'skeleton_qos', 'reliable',
                   'Reliability of the driver skeleton subscription: reliable (matches '
                   'reliable publishers only) or best_effort (matches both, e.g. drivers '
                   'publishing with the sensor-data profile).', choices=SKELETON_QOS_CHOICES)
    return skeleton_qos(name, depth)


def decode_skeletons(diag: NodeDiagnostics, msg: Any,
                     options: AdapterOptions) -> AdaptedFrame | None:
    """A ``skeletons`` cloud decoded, each rejected body counted on ``diag``.

    A cloud that cannot be decoded at all is counted as ``malformed_message`` and gives
    ``None``; the node keeps serving.
    """
    try:
        frame = decode_skeleton_cloud(msg, options)
    except (DataError, ValueError, TypeError, AttributeError) as exc:
        diag.reject('malformed_message', f'{type(exc).__name__}: {exc}')
        return None
    for r in frame.rejections:
        diag.reject(r.reason, r.detail)
    return frame
