"""scene_markers (pure builder) and the scene_visualizer node in-process.

Skeletons are real KARD frames; decisions are synthetic action / alert JSON (the node only
routes them), labelled.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from rclpy.parameter import Parameter
from std_msgs.msg import String

from mhstp_ros.core.skeleton import BONES, JOINT_INDEX
from mhstp_ros.evaluation.scene_plot import pick_snapshots, scene_labels
from mhstp_ros.io.datasets import load_dataset
from mhstp_ros.msg_adapters.scene_markers import (
    DANGER_RGB,
    LABEL_HEIGHT_M,
    LINE_LIST,
    NS_LABEL,
    NS_SKELETON,
    TEXT_VIEW_FACING,
    BodyLabel,
    bone_segments,
    scene_markers,
)
from mhstp_ros.msg_adapters.short_mhstp import CloudClasses
from mhstp_ros.msg_adapters.skeleton_cloud import encode_skeleton_cloud
from mhstp_ros.ros.visualizer_node import SceneVisualizerNode, _classes, parse_decision


@pytest.fixture(scope='module')
def frame(datasets):
    """(20, 3) real KARD frame (15 joints present, the others NaN)."""
    kard = load_dataset('kard:')
    return kard.samples[0].skeleton.positions[10]


def test_bones_join_present_joints_across_missing_ones(frame):
    present = np.isfinite(frame).all(axis=1)
    assert present.sum() == 15 and not present[JOINT_INDEX['hip_center']]   # KARD layout
    segs = bone_segments(frame)
    # every present joint but the hips and spine (no hip centre) hangs on an ancestor; the
    # hips are joined to each other and the spine to their midpoint instead
    assert segs.shape == (15 - 3 + 2, 2, 3) and np.isfinite(segs).all()
    hand = frame[JOINT_INDEX['hand_left']]
    elbow = frame[JOINT_INDEX['elbow_left']]
    assert any(np.allclose(s, [elbow, hand]) for s in segs)      # across the missing wrist
    full = np.nan_to_num(frame, nan=0.0)
    assert len(bone_segments(full)) == len(BONES)                # all joints: the tree
    with pytest.raises(ValueError, match=r'\(20, 3\)'):
        bone_segments(frame[:15])


def test_scene_has_lines_per_body_and_a_label_above_the_head(frame):
    other = frame + np.array([0.0, 1.0, 0.0])
    msg = scene_markers(1_500_000_000, 'camera_link', {3: frame, 5: other},
                        {5: BodyLabel('bend 0.80', danger=True)}, _classes())
    kinds = [(m.ns, m.id, m.type) for m in msg.markers]
    assert kinds == [(NS_SKELETON, 3, LINE_LIST), (NS_SKELETON, 5, LINE_LIST),
                     (NS_LABEL, 5, TEXT_VIEW_FACING)]
    lines, label = msg.markers[1], msg.markers[2]
    assert len(lines.points) == 2 * len(bone_segments(other))
    assert lines.header.stamp.sec == 1 and lines.header.stamp.nanosec == 500_000_000
    assert lines.header.frame_id == 'camera_link'
    assert label.text == 'bend 0.80'
    assert (label.color.r, label.color.g, label.color.b) == pytest.approx(DANGER_RGB)
    head = other[JOINT_INDEX['head']]
    assert label.pose.position.z == pytest.approx(head[2] + LABEL_HEIGHT_M)
    assert lines.lifetime.nanosec > 0


@pytest.mark.parametrize('text, reason', [
    ('{not json', 'malformed_json'), ('[1, 2]', 'not_an_object'),
    ('{"label": "bend"}', 'bad_body'), ('{"body": true, "label": "bend"}', 'bad_body'),
    ('{"body": 1}', 'missing_label'),
])
def test_bad_decisions_are_refused_by_reason(text, reason):
    out = parse_decision(text)
    assert isinstance(out, str) and out.startswith(reason + ': ')


def test_node_draws_skeletons_and_keeps_serving_after_bad_input(ros_context, frame):
    node = SceneVisualizerNode(context=ros_context, parameter_overrides=[
        Parameter('max_rate_hz', value=120.0)])
    sent: list = []
    node.pub.publish = sent.append
    try:
        cloud = CloudClasses.for_rclpy()
        action = {'body': 2, 'label': 'walk', 'confidence': 0.7, 'danger': False}
        node.on_decision(String(data=json.dumps(action)), alert=False)
        node.on_decision(String(data='{oops'), alert=False)          # refused, counted
        node.on_decision(String(data=json.dumps({**action, 'label': 'bend'})), alert=True)
        node.on_skeletons(encode_skeleton_cloud(2_000_000_000, {2: frame}, cloud))
        node.on_skeletons(object())                                  # refused, counted
        assert len(sent) == 1
        label = [m for m in sent[0].markers if m.ns == NS_LABEL]
        assert [m.text for m in label] == ['bend 0.70']              # the alert wins, red
        assert label[0].color.r == pytest.approx(DANGER_RGB[0])
        totals = node.diag.stats.totals
        assert totals['rejected'] == 2 and totals['outputs'] == 1
    finally:
        node.destroy_node()


def test_labels_are_held_and_snapshots_follow_decisions():
    walk, bend = BodyLabel('walk'), BodyLabel('bend', danger=True)
    events = [(1.0, 1, walk), (2.0, 2, bend), (20.0, 1, bend)]
    assert scene_labels(events, 0.5, 10.0) == {}
    assert scene_labels(events, 5.0, 10.0) == {1: walk, 2: bend}
    assert scene_labels(events, 21.0, 10.0) == {1: bend}        # body 2's label expired
    times = np.arange(0.0, 30.0, 1 / 30)
    picks = pick_snapshots(times, 4, [2.0, 20.0])
    assert len(picks) == 4 and picks == sorted(picks)
    assert {int(np.searchsorted(times, 2.2)), int(np.searchsorted(times, 20.2))} <= set(picks)


def test_render_bag_draws_a_real_recording(datasets, tmp_path, capsys):
    from mhstp_ros.cli.main import main
    from mhstp_ros.core.skeleton import Dataset
    from mhstp_ros.io.bags import write_skeleton_bag

    kard = load_dataset('kard:')
    picked = [s for s in kard.samples if s.subject == '2'][:2]
    ds = Dataset(kard.name, picked, {s.sequence_id: kard.recordings[s.sequence_id]
                                     for s in picked}, kard.nominal_fps)
    write_skeleton_bag(ds, tmp_path / 'bag', convention='azure')
    out = tmp_path / 'scene.png'
    assert main(['render', '--bag', str(tmp_path / 'bag'), '--out', str(out),
                 '--snapshots', '3']) == 0
    assert out.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    assert '(3 instants, 0 decisions)' in capsys.readouterr().out   # no model, no fall
    assert main(['render', '--out', str(out)]) == 2                 # neither bag nor dataset
    assert 'give --dataset and --sequence, or --bag' in capsys.readouterr().err
