"""Rosbag2 files of skeleton streams: write a dataset as a bag, read skeletons back.

Pure ``rosbags`` (no rclpy), so conversion and offline evaluation run without a ROS
installation. The public names of three modules, importable from here:

* :mod:`mhstp_ros.io.bag_format`: what a converted bag holds (topics, message types, QoS,
  the :class:`GroundTruth` record and the frame / summary records);
* :mod:`mhstp_ros.io.bag_writer`: :func:`write_skeleton_bag` (and the layout of the
  sequences and gap-filler frames on the bag clock);
* :mod:`mhstp_ros.io.bag_reader`: :func:`read_skeleton_bag`, topic summaries, raw messages.
"""

from __future__ import annotations

from mhstp_ros.io.bag_format import (
    BAG_START_NS,
    GAP_FILLS,
    GROUND_TRUTH_SCHEMA,
    GROUND_TRUTH_TOPIC,
    MARKER_ARRAY,
    MAX_BODY_ID,
    SKELETON_DEPTH,
    SKELETON_TOPIC,
    STORAGES,
    STRING,
    ConversionSummary,
    Frame,
    GroundTruth,
    QosSpec,
    SkeletonBag,
    TopicSummary,
)
from mhstp_ros.io.bag_reader import (
    bag_convention,
    bag_time_range,
    bag_topics,
    iter_raw_messages,
    iter_skeleton_frames,
    read_ground_truth,
    read_skeleton_bag,
)
from mhstp_ros.io.bag_writer import check_conversion_options, write_skeleton_bag
from mhstp_ros.io.marker_conventions import CONVENTIONS

__all__ = [
    'BAG_START_NS', 'CONVENTIONS', 'GAP_FILLS', 'GROUND_TRUTH_SCHEMA', 'GROUND_TRUTH_TOPIC',
    'MARKER_ARRAY', 'MAX_BODY_ID', 'SKELETON_DEPTH', 'SKELETON_TOPIC', 'STORAGES', 'STRING',
    'ConversionSummary', 'Frame', 'GroundTruth', 'QosSpec', 'SkeletonBag', 'TopicSummary',
    'bag_convention', 'bag_time_range', 'bag_topics', 'check_conversion_options',
    'iter_raw_messages',
    'iter_skeleton_frames', 'read_ground_truth', 'read_skeleton_bag', 'write_skeleton_bag',
]
