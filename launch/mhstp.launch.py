"""Launch the mhstp_ros recognition graph (for a sourced ROS 2 Jazzy workspace).

    ros2 launch mhstp_ros mhstp.launch.py model:=/path/model.npz driver:=azure \
        [params_file:=/path/mhstp.yaml] [namespace:=/robot1] [composed:=true]

Starts the five stage nodes (skeleton_adapter, mhstp_features, segmenter, action_classifier,
danger_alert) as separate processes, or the one-process mhstp_pipeline with composed:=true,
all in ``namespace`` with ``params_file`` (default: the installed config/mhstp.yaml, keyed
``/**:`` so the namespace does not matter) and ``model_path`` / ``driver`` given on top.
``mhstp bringup`` does the same without ROS 2 launch (and restarts crashed nodes).
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition, UnlessCondition
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare

PACKAGE = 'mhstp_ros'
#: The stage executables upstream first, and whether each loads the model.
STAGES = (
    ('skeleton_adapter', False),
    ('mhstp_features', True),
    ('segmenter', True),
    ('action_classifier', True),
    ('danger_alert', True),
)
COMPOSED = 'mhstp_pipeline'


def generate_launch_description() -> LaunchDescription:
    model = LaunchConfiguration('model')
    driver = LaunchConfiguration('driver')
    params_file = LaunchConfiguration('params_file')
    namespace = LaunchConfiguration('namespace')
    composed = LaunchConfiguration('composed')
    arguments = [
        DeclareLaunchArgument('model', description='online model file (mhstp train --online)'),
        DeclareLaunchArgument(
            'driver', default_value='azure',
            description='skeleton driver: azure, kinect2, kinect2_poses, nite, canonical, '
                        'pose_array'),
        DeclareLaunchArgument(
            'params_file',
            default_value=PathJoinSubstitution([FindPackageShare(PACKAGE), 'config',
                                                'mhstp.yaml']),
            description='ROS parameter file for every node (/**: keys)'),
        DeclareLaunchArgument('namespace', default_value='',
                              description='namespace of every node, e.g. /robot1'),
        DeclareLaunchArgument('composed', default_value='false',
                              description='true: all five nodes in one mhstp_pipeline process'),
    ]
    separate = [
        Node(package=PACKAGE, executable=name, name=name, namespace=namespace,
             output='screen', emulate_tty=True, condition=UnlessCondition(composed),
             parameters=[params_file,
                         {'model_path': model} if uses_model else {'driver': driver}])
        for name, uses_model in STAGES
    ]
    pipeline = Node(package=PACKAGE, executable=COMPOSED, namespace=namespace,
                    output='screen', emulate_tty=True, condition=IfCondition(composed),
                    parameters=[params_file, {'model_path': model, 'driver': driver}])
    return LaunchDescription([*arguments, *separate, pipeline])
