"""mhstp_pipeline: --help lists every stage node; a start error is one line and exit code 2."""

from __future__ import annotations

import os
import subprocess
import sys

from mhstp_ros.ros.pipeline import STAGES


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-m', 'mhstp_ros.ros.pipeline', *args],
                          capture_output=True, text=True, timeout=120, env=dict(os.environ))


def test_stages_are_in_graph_order():
    assert [s.NODE_NAME for s in STAGES] == [
        'skeleton_adapter', 'mhstp_features', 'segmenter', 'action_classifier', 'danger_alert']


def test_help_lists_the_parameters_of_every_stage_and_a_bad_start_exits_2():
    helped = _run('--help')
    assert helped.returncode == 0, helped.stderr
    for name in ('skeleton_adapter:', 'mhstp_features:', 'segmenter:', 'action_classifier:',
                 'danger_alert:'):
        assert name in helped.stdout
    for param in ('driver (a string, one of azure', 'body_timeout_s (a float in [0.1, 60.0]',
                  'danger_labels (a list of strings'):
        assert param in helped.stdout
    failed = _run('--ros-args', '-p', 'danger_labels:=[bend]')
    assert failed.returncode == 2
    assert 'Traceback' not in failed.stderr
    assert failed.stderr.strip().splitlines()[-1] == (
        'mhstp_pipeline: error: FeaturesNode: parameter model_path is required (train a '
        'model with `mhstp train`)')
