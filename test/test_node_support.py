"""Shared node support: parameter checks, diagnostics levels, QoS, the executable's main."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import time

import pytest
from rclpy.clock_type import ClockType
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy

from mhstp_ros.errors import ConfigError, MhstpError
from mhstp_ros.ros.node_support import (
    ERROR,
    OK,
    WARN,
    NodeDiagnostics,
    ParameterError,
    declare,
    skeleton_qos,
    steady_timer,
)
from mhstp_ros.ros.period_stats import PeriodStats


def _node(context: Context, **overrides) -> Node:
    params = [Parameter(k, value=v) for k, v in overrides.items()]
    return Node('probe', context=context, parameter_overrides=params)


def test_parameter_error_is_a_config_error_naming_name_value_and_allowed():
    err = ParameterError('body_timeout_s', 100.0, 'a float in [0.1, 60.0]')
    assert isinstance(err, ConfigError) and isinstance(err, MhstpError)
    assert str(err) == ('parameter body_timeout_s:=100.0 is not allowed; '
                        'expected a float in [0.1, 60.0]')


def test_declare_returns_the_given_value_when_allowed(ros_context):
    node = _node(ros_context, body_timeout_s=5.0, driver='nite', labels=['bend'])
    assert declare(node, 'body_timeout_s', 2.0, 'timeout (s)', range=(0.1, 60.0)) == 5.0
    assert declare(node, 'driver', 'azure', 'driver', choices=('azure', 'nite')) == 'nite'
    assert list(declare(node, 'labels', ['x'], 'labels')) == ['bend']
    assert declare(node, 'max_bodies', 6, 'bodies', range=(1, 64)) == 6  # default
    descriptor = node.describe_parameter('body_timeout_s')
    assert descriptor.read_only and descriptor.description == 'timeout (s)'
    assert descriptor.floating_point_range[0].to_value == 60.0
    node.destroy_node()


@pytest.mark.parametrize(('name', 'given', 'default', 'kwargs', 'expected'), [
    # out of the descriptor range: rclpy refuses, we name it
    ('body_timeout_s', 100.0, 2.0, {'range': (0.1, 60.0)},
     'parameter body_timeout_s:=100.0 is not allowed; expected a float in [0.1, 60.0]'),
    # an integer for a float parameter
    ('body_timeout_s', 5, 2.0, {'range': (0.1, 60.0)},
     'parameter body_timeout_s:=5 is not allowed; expected a float in [0.1, 60.0]'),
    # a string for a list
    ('danger_labels', 'bend', ['x'], {},
     "parameter danger_labels:='bend' is not allowed; expected a list of strings"),
    # not one of the choices (checked by us, rclpy has no choices)
    ('driver', 'kinect9', 'azure', {'choices': ('azure', 'nite')},
     "parameter driver:='kinect9' is not allowed; expected a string, one of azure | nite"),
    # element-wise choices of a list
    ('modes', ['a', 'z'], ['a'], {'choices': ('a', 'b')},
     "parameter modes:=['a', 'z'] is not allowed; expected a list of strings from a | b"),
])
def test_declare_refuses_with_one_line_naming_what_is_wrong(ros_context, name, given, default,
                                                            kwargs, expected):
    node = _node(ros_context, **{name: given})
    with pytest.raises(ParameterError) as info:
        declare(node, name, default, 'doc', **kwargs)
    assert str(info.value) == expected
    assert '\n' not in str(info.value)
    node.destroy_node()


def test_skeleton_qos_maps_names_to_reliability():
    assert skeleton_qos('reliable').reliability == ReliabilityPolicy.RELIABLE
    assert skeleton_qos('best_effort').reliability == ReliabilityPolicy.BEST_EFFORT
    assert skeleton_qos('best_effort').depth == 600   # 20 s of a 30 Hz stream
    with pytest.raises(ParameterError, match='skeleton_qos'):
        skeleton_qos('sensor_data')


def test_rejections_warn_only_in_their_period():
    stats = PeriodStats(start=0.0)
    stats.received(0.5)
    stats.reject('nan_position')
    stats.reject('nan_position')
    first = stats.close(1.0)
    assert first.level == WARN
    assert first.message == '2 rejected (nan_position x2)'
    assert first.values['rejected: nan_position'] == '2'
    stats.received(1.5)
    second = stats.close(2.0)
    assert (second.level, second.message) == (OK, 'ok')
    assert second.values['total_rejected'] == '2'


def test_error_rejection_and_conditions_set_the_level_for_one_period():
    stats = PeriodStats(start=0.0)
    stats.received(0.1)
    stats.reject('unknown_frame', error=True)
    stats.condition('plausibility', WARN, 'body 1: head below pelvis (wrong axes?)')
    report = stats.close(1.0)
    assert report.level == ERROR
    assert 'unknown_frame' in report.message and 'head below pelvis' in report.message
    stats.received(1.1)
    assert stats.close(2.0).level == OK
    held = stats.close(3.0, persistent={'qos': (ERROR, 'incompatible QoS')})
    assert held.level == ERROR and 'incompatible QoS' in held.message


def test_no_input_warns_after_the_configured_time_and_clears_on_input():
    stats = PeriodStats(start=0.0, no_input_warn_s=2.0)
    assert stats.close(1.0).level == OK
    silent = stats.close(2.5)
    assert silent.level == WARN and silent.message.startswith('no input since start')
    stats.received(2.6)
    assert stats.close(3.0).level == OK
    late = stats.close(5.0)
    assert late.level == WARN and late.message == 'no input for 2.4 s'


def test_rates_dropped_frames_and_percentiles_cover_one_period():
    stats = PeriodStats(start=0.0)
    for i in range(20):
        stats.received(i * 0.1)
        stats.processed(0.001 * (i + 1))  # 1 .. 20 ms
    stats.published(5)
    stats.dropped(3)
    report = stats.close(2.0)
    assert report.values['input_rate_hz'] == '10.00'
    assert report.values['output_rate_hz'] == '2.50'
    assert report.values['processing_p50_ms'] == '10.500'
    assert float(report.values['processing_p99_ms']) == pytest.approx(19.81)
    assert report.level == WARN and report.message == '3 input frames dropped'
    empty = stats.close(3.0)
    assert empty.values['processing_p95_ms'] == 'n/a'
    assert empty.values['dropped_frames'] == '0'


def test_node_diagnostics_status_is_named_by_the_fully_qualified_node_name(ros_context):
    node = Node('adapter', namespace='/robot1', context=ros_context)
    diag = NodeDiagnostics(node, period_s=1.0, no_input_warn_s=0.0,
                           extra=lambda: {'bodies': 2})
    diag.received()
    diag.reject('bad_id', 'marker 5 is not body*100+joint')
    with diag.timed():
        pass
    report = diag.publish()
    assert report.level == WARN
    assert report.values['processing_p50_ms'] != 'n/a'
    assert node.get_fully_qualified_name() == '/robot1/adapter'
    diag.destroy()
    node.destroy_node()


def test_steady_timer_runs_on_the_steady_clock(ros_context):
    node = Node('timers', context=ros_context,
                parameter_overrides=[Parameter('use_sim_time', value=True)])
    timer = steady_timer(node, 0.5, lambda: None)
    assert timer.clock.clock_type == ClockType.STEADY_TIME
    node.destroy_node()


_TOY = textwrap.dedent('''
    import sys
    from rclpy.node import Node
    from mhstp_ros.ros.node_support import declare, run_nodes

    class Toy(Node):
        """A probe node."""
        def __init__(self):
            super().__init__('toy')
            declare(self, 'body_timeout_s', 2.0, 'Forget a body after this long (s).',
                    range=(0.1, 60.0))

    run_nodes([Toy], sys.argv[1:], 'toy')
''')


def test_parameter_error_is_one_line_on_stderr_with_exit_code_2():
    """A real process: the executable's main prints one line and exits 2, no traceback."""
    proc = subprocess.run([sys.executable, '-c', _TOY, '--ros-args', '-p',
                           'body_timeout_s:=100.0'], capture_output=True, text=True,
                          timeout=60, env=dict(os.environ))
    assert proc.returncode == 2
    assert proc.stderr.strip() == ('toy: error: parameter body_timeout_s:=100.0 is not '
                                   'allowed; expected a float in [0.1, 60.0]')
    helped = subprocess.run([sys.executable, '-c', _TOY, '--help'], capture_output=True,
                            text=True, timeout=60, env=dict(os.environ))
    assert helped.returncode == 0
    assert 'body_timeout_s (a float in [0.1, 60.0]; default 2.0)' in helped.stdout
    assert 'Forget a body after this long (s).' in helped.stdout


def test_steady_timer_fires_under_sim_time_without_a_clock(ros_context):
    """use_sim_time and no /clock publisher (a paused bag): the ROS clock stands still."""
    from rclpy.executors import SingleThreadedExecutor

    node = Node('paused', context=ros_context,
                parameter_overrides=[Parameter('use_sim_time', value=True)])
    fired = []
    steady_timer(node, 0.05, lambda: fired.append(1))
    ros_timer = node.create_timer(0.05, lambda: fired.append(0))
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    deadline = time.monotonic() + 0.6
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    assert fired.count(1) >= 3 and fired.count(0) == 0
    ros_timer.cancel()
    executor.shutdown()
    node.destroy_node()


def test_incompatible_qos_is_an_error_until_the_peer_is_gone(ros_context):
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import String

    node = Node('reader', context=ros_context)
    diag = NodeDiagnostics(node, period_s=10.0, no_input_warn_s=0.0)
    diag.create_subscription(String, 'chatter', lambda m: None, skeleton_qos('reliable'))
    peer = Node('writer', context=ros_context)
    pub = peer.create_publisher(String, 'chatter', skeleton_qos('best_effort'))
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    executor.add_node(peer)
    report = None
    deadline = time.monotonic() + 10.0
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.1)
        if diag._incompatible:
            report = diag.publish()
            break
    assert report is not None and report.level == ERROR
    assert report.message == 'incompatible QoS with a publisher on /chatter (RELIABILITY)'
    peer.destroy_publisher(pub)
    deadline = time.monotonic() + 10.0
    while time.monotonic() < deadline and report.level != OK:
        executor.spin_once(timeout_sec=0.1)
        report = diag.publish()
    assert report.level == OK
    executor.shutdown()
    peer.destroy_node()
    node.destroy_node()


def test_executor_is_chosen_by_the_environment_and_a_bad_choice_is_one_line(monkeypatch,
                                                                            ros_context):
    from rclpy.executors import SingleThreadedExecutor

    from mhstp_ros.ros.run import EXECUTOR_ENV, make_executor

    monkeypatch.setenv(EXECUTOR_ENV, 'single')
    assert isinstance(make_executor(ros_context), SingleThreadedExecutor)
    monkeypatch.setenv(EXECUTOR_ENV, 'multi')
    with pytest.raises(MhstpError, match="MHSTP_ROS_EXECUTOR='multi': use events or single"):
        make_executor(ros_context)
    proc = subprocess.run([sys.executable, '-c', _TOY], capture_output=True, text=True,
                          timeout=60, env={**os.environ, EXECUTOR_ENV: 'multi'})
    assert proc.returncode == 2
    assert proc.stderr.strip() == "toy: error: MHSTP_ROS_EXECUTOR='multi': use events or single"


def test_diagnostics_count_the_peers_matched_to_each_topic(ros_context):
    """``publishers TOPIC`` / ``subscribers TOPIC``: peers DDS has paired with (a real
    publisher and subscription of this process, on the test's private domain)."""
    from std_msgs.msg import String

    node = Node('matched', context=ros_context)
    diag = NodeDiagnostics(node, period_s=1.0, no_input_warn_s=0.0)
    pub = diag.create_publisher(String, 'out_topic', QoSProfile(depth=10))
    diag.create_subscription(String, 'in_topic', lambda m: None, QoSProfile(depth=10))
    values = diag.publish().values
    assert values == {**values, 'subscribers /out_topic': '0', 'publishers /in_topic': '0'}
    peer = Node('peer', context=ros_context)
    peer.create_subscription(String, 'out_topic', lambda m: None, QoSProfile(depth=10))
    peer.create_publisher(String, 'in_topic', QoSProfile(depth=10))
    deadline = time.monotonic() + 10.0
    while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
        time.sleep(0.05)
    deadline = time.monotonic() + 10.0
    while diag.publish().values['publishers /in_topic'] == '0' and \
            time.monotonic() < deadline:
        time.sleep(0.05)
    values = diag.publish().values
    assert values['subscribers /out_topic'] == '1' and values['publishers /in_topic'] == '1'
    diag.destroy()
    peer.destroy_node()
    node.destroy_node()
