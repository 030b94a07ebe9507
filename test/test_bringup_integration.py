"""``mhstp bringup`` + ``mhstp monitor`` + ``mhstp replay`` on a real Azure-convention bag.

Held-out KARD recordings (subject 2) are written with ``--convention azure``, replayed over
DDS on loopback into the graph started by ``mhstp bringup --driver azure`` (separate
processes, then composed), and ``mhstp monitor`` prints what the graph decides: the same
actions (body, label, decision time to the millisecond the monitor prints) as the pure core
on the frames of the bag, each danger action also as one ALERT line. Ctrl-C (SIGINT) to
bringup then stops the graph with exit code 0.
"""

from __future__ import annotations

import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from ros_helpers import stop

from mhstp_ros.core.skeleton import Dataset
from mhstp_ros.io import bags as bag_io
from mhstp_ros.online.session import RecognitionSession

DANGER = ('bend',)
NODES = ('skeleton_adapter', 'mhstp_features', 'segmenter', 'action_classifier',
         'danger_alert')


def _collect(stream, lines: list[str]) -> threading.Thread:
    thread = threading.Thread(target=lambda: lines.extend(iter(stream.readline, '')),
                              daemon=True)
    thread.start()
    return thread


def _wait_started(lines: list[str], timeout: float) -> None:
    """Every node logged its start line (model loaded, topics set up): a frame published
    before that would be lost downstream (volatile topics)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        text = ''.join(lines)
        if all(f'[{n}]: ' in text for n in NODES):
            return
        time.sleep(0.1)
    raise TimeoutError(f'the graph did not start within {timeout} s: {lines[-5:]}')
LINE = re.compile(r'^\S+\s+(action|ALERT)\s+t=([\d.]+) s\s+body (\d+)\s+(\S+)\s')


@pytest.fixture(scope='module')
def azure_bag(kard_stage_model, tmp_path_factory) -> tuple[Path, set, Path]:
    """The bag, the pure core's decisions on its frames, a parameter file."""
    rec, _, held_out = kard_stage_model
    picked = {}
    for s in held_out:   # one recording per action, in a fixed order
        picked.setdefault(s.label, s)
    samples = [picked[k] for k in sorted(picked)][:3]
    ds = Dataset('kard', samples, {s.sequence_id: {s.skeleton.body: s.skeleton}
                                   for s in samples}, nominal_fps=30.0)
    root = tmp_path_factory.mktemp('bringup')
    bag = root / 'bag'
    bag_io.write_skeleton_bag(ds, bag, convention='azure', gap_s=1.0)
    session = RecognitionSession(rec, keep_short_labels=DANGER)
    decisions = []
    frames = bag_io.read_skeleton_bag(bag).frames
    for frame in frames:
        for body, pos in frame.bodies.items():
            decisions += session.push(body, frame.stamp_ns * 1e-9, pos)
    for body in session.bodies:   # the features node forgets the body once the bag ends
        decisions += session.forget(body)
    expected = {(d.body, d.label, f'{d.t_decided:.3f}') for d in decisions}
    params = root / 'params.yaml'
    params.write_text('/**:\n  ros__parameters:\n    danger_labels: [' + ', '.join(DANGER)
                      + ']\n')
    return bag, expected, params


@pytest.mark.ros
@pytest.mark.dataset
@pytest.mark.slow
@pytest.mark.parametrize('composed', [False, True], ids=['separate', 'composed'])
def test_bringup_monitor_replay_azure_bag(kard_stage_model, azure_bag, composed):
    _, model, _ = kard_stage_model
    bag, expected, params = azure_bag
    assert expected, 'the pure core decides nothing on these recordings'
    n_alerts = sum(label in DANGER for _, label, _ in expected)
    mhstp = [sys.executable, '-m', 'mhstp_ros.cli.main']
    bringup = subprocess.Popen(
        [*mhstp, 'bringup', '--model', str(model), '--driver', 'azure', '--isolated',
         '--params-file', str(params), *(['--composed'] if composed else [])],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    b_lines: list[str] = []
    reader = _collect(bringup.stdout, b_lines)
    monitor = subprocess.Popen(
        [*mhstp, 'monitor', '--isolated', '--count', str(len(expected) + n_alerts),
         '--timeout', '150'], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        _wait_started(b_lines, 120)
        time.sleep(2.0)  # discovery: the stage nodes' subscriptions match each other
        replay = subprocess.run(
            [*mhstp, 'replay', '--isolated', str(bag), '--topics', '/body_tracking_data',
             '--wait-for-subscribers', '1', '--wait-timeout', '90'],
            capture_output=True, text=True, timeout=180)
        assert replay.returncode == 0, replay.stderr
        out, err = monitor.communicate(timeout=180)
        assert monitor.returncode == 0, err
        bringup.send_signal(signal.SIGINT)
        bringup.wait(timeout=90)
        reader.join(10)
        b_out, b_err = ''.join(b_lines), bringup.stderr.read()
    finally:
        stop(monitor)
        stop(bringup)
    assert bringup.returncode == 0, b_err
    assert 'exited unexpectedly' not in b_err and 'SIGKILL' not in b_err
    parsed = [LINE.match(line) for line in out.splitlines()]
    assert all(parsed), out
    actions = {(int(m[3]), m[4], m[2]) for m in parsed if m[1] == 'action'}
    alerts = [(int(m[3]), m[4], m[2]) for m in parsed if m[1] == 'ALERT']
    assert actions == expected, (sorted(actions), sorted(expected))
    assert sorted(alerts) == sorted(a for a in expected if a[1] in DANGER)
    names = ['mhstp_pipeline'] if composed else NODES
    assert all(f'\n[{n}] ' in '\n' + b_out for n in names)   # every child's output, prefixed
