"""mhstp_ros: MH-STP action recognition for ROS 2 Jazzy.

The algorithm lives in pure numpy/scikit-learn modules (no rclpy import anywhere in the
core); ROS nodes are thin wrappers. See README.md for the map of modules.
"""

__version__ = '0.1.0'
