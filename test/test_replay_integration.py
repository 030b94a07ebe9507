"""Replay node on loopback: real rclpy processes, a real converted KARD sequence.

Every child process inherits the isolation of test/conftest.py (loopback discovery, a
domain private to this pytest run), except where a test sets up its own environment to
check that ``mhstp replay --isolated`` applies the isolation itself, before ``rclpy.init``.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import ros_helpers

from mhstp_ros.errors import ConfigError, DataError
from mhstp_ros.io import bags as bag_io
from mhstp_ros.io.datasets import load_dataset

pytestmark = pytest.mark.ros

BIN = Path(sys.executable).parent
SEQUENCE = 'a12_s01_e01'  # KARD "bend", 121 frames at 30 fps


@pytest.fixture(scope='module')
def kard(datasets):
    return load_dataset(f'kard:{datasets / "KARD"}')


@pytest.fixture(scope='module')
def real_bag(kard, tmp_path_factory):
    out = tmp_path_factory.mktemp('replay') / 'kard_bend'
    bag_io.write_skeleton_bag(kard, out, sequences=[SEQUENCE], gap_s=0.3)
    return out


def start_subscriber(out: Path, count: int, *, gt_count: int = 0, env=None,
                     topic: str = bag_io.SKELETON_TOPIC, clock: bool = False,
                     timeout: float = 30.0) -> subprocess.Popen:
    cmd = [sys.executable, str(ros_helpers.HELPER), 'subscribe', '--out', str(out),
           '--count', str(count), '--gt-count', str(gt_count), '--timeout', str(timeout),
           '--topic', topic]
    if clock:
        cmd.append('--clock')
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env=dict(os.environ if env is None else env))
    try:
        ros_helpers.wait_for_line(proc, 'READY', timeout=20)
    except BaseException:
        ros_helpers.stop(proc)
        raise
    return proc


def finish(proc: subprocess.Popen, timeout: float) -> tuple[int, str]:
    try:
        out, _ = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        ros_helpers.stop(proc)
        out, _ = proc.communicate()
        pytest.fail(f'child {proc.args[:3]} did not finish within {timeout} s:\n{out}')
    return proc.returncode, out


def load_received(out: Path):
    with np.load(out / 'received.npz', allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    return arrays, json.loads((out / 'received.json').read_text())


@pytest.mark.dataset
@pytest.mark.slow
@pytest.mark.timeout(60)
def test_replay_node_delivers_real_sequence_exactly(kard, real_bag, tmp_path):
    bag = bag_io.read_skeleton_bag(real_bag)
    n = len(bag.frames)
    rate = 4.0
    sub = start_subscriber(tmp_path / 'rx', n, gt_count=len(bag.ground_truth))
    replay = None
    try:
        replay = subprocess.Popen(
            [str(BIN / 'replay_node'), '--ros-args', '-p', f'bag_path:={real_bag}',
             '-p', f'rate:={rate}', '-p', 'wait_for_subscribers:=1',
             '-p', 'wait_timeout:=20.0'],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=dict(os.environ))
        code, log = finish(replay, timeout=40)
        assert code == 0, log
        sub_code, sub_log = finish(sub, timeout=15)
        assert sub_code == 0, sub_log
    finally:
        for p in (sub, replay):
            if p is not None:
                ros_helpers.stop(p)
    rx, report = load_received(tmp_path / 'rx')

    # the child ran on loopback in this run's private domain (conftest isolation)
    assert report['env']['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert report['domain_id'] == int(os.environ['ROS_DOMAIN_ID'])
    # every message, in order, with the recorded stamps
    np.testing.assert_array_equal(rx['stamps_ns'], bag.stamps_ns)
    np.testing.assert_array_equal(rx['fill'], [f.fill for f in bag.frames])
    # decoded arrays equal the dataset's (real frames), times to the ns via the offset
    (gt,) = [bag_io.GroundTruth.from_json(t) for t in report['ground_truth']]
    assert gt == bag.ground_truth[0] and gt.label == 'bend'
    original = kard.recordings[SEQUENCE][0]
    real = ~rx['fill']
    real_idx = np.flatnonzero(real)
    assert real_idx.size == len(original)
    rows = {int(i): k for k, (i, body) in enumerate(rx['body_rows']) if body == 0}
    got = np.stack([rx['positions'][rows[int(i)]] for i in real_idx])
    np.testing.assert_array_equal(got, original.positions)  # NaN joints stay NaN
    np.testing.assert_array_equal(rx['stamps_ns'][real] - gt.offset_ns,
                                  np.rint(original.times * 1e9).astype(np.int64))
    # recorded timing scaled by rate: never faster than scheduled (lower bound only; the
    # machine may be slow, so there is no upper bound here)
    span = (bag.stamps_ns[-1] - bag.stamps_ns[0]) / 1e9 / rate
    assert rx['recv_wall'][-1] - rx['recv_wall'][0] >= 0.8 * span


@pytest.mark.dataset
@pytest.mark.slow
@pytest.mark.timeout(60)
def test_mhstp_replay_isolated_before_init_with_remap_and_clock(real_bag, tmp_path):
    """``--isolated`` must set loopback + the domain before rclpy.init.

    The replay child starts with discovery OFF in another domain; only an isolation applied
    before ``rclpy.init`` (LOCALHOST, domain from MHSTP_ISOLATED_DOMAIN) lets the subscriber
    of this run's domain receive anything. Discovery OFF means nothing can leak either way.
    """
    domain = int(os.environ['ROS_DOMAIN_ID'])
    env = dict(os.environ)
    env.update(ROS_AUTOMATIC_DISCOVERY_RANGE='OFF', ROS_DOMAIN_ID=str(domain + 101),
               MHSTP_ISOLATED_DOMAIN=str(domain))
    bag = bag_io.read_skeleton_bag(real_bag)
    n = len(bag.frames)
    sub = start_subscriber(tmp_path / 'rx', n, topic='/remapped/bodies', clock=True)
    replay = None
    try:
        replay = subprocess.Popen(
            [str(BIN / 'mhstp'), 'replay', str(real_bag), '--isolated', '--rate', '8',
             '--topics', bag_io.SKELETON_TOPIC, '--remap',
             f'{bag_io.SKELETON_TOPIC}:=/remapped/bodies', '--clock',
             '--wait-for-subscribers', '1', '--wait-timeout', '20'],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
        code, log = finish(replay, timeout=40)
        assert code == 0, log
        sub_code, sub_log = finish(sub, timeout=15)
        assert sub_code == 0, sub_log
    finally:
        for p in (sub, replay):
            if p is not None:
                ros_helpers.stop(p)
    # the domain rcl was initialised with, and the discovery range set before init
    assert f'ROS_DOMAIN_ID {domain}, ROS_AUTOMATIC_DISCOVERY_RANGE LOCALHOST' in log
    rx, report = load_received(tmp_path / 'rx')
    np.testing.assert_array_equal(rx['stamps_ns'], bag.stamps_ns)
    assert report['ground_truth'] == []  # --topics left the ground truth out
    clock = np.array(report['clock_ns'])
    assert clock.size > 0 and np.all(np.diff(clock) >= 0)
    assert bag.stamps_ns[0] <= clock[-1] <= bag.stamps_ns[-1] + 1_000_000_000


@pytest.mark.dataset
@pytest.mark.timeout(60)
@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_replay_node_ctrl_c_is_clean(real_bag, sig):
    proc = subprocess.Popen(
        [str(BIN / 'replay_node'), '--ros-args', '-p', f'bag_path:={real_bag}',
         '-p', 'loop:=true', '-p', 'rate:=2.0'],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=dict(os.environ))
    try:
        ros_helpers.wait_for_line(proc, 'replaying', timeout=20)
        time.sleep(0.5)
        proc.send_signal(sig)
        code, log = finish(proc, timeout=15)
    finally:
        ros_helpers.stop(proc)
    assert code == 0, log
    assert 'interrupted after' in log
    assert 'Traceback' not in log and 'Failed to publish' not in log


@pytest.mark.dataset
@pytest.mark.timeout(60)
def test_replay_without_subscribers_times_out(real_bag):
    proc = subprocess.Popen(
        [str(BIN / 'mhstp'), 'replay', str(real_bag), '--wait-for-subscribers', '1',
         '--wait-timeout', '1'],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=dict(os.environ))
    code, log = finish(proc, timeout=30)
    assert code == 1, log
    assert 'not replaying' in log and 'Traceback' not in log


@pytest.mark.timeout(60)
def test_replay_node_rejects_bad_parameter_one_line(tmp_path):
    proc = subprocess.Popen(
        [str(BIN / 'replay_node'), '--ros-args', '-p', f'bag_path:={tmp_path}',
         '-p', 'rate:=500.0'],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=dict(os.environ))
    code, _ = proc.wait(timeout=30), None
    err = proc.stderr.read().strip()
    proc.stdout.close()
    proc.stderr.close()
    assert code == 2
    assert err.startswith('replay_node: error:') and 'rate' in err and 'out of range' in err
    assert '\n' not in err


# -- in-process node construction with a private context (no child processes) -----------
def _node(context, **params):
    from rclpy.parameter import Parameter

    from mhstp_ros.ros.replay_node import ReplayNode

    return ReplayNode(context=context,
                      parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])


def test_node_parameter_validation(ros_context, tmp_path):
    bag = tmp_path / 'b'
    from test_bag_io import synthetic_dataset  # synthetic: validation only

    bag_io.write_skeleton_bag(synthetic_dataset(), bag)
    with pytest.raises(ConfigError, match='bag_path is required'):
        _node(ros_context)
    with pytest.raises(ConfigError, match='out of range'):
        _node(ros_context, bag_path=str(bag), rate=0.0)
    with pytest.raises(ConfigError, match='out of range'):
        _node(ros_context, bag_path=str(bag), start_offset=-1.0)
    with pytest.raises(ConfigError, match='beyond the end of the bag'):
        _node(ros_context, bag_path=str(bag), start_offset=1000.0)
    with pytest.raises(ConfigError, match='out of range'):
        _node(ros_context, bag_path=str(bag), wait_for_subscribers=-1)
    with pytest.raises(ConfigError, match='invalid parameter'):
        _node(ros_context, bag_path=str(bag), rate='fast')
    with pytest.raises(DataError, match='not in the bag'):
        _node(ros_context, bag_path=str(bag), topics=['/nope'])
    with pytest.raises(DataError, match='no such bag'):
        _node(ros_context, bag_path=str(tmp_path / 'absent'))
    node = _node(ros_context, bag_path=str(bag), rate=2.5)
    try:
        assert node.rate == 2.5 and not node.loop
        qos = {t.name: t.qos for t in node.topics}
        pubs = node.publishers_by_topic
        assert qos[bag_io.GROUND_TRUTH_TOPIC].transient_local
        from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
        gt_qos = pubs[bag_io.GROUND_TRUTH_TOPIC].qos_profile
        assert gt_qos.durability == DurabilityPolicy.TRANSIENT_LOCAL
        assert gt_qos.depth >= 4
        skel_qos = pubs[bag_io.SKELETON_TOPIC].qos_profile
        assert skel_qos.durability == DurabilityPolicy.VOLATILE
        assert skel_qos.reliability == ReliabilityPolicy.RELIABLE
        assert skel_qos.depth == bag_io.SKELETON_DEPTH
    finally:
        node.destroy_node()


def test_config_yaml_matches_declared_parameters(ros_context, tmp_path):
    """config/replay.yaml: keyed for any node name, every key declared, defaults as the node's."""
    import yaml
    from rclpy.parameter import Parameter
    from test_bag_io import synthetic_dataset  # synthetic: parameter plumbing only

    from mhstp_ros.io.paths import REPO_ROOT
    from mhstp_ros.ros.replay_node import ReplayNode

    params = yaml.safe_load((REPO_ROOT / 'config' / 'replay.yaml').read_text())
    values = params['/**']['ros__parameters']      # wildcard: renamed nodes get it too
    bag = tmp_path / 'b'
    bag_io.write_skeleton_bag(synthetic_dataset(), bag)
    node = ReplayNode(context=ros_context,
                      parameter_overrides=[Parameter('bag_path', value=str(bag))])
    try:
        declared = {name: node.get_parameter(name).value
                    for name in node._parameters
                    if name not in ('use_sim_time', 'start_type_description_service')}
    finally:
        node.destroy_node()
    assert set(values) == set(declared)
    for name, value in values.items():
        if name != 'bag_path':
            assert declared[name] == value, name


@pytest.mark.dataset
@pytest.mark.slow
@pytest.mark.timeout(60)
def test_loop_and_start_offset(real_bag, tmp_path):
    """Each pass starts at bag start + start_offset and the loop replays the same stamps."""
    bag = bag_io.read_skeleton_bag(real_bag)
    start_ns, _ = bag_io.bag_time_range(real_bag)
    expected = bag.stamps_ns[bag.stamps_ns >= start_ns + 2_000_000_000]
    assert 0 < expected.size < len(bag.frames)
    sub = start_subscriber(tmp_path / 'rx', 2 * expected.size)
    replay = None
    try:
        replay = subprocess.Popen(
            [str(BIN / 'replay_node'), '--ros-args', '-p', f'bag_path:={real_bag}',
             '-p', 'rate:=10.0', '-p', 'loop:=true', '-p', 'start_offset:=2.0',
             '-p', 'wait_for_subscribers:=1', '-p', 'wait_timeout:=20.0'],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=dict(os.environ))
        sub_code, sub_log = finish(sub, timeout=40)
        assert sub_code == 0, sub_log
        assert replay.poll() is None  # still looping
        replay.send_signal(signal.SIGINT)
        code, log = finish(replay, timeout=15)
        assert code == 0, log
    finally:
        for p in (sub, replay):
            if p is not None:
                ros_helpers.stop(p)
    rx, _ = load_received(tmp_path / 'rx')
    n = expected.size
    np.testing.assert_array_equal(rx['stamps_ns'][:n], expected)
    np.testing.assert_array_equal(rx['stamps_ns'][n:2 * n], expected)
    assert 'starting again (loop)' in log


@pytest.mark.timeout(60)
def test_replay_node_with_params_file(tmp_path):
    """config/replay.yaml loads in rcl (types included), also for a renamed node in a
    namespace, and a whole bag replays to exit 0."""
    from test_bag_io import synthetic_dataset  # synthetic: plumbing only

    from mhstp_ros.io.paths import REPO_ROOT

    bag = tmp_path / 'b'
    bag_io.write_skeleton_bag(synthetic_dataset(), bag, gap_s=0.1)
    proc = subprocess.Popen(
        [str(BIN / 'replay_node'), '--ros-args', '--params-file',
         str(REPO_ROOT / 'config' / 'replay.yaml'), '-p', f'bag_path:={bag}',
         '-p', 'rate:=20.0', '-r', '__ns:=/robot1', '-r', '__node:=replay_renamed'],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=dict(os.environ))
    code, log = finish(proc, timeout=30)
    assert code == 0, log
    n = sum(t.count for t in bag_io.bag_topics(bag))
    assert f'end of bag: {n} messages published' in log


def test_shutdown_racing_a_publish_is_an_interruption(ros_context, tmp_path, monkeypatch):
    """Regression: SIGINT landing between the context check and ``publish`` (the signal
    handler shuts the context down) escaped as ``RCLError: publisher's context is invalid``
    with a traceback and exit 1. Reproduced deterministically: the first publish shuts the
    context down first, then publishes for real."""
    import rclpy
    from rclpy.publisher import Publisher
    from test_bag_io import synthetic_dataset  # synthetic: control flow only

    from mhstp_ros.ros.replay_node import ReplayNode

    bag = tmp_path / 'b'
    bag_io.write_skeleton_bag(synthetic_dataset(), bag)
    node = _node(ros_context, bag_path=str(bag), rate=100.0)
    real_publish = Publisher.publish

    def publish_after_shutdown(self, msg):
        rclpy.try_shutdown(context=ros_context)
        return real_publish(self, msg)

    monkeypatch.setattr(Publisher, 'publish', publish_after_shutdown)
    try:
        with pytest.raises(rclpy.executors.ExternalShutdownException):
            ReplayNode.run(node)
        assert node.n_published == 0
    finally:
        node.destroy_node()


def test_interruption_is_reported_on_stderr_not_rosout(tmp_path, monkeypatch, capsys):
    """Regression: the "interrupted" line went through the node logger when the context
    still looked ok, racing the signal handler's shutdown ("Failed to publish log message
    to rosout" after Ctrl-C, seen in test_replay_node_ctrl_c_is_clean)."""
    from test_bag_io import synthetic_dataset  # synthetic: control flow only

    from mhstp_ros.ros.replay_node import ReplayNode, run_replay

    bag = tmp_path / 'b'
    bag_io.write_skeleton_bag(synthetic_dataset(), bag)

    def interrupted_run(self):
        def no_logger():
            raise AssertionError('node logger (/rosout) used after an interruption')
        monkeypatch.setattr(self, 'get_logger', no_logger)
        raise KeyboardInterrupt

    monkeypatch.setattr(ReplayNode, 'run', interrupted_run)
    assert run_replay(['mhstp-replay', '--ros-args', '-p', f'bag_path:={bag}']) == 0
    assert '[mhstp_replay] interrupted after 0 messages' in capsys.readouterr().err
