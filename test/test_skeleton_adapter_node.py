"""SkeletonAdapterNode in-process (private rclpy context, callbacks called directly).

Real data: a KARD recording written as the Azure Kinect ROS driver publishes it (K4ABT ids,
``depth_camera_link`` optical axes) must come out on ``skeletons`` as the original canonical
joints with the source stamp. Synthetic, labelled where used: a body in an unknown frame.
"""

from __future__ import annotations

import numpy as np
import pytest
from rclpy.parameter import Parameter
from visualization_msgs.msg import Marker, MarkerArray

from mhstp_ros.core.skeleton import JOINT_INDEX
from mhstp_ros.errors import ConfigError
from mhstp_ros.io.datasets import load_dataset
from mhstp_ros.msg_adapters.azure_kinect import K4ABT_JOINTS, K4ABT_TO_CANONICAL
from mhstp_ros.msg_adapters.frames import make_conversion
from mhstp_ros.msg_adapters.marker_cdr import read_marker_array
from mhstp_ros.msg_adapters.skeleton_cloud import decode_skeleton_cloud
from mhstp_ros.ros.node_support import ERROR, OK, WARN, ParameterError
from mhstp_ros.ros.skeleton_adapter import SkeletonAdapterNode

BASE_NS = 1_700_000_000_123_456_789
PERIOD_NS = 33_333_333
OPTICAL = make_conversion('optical')


@pytest.fixture(scope='module')
def bend(datasets):
    """(F, 20, 3) canonical positions of one real KARD 'bend' recording."""
    kard = load_dataset('kard:')
    return next(s for s in kard.samples if s.label == 'bend').skeleton.positions


def azure_message(stamp_ns: int, bodies: dict, frame: str = 'depth_camera_link') -> MarkerArray:
    """The markers the Azure Kinect driver would publish for canonical ``bodies``."""
    markers = []
    sec, nsec = divmod(stamp_ns, 1_000_000_000)
    for body, canonical in bodies.items():
        for j, name in enumerate(K4ABT_JOINTS):
            target = K4ABT_TO_CANONICAL[name]
            if target is None or not np.isfinite(canonical[JOINT_INDEX[target]]).all():
                continue
            x, y, z = OPTICAL.invert(canonical[JOINT_INDEX[target]][None])[0]
            m = Marker(id=body * 100 + j, type=Marker.SPHERE)
            m.header.stamp.sec, m.header.stamp.nanosec = sec, nsec
            m.header.frame_id = frame
            m.pose.position.x, m.pose.position.y, m.pose.position.z = float(x), float(y), float(z)
            markers.append(m)
    return MarkerArray(markers=markers)


def make_node(context, **params) -> tuple[SkeletonAdapterNode, list]:
    node = SkeletonAdapterNode(context=context, parameter_overrides=[
        Parameter(k, value=v) for k, v in params.items()])
    sent: list = []
    node.pub.publish = sent.append  # capture what would go on `skeletons`
    return node, sent


@pytest.mark.dataset
def test_azure_driver_markers_come_out_canonical_with_the_source_stamp(ros_context, bend):
    node, sent = make_node(ros_context, driver='azure')
    for i in range(40):
        node.on_message(azure_message(BASE_NS + i * PERIOD_NS, {3: bend[i]}))
    assert len(sent) == 40
    for i, msg in enumerate(sent):
        frame = decode_skeleton_cloud(msg)
        assert frame.stamp_ns == BASE_NS + i * PERIOD_NS and frame.rejections == []
        assert msg.header.frame_id == 'camera_link'
        np.testing.assert_allclose(frame.bodies[3], bend[i], rtol=0, atol=1e-6)
    report = node.diag.publish()
    assert report.level == OK, report.message
    assert report.values['total_outputs'] == '40'
    node.destroy_node()


@pytest.mark.dataset
def test_unknown_frame_is_an_error_for_that_body_only_and_clears(ros_context, bend):
    node, sent = make_node(ros_context, driver='azure')
    good = azure_message(BASE_NS, {1: bend[0]})
    # synthetic: the same joints claimed in a frame no driver publishes
    bad = azure_message(BASE_NS, {2: bend[0]}, frame='my_camera')
    node.on_message(MarkerArray(markers=good.markers + bad.markers))
    assert len(sent) == 1 and sorted(decode_skeleton_cloud(sent[0]).bodies) == [1]
    report = node.diag.publish()
    assert report.level == ERROR and 'unknown_frame' in report.message
    node.on_message(good)
    assert node.diag.publish().level == OK
    node.destroy_node()


@pytest.mark.dataset
def test_wrong_axes_warn_within_a_second_naming_the_cause(ros_context, bend):
    # The optical frame read as REP-103 (an explicit, wrong `axes`).
    node, sent = make_node(ros_context, driver='azure', axes='rep103')
    for i in range(20):  # 0.63 s of frames
        node.on_message(azure_message(BASE_NS + i * PERIOD_NS, {0: bend[i]}))
    report = node.diag.publish()
    assert report.level == WARN
    assert 'wrong axes' in report.message and 'body 0' in report.message
    node.destroy_node()


def test_nite_without_tf2_msgs_refuses_with_one_line(ros_context):
    try:
        import tf2_msgs  # noqa: F401
        pytest.skip('tf2_msgs is installed here (a sourced ROS 2)')
    except ImportError:
        pass
    with pytest.raises(ConfigError) as info:
        SkeletonAdapterNode(context=ros_context, parameter_overrides=[
            Parameter('driver', value='nite')])
    assert 'tf2_msgs, which is not installed' in str(info.value) and 'rosbags' in str(info.value)
    assert '\n' not in str(info.value)


@pytest.mark.parametrize(('params', 'match'), [
    ({'driver': 'kinect'}, "driver:='kinect' is not allowed"),
    ({'driver': 'azure', 'joint_order': ['head']}, 'joint_order applies to kinect2'),
    ({'driver': 'pose_array', 'joint_order': ['head', 'nose']}, "unknown joint 'nose'"),
    ({'units': 'inch'}, "units:='inch'"),
    ({'axes': '+q+y+z'}, 'axes'),
    ({'min_joints': 30}, 'min_joints:=30'),
    ({'skeleton_qos': 'sensor'}, 'skeleton_qos'),
])
def test_bad_parameters_are_one_line_config_errors(ros_context, params, match):
    with pytest.raises(ConfigError, match=match) as info:
        SkeletonAdapterNode(context=ros_context, parameter_overrides=[
            Parameter(k, value=v) for k, v in params.items()])
    assert '\n' not in str(info.value)
    if 'joint_order' not in params and 'axes' not in params:
        assert isinstance(info.value, ParameterError)


@pytest.mark.dataset
def test_serialised_markers_read_from_their_bytes_give_what_the_message_gives(
        ros_context, bend):
    """The live subscription hands the adapter CDR bytes (marker_cdr reads them): the same
    skeletons as from the rclpy message; an oversized message is refused with its true
    marker count before it is walked; bytes that are no MarkerArray are rejected, counted,
    and the node keeps serving."""
    from rclpy.serialization import serialize_message

    node, sent = make_node(ros_context, driver='azure', max_items=100)
    assert node.raw_markers
    msgs = [azure_message(BASE_NS + i * PERIOD_NS, {3: bend[i], 7: bend[i + 5]})
            for i in range(10)]
    for m in msgs:
        node.on_message(m)
        node.on_raw_markers(serialize_message(m))
    assert len(sent) == 20 and node.n_fallback == 0
    for by_message, by_bytes in zip(sent[0::2], sent[1::2], strict=True):
        a, b = decode_skeleton_cloud(by_message), decode_skeleton_cloud(by_bytes)
        assert a.stamp_ns == b.stamp_ns and sorted(a.bodies) == sorted(b.bodies) == [3, 7]
        for body in a.bodies:
            np.testing.assert_array_equal(a.bodies[body], b.bodies[body])
    node.diag.publish()
    big = azure_message(BASE_NS, {b: bend[0] for b in range(12)})   # > 100 markers
    assert len(big.markers) > 100
    node.on_raw_markers(serialize_message(big))
    node.on_raw_markers(b'\x00\x01\x00\x00\x05\x00\x00\x00garbage')  # 5 markers claimed
    assert len(sent) == 20
    report = node.diag.publish()
    assert 'too_many_items' in report.message and 'malformed_message' in report.message
    view = read_marker_array(serialize_message(big), limit=101)   # what the node read of it
    assert len(view.markers) == 101 and view.n_markers == len(big.markers)
    node.on_raw_markers(serialize_message(msgs[0]))
    assert len(sent) == 21
    node.destroy_node()
