"""ament_python package definition for mhstp_ros."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'mhstp_ros'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(include=[PACKAGE, f'{PACKAGE}.*']) + [f'{PACKAGE}.msg_adapters'],
    package_dir={f'{PACKAGE}.msg_adapters': 'msg_adapters'},
    data_files=[
        ('share/ament_index/resource_index/packages', [f'resource/{PACKAGE}']),
        (f'share/{PACKAGE}', ['package.xml']),
        (f'share/{PACKAGE}/config', glob('config/*.yaml')),
        (f'share/{PACKAGE}/launch', glob('launch/*.launch.py')),
    ],
    install_requires=['setuptools', 'numpy', 'scikit-learn', 'joblib', 'scipy', 'rosbags',
                      'pyyaml'],
    zip_safe=True,
    maintainer='mhstp_ros developers',
    maintainer_email='mhstp-ros@users.noreply.github.com',
    description='Online action recognition and danger alerts from Kinect skeletons (MH-STP).',
    license='Apache-2.0',
    python_requires='>=3.10',
    entry_points={
        'console_scripts': [
            'mhstp = mhstp_ros.cli.main:main',
            'replay_node = mhstp_ros.ros.replay_node:main',
            'skeleton_adapter = mhstp_ros.ros.skeleton_adapter:main',
            'mhstp_features = mhstp_ros.ros.features_node:main',
            'segmenter = mhstp_ros.ros.segmenter_node:main',
            'action_classifier = mhstp_ros.ros.classifier_node:main',
            'danger_alert = mhstp_ros.ros.danger_alert_node:main',
            'mhstp_pipeline = mhstp_ros.ros.pipeline:main',
            'scene_visualizer = mhstp_ros.ros.visualizer_node:main',
        ],
    },
)
