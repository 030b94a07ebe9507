"""``mhstp convert --convention azure``: real KARD recordings as Azure Kinect driver markers.

The bag must be what the Azure Kinect ROS driver publishes (K4ABT joint ids, the depth
camera's axes, ``depth_camera_link``) and decode through the driver adapter
(:func:`azure_markers_to_frame`, default options) to the canonical skeleton of the same clip
written in the canonical convention, stamp for stamp.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mhstp_ros.cli.main import main as cli_main
from mhstp_ros.core.skeleton import JOINT_INDEX
from mhstp_ros.io import bags as bag_io
from mhstp_ros.io.bag_format import jazzy_typestore
from mhstp_ros.msg_adapters.azure_kinect import K4ABT_JOINTS, azure_markers_to_frame

CLIP = 'a12_s0[12]_e01'  # bend, two subjects


def _messages(path: Path):
    ts = jazzy_typestore()
    for _, _, raw in bag_io.iter_raw_messages(path, [bag_io.SKELETON_TOPIC]):
        yield ts.deserialize_cdr(raw, bag_io.MARKER_ARRAY)


@pytest.fixture(scope='module')
def bags(datasets: Path, tmp_path_factory) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp('azure')
    spec = f'kard:{datasets / "KARD"}'
    azure, canonical = root / 'azure', root / 'canonical'
    assert cli_main(['convert', spec, '--out', str(azure), '--sequences', CLIP,
                     '--convention', 'azure', '--gap', '0.5', '--quiet']) == 0
    assert cli_main(['convert', spec, '--out', str(canonical), '--sequences', CLIP,
                     '--gap', '0.5', '--quiet']) == 0
    return azure, canonical


@pytest.mark.dataset
def test_azure_bag_decodes_to_the_canonical_skeleton(bags):
    azure, canonical = bags
    reference = bag_io.read_skeleton_bag(canonical).frames
    got = [azure_markers_to_frame(m) for m in _messages(azure)]
    assert len(got) == len(reference) > 100
    for frame, ref in zip(got, reference, strict=True):
        assert frame.rejections == []
        assert frame.stamp_ns == ref.stamp_ns          # stamps identical, to the ns
        assert sorted(frame.bodies) == sorted(ref.bodies)
        for body, pos in frame.bodies.items():
            np.testing.assert_allclose(pos, ref.bodies[body], rtol=0, atol=1e-9)
            np.testing.assert_array_equal(np.isnan(pos), np.isnan(ref.bodies[body]))


@pytest.mark.dataset
def test_azure_bag_is_in_the_driver_convention(bags, datasets):
    azure, _ = bags
    assert bag_io.bag_convention(azure) == 'azure'
    msgs = list(_messages(azure))
    allowed = {K4ABT_JOINTS.index(n) for n in ('pelvis', 'spine_navel', 'neck', 'head',
                                                'shoulder_left', 'elbow_left', 'wrist_left',
                                                'hand_left', 'shoulder_right', 'elbow_right',
                                                'wrist_right', 'hand_right', 'hip_left',
                                                'knee_left', 'ankle_left', 'foot_left',
                                                'hip_right', 'knee_right', 'ankle_right',
                                                'foot_right')}
    joints = {m.id % 100 for msg in msgs for m in msg.markers}
    assert joints <= allowed and max(joints) > 19   # K4ABT ids, not the canonical ones
    assert {m.header.frame_id for msg in msgs for m in msg.markers} == {'depth_camera_link'}
    # depth camera axes: y points down (head above the feet means smaller y), z forward
    head, foot = K4ABT_JOINTS.index('head'), K4ABT_JOINTS.index('foot_left')
    for msg in msgs[::50]:
        by_id = {m.id % 100: m.pose.position for m in msg.markers}
        assert by_id[head].y < by_id[foot].y - 0.5  # even bent over
        assert by_id[head].z > 1.0
    # read_skeleton_bag follows the recorded convention: the original recordings, exactly
    kard = bag_io.read_skeleton_bag(azure).sequences()
    original = bag_io.read_skeleton_bag(bags[1]).sequences()
    assert sorted(kard) == sorted(original) == ['a12_s01_e01', 'a12_s02_e01']
    for seq_id, per_body in kard.items():
        for body, seq in per_body.items():
            np.testing.assert_array_equal(seq.positions, original[seq_id][body].positions)
            np.testing.assert_array_equal(seq.times, original[seq_id][body].times)
    # KARD has no hip_center: its K4ABT counterpart (pelvis) is simply not published
    assert np.isnan(original['a12_s01_e01'][0].positions[:, JOINT_INDEX['hip_center']]).all()
    assert K4ABT_JOINTS.index('pelvis') not in joints


def test_azure_convention_bad_frame_is_refused(tmp_path, capsys):
    code = cli_main(['convert', 'kard:/nonexistent', '--out', str(tmp_path / 'b'),
                     '--convention', 'azure', '--frame-id', 'kinect'])
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith('mhstp: error:') and "'kinect'" in err and 'azure' in err
    assert not (tmp_path / 'b').exists()
