"""QoS of every topic of the node graph (one place, so publishers and subscribers match).

| topic | reliability | durability | depth |
|---|---|---|---|
| driver skeletons (subscribed) | parameter ``skeleton_qos`` | volatile | 600 |
| ``skeletons`` | reliable | volatile | 600 |
| ``short_mhstp``, ``labelled_mhstp`` | reliable | volatile | 200 |
| ``segments``, ``actions`` | reliable | volatile | 100 |
| ``alerts`` | reliable | transient local | 100 |
| ``alert_acks`` | reliable | volatile | 100 |
| ``open_alerts`` | reliable | transient local | 1 |

A best-effort subscription accepts reliable and best-effort publishers; a reliable one
accepts only reliable publishers, which is why the driver side is a parameter (drivers that
publish with the sensor-data profile are best effort).

The skeleton queues hold 20 s of a 30 Hz stream: DDS fills a reader's queue on its own
threads, so a callback that is held up for a while (a stage-2 decision holding the
interpreter in the composed graph, a loaded machine) delays frames instead of losing them.
"""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from mhstp_ros.ros.parameters import ParameterError

#: Values of the ``skeleton_qos`` parameter.
SKELETON_QOS_CHOICES = ('reliable', 'best_effort')


def _profile(depth: int, *, reliable: bool = True, latched: bool = False) -> QoSProfile:
    return QoSProfile(
        depth=depth, history=HistoryPolicy.KEEP_LAST,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


#: Canonical skeletons between the adapter and the features node.
SKELETONS_QOS = _profile(600)
#: Short MH-STP windows (``short_mhstp``, ``labelled_mhstp``): one message per body per window.
MHSTP_QOS = _profile(200)
#: ``segments`` and ``actions``: reliable, volatile; a late joiner has missed nothing it needs.
EVENTS_QOS = _profile(100)
ACTIONS_QOS = EVENTS_QOS
#: ``alerts``: transient local, so a dashboard that (re)connects still gets the last 100.
ALERTS_QOS = _profile(100, latched=True)
#: ``alert_acks``: acknowledgements from dashboards (reliable: an ack must not be lost).
ACKS_QOS = _profile(100)
#: ``open_alerts``: the list of open alerts, latched: a late dashboard gets it at once.
OPEN_ALERTS_QOS = _profile(1, latched=True)


def skeleton_qos(name: str, depth: int = 600) -> QoSProfile:
    """The driver-side subscription QoS for a ``skeleton_qos`` parameter value.

    Raises:
        ParameterError: ``name`` is not one of :data:`SKELETON_QOS_CHOICES`.
    """
    if name not in SKELETON_QOS_CHOICES:
        raise ParameterError('skeleton_qos', name, 'a string, one of ' +
                             ' | '.join(SKELETON_QOS_CHOICES))
    return _profile(depth, reliable=name == 'reliable')
