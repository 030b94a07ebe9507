"""config/mhstp.yaml applies to every node whatever its name and namespace (`/**:`)."""

from __future__ import annotations

from pathlib import Path

import pytest
import rclpy
import yaml
from rclpy.context import Context

from mhstp_ros.ros.danger_alert_node import DangerAlertNode
from mhstp_ros.ros.skeleton_adapter import SkeletonAdapterNode

CONFIG = Path(__file__).resolve().parents[1] / 'config' / 'mhstp.yaml'


@pytest.fixture(params=[('/', None), ('/robot1', None), ('/robot1', 'renamed')])
def context(request):
    ns, name = request.param
    args = ['test', '--ros-args', '--params-file', str(CONFIG)]
    if name:
        args += ['-r', f'__node:={name}']
    ctx = Context()
    rclpy.init(args=args, context=ctx)
    yield ctx, ns
    rclpy.try_shutdown(context=ctx)


def test_the_file_has_one_wildcard_section():
    data = yaml.safe_load(CONFIG.read_text())
    assert list(data) == ['/**']


def test_every_value_in_the_file_reaches_the_nodes(context):
    ctx, ns = context
    params = yaml.safe_load(CONFIG.read_text())['/**']['ros__parameters']
    adapter = SkeletonAdapterNode(context=ctx, namespace=ns)
    alert = DangerAlertNode(context=ctx, namespace=ns)
    assert alert.policy.danger_labels == frozenset(params['danger_labels'])
    for node in (adapter, alert):
        for name, value in params.items():
            if node.has_parameter(name) and value != []:  # rcl passes [] on as unset
                got = node.get_parameter(name).value
                assert (list(got) if isinstance(value, list) else got) == value, name
        node.destroy_node()
