"""Across hosts: the robot / server split of the graph over a real network link (ROS 2 DDS).

Two network namespaces joined by one veth pair (:mod:`netns`: addresses only on that pair,
created and deleted by the test) stand for two hosts. The "robot" namespace runs the replay
of an Azure Kinect bag of real held-out KARD recordings, ``skeleton_adapter``
(``driver:=azure``) and ``mhstp_features``; the "server" namespace runs ``segmenter``,
``action_classifier``, ``danger_alert`` and the collector. Discovery is limited to the link
(``ROS_STATIC_PEERS`` = the other end, automatic discovery on loopback, Fast DDS on UDPv4
only so shared memory cannot bypass the link). The actions must be the pure core's on the
same frames, every danger action must raise exactly one alert, and the link must have
carried at least the ``short_mhstp`` windows. Needs root (CI runs as root); skipped with the
reason elsewhere.
"""

from __future__ import annotations

import os
import time

import e2e_support as e2e
import netns
import pytest
from e2e_support import DANGER, GAP_S, RATE, SEQUENCES

pytestmark = [pytest.mark.ros, pytest.mark.dataset, pytest.mark.slow]

#: Modules per namespace: the robot side (with the replay) and the server side.
ROBOT = ('skeleton_adapter', 'features_node')
SERVER = ('segmenter_node', 'classifier_node', 'danger_alert_node')
#: Joint points every window carries (5 frames x 20 joints, 64 bytes each): a floor for the
#: bytes the link must carry.
JOINT_POINT_BYTES = 5 * 20 * 64


@pytest.fixture(scope='module')
def namespaces() -> None:
    """Skip (before any model is trained) where namespaces cannot be made."""
    reason = netns.unavailable()
    if reason:
        pytest.skip(reason)


@pytest.fixture(scope='module')
def kard(datasets):
    from mhstp_ros.io.datasets import load_dataset
    return load_dataset(f'kard:{datasets / "KARD"}')


def test_robot_and_server_namespaces_give_the_core_decisions(namespaces, kard,
                                                             kard_stage_model, tmp_path):
    rec, model_path, _ = kard_stage_model
    bag = e2e.write_azure_bag(kard, SEQUENCES, tmp_path / 'azure_bag', gap_s=GAP_S)
    frames = e2e.graph_frames(bag)
    reference = e2e.reference_actions(rec, frames, DANGER)
    windows = e2e.reference_windows(rec, frames)
    assert len(reference) >= 4

    t0 = time.monotonic()
    domain = int(os.environ['ROS_DOMAIN_ID'])
    params = e2e.graph_params(model_path, DANGER)
    out_file = tmp_path / 'collected.jsonl'
    procs = []
    with netns.veth_pair() as pair:
        env_a = netns.node_env(dict(os.environ), pair.ip_b, domain)
        env_b = netns.node_env(dict(os.environ), pair.ip_a, domain)
        in_a, in_b = pair.exec(pair.ns_a), pair.exec(pair.ns_b)
        try:
            bytes_before = pair.link_bytes()
            collector = e2e.start(e2e.collector_argv(out_file), env_b, in_b)
            procs.append(collector)
            procs += [e2e.start(e2e.node_argv(m, params), env_a, in_a) for m in ROBOT]
            procs += [e2e.start(e2e.node_argv(m, params), env_b, in_b) for m in SERVER]
            e2e.wait_ready(collector, 120)
            replay = e2e.start(e2e.replay_argv(bag, RATE), env_a, in_a)
            procs.append(replay)
            out, _ = replay.communicate(timeout=180)
            assert replay.returncode == 0, out
            e2e.wait_records(out_file, lambda r: len(e2e.of_topic(r, 'actions'))
                             >= len(reference), 60)
            time.sleep(1.0)                       # nothing more may arrive
            records = e2e.read_records(out_file)
            link_bytes = pair.link_bytes() - bytes_before
            # robot side first: the features node's flush reaches the server side
            outs = e2e.stop_all([p for p in procs if p is not collector]) + \
                e2e.stop_all([collector])
        finally:
            e2e.kill_all(procs)                   # no child outlives the namespaces
    assert all(p.poll() is not None for p in procs)
    assert not (failed := e2e.exit_failures(procs, outs)), failed
    actions = e2e.of_topic(records, 'actions')
    alerts = e2e.of_topic(records, 'alerts')
    lost = e2e.lost_windows(windows, records)
    assert [e2e.key(a) for a in actions] == [e2e.key(a) for a in reference], \
        f'{len(lost)} windows never reached labelled_mhstp: {lost[:10]}; the bag has ' \
        f'{e2e.n_messages(bag)} skeleton messages; {e2e.last_diagnostics(records)}'
    assert actions == reference
    assert e2e.raised_alerts(alerts) == e2e.expected_alerts(reference, DANGER)
    assert link_bytes >= len(windows) * JOINT_POINT_BYTES, \
        f'the link carried {link_bytes} bytes for {len(windows)} windows'
    print(f'across hosts: {len(actions)} actions, {len(alerts)} alerts, {link_bytes} bytes '
          f'over the veth pair, {time.monotonic() - t0:.1f} s')
