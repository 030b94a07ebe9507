"""Shared fixtures. Importing this module isolates ROS 2 traffic before any rclpy import.

Every ROS process a test starts (in-process nodes and child processes, which inherit
``os.environ``) uses loopback-only discovery and a domain id private to this pytest run.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from mhstp_ros.io.paths import datasets_root
from mhstp_ros.ros import discovery as ros_env

ros_env.isolate()


@pytest.fixture(autouse=True)
def private_state_dir(tmp_path, monkeypatch):
    """Each test's own ``XDG_STATE_HOME`` (children inherit it): ``danger_alert``'s default
    alert journal never touches the user's and never carries alerts from test to test."""
    state = tmp_path / 'xdg_state'
    monkeypatch.setenv('XDG_STATE_HOME', str(state))
    return state


@pytest.fixture
def ros_context():
    """A private, initialised rclpy context for in-process nodes, shut down afterwards."""
    import rclpy
    from rclpy.context import Context

    ctx = Context()
    rclpy.init(context=ctx)
    yield ctx
    rclpy.try_shutdown(context=ctx)


@pytest.fixture(scope='session')
def datasets() -> Path:
    """Root of the real datasets; fails in CI and skips elsewhere when they are absent."""
    root = datasets_root()
    if not (root / 'MSRAction3D').is_dir():
        msg = f'real datasets not found at {root} (set MHSTP_DATASETS)'
        if os.environ.get('CI'):
            pytest.fail(msg)
        pytest.skip(msg)
    return root


#: The small real-data online model shared by the stage-node tests (labels, subjects).
STAGE_LABELS = ('bend', 'hand_clap', 'walk', 'drink')
STAGE_TRAIN_SUBJECTS = frozenset({'1', '3'})


@pytest.fixture(scope='session')
def kard_stage_model(datasets, tmp_path_factory):
    """A small online model trained on real KARD recordings (2 subjects, 4 actions).

    Returns ``(recognizer, model_path, held_out)``: the model, its file and the held-out
    subject 2's recordings of the same actions, for the stage-node tests.
    """
    from mhstp_ros.io.datasets import load_dataset
    from mhstp_ros.online.config import GraphConfig, OnlineConfig
    from mhstp_ros.online.recognizer import OnlineRecognizer

    kard = load_dataset(f'kard:{datasets / "KARD"}')
    train = [s for s in kard.samples
             if s.label in STAGE_LABELS and s.subject in STAGE_TRAIN_SUBJECTS]
    rec = OnlineRecognizer(OnlineConfig(graph=GraphConfig(n_poses=8))).fit(train)
    path = rec.save(tmp_path_factory.mktemp('stage_model') / 'kard_small.npz')
    held_out = [s for s in kard.samples if s.label in STAGE_LABELS and s.subject == '2']
    return rec, path, held_out
