"""``mhstp_pipeline``: the five stage nodes in one process on one executor (composed graph).

The same node classes as the separate executables, in graph order: skeleton_adapter ->
mhstp_features -> segmenter -> action_classifier -> danger_alert. They still talk over
their topics (so observers, ``-r __ns:=/robot1`` and parameter files work exactly as with
separate processes), spun by one ``SingleThreadedExecutor``: every callback is short, and
the classifier decides runs on its own worker thread, so a decision never blocks the
skeleton input (rclpy's ``MultiThreadedExecutor`` busy-polls a ready subscription whose
callback group is busy, which starved this graph). Ctrl-C / SIGTERM shut the nodes down
upstream first: pending windows and runs are decided and their actions and alerts published
before exit (:func:`mhstp_ros.ros.run.run_nodes`).
"""

from __future__ import annotations

from mhstp_ros.ros.classifier_node import ClassifierNode
from mhstp_ros.ros.danger_alert_node import DangerAlertNode
from mhstp_ros.ros.features_node import FeaturesNode
from mhstp_ros.ros.node_support import run_nodes
from mhstp_ros.ros.segmenter_node import SegmenterNode
from mhstp_ros.ros.skeleton_adapter import SkeletonAdapterNode

#: The stage node classes, upstream first.
STAGES = (SkeletonAdapterNode, FeaturesNode, SegmenterNode, ClassifierNode, DangerAlertNode)


def main(args: list[str] | None = None) -> None:
    """Entry point of the ``mhstp_pipeline`` executable."""
    run_nodes(STAGES, args, 'mhstp_pipeline')


if __name__ == '__main__':
    main()
