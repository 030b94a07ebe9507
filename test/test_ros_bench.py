"""Pure parts of ``mhstp bench ros`` (mhstp_ros.ros.ros_bench): stream, messages, verdicts.

The stream test uses labelled synthetic sequences (random positions: only the replication
and the offsets are checked); running the bench itself needs the node graph and is not a
test (it is a measurement).
"""

from __future__ import annotations

import numpy as np
from rosbags.typesys import Stores, get_typestore

from mhstp_ros.msg_adapters.canonical import canonical_markers_to_frame
from mhstp_ros.ros.ros_bench import (
    BENCH_START_NS,
    RunResult,
    format_results,
    is_frame_triggered,
    largest_sustained,
    make_stream,
    serialise_stream,
)


def test_stream_replicates_offset_bodies_and_serialises_exactly():
    rng = np.random.default_rng(0)
    seqs = [rng.normal(size=(7, 20, 3)), rng.normal(size=(5, 20, 3))]  # synthetic
    flat = np.concatenate(seqs)
    s = make_stream(seqs, n_bodies=3, n_frames=30, rate_hz=30.0)
    assert s.body_ids == (1, 2, 3) and s.positions.shape == (30, 3, 20, 3)
    for k in range(3):   # body k starts k * 12 // 3 frames in, wrapping around
        np.testing.assert_array_equal(s.positions[:, k], flat[(np.arange(30) + 4 * k) % 12])
    np.testing.assert_array_equal(np.diff(s.stamps_ns) // 1000, 33333)   # 1/30 s, in us
    assert s.stamps_ns[0] == BENCH_START_NS
    ts = get_typestore(Stores.ROS2_JAZZY)
    raw = serialise_stream(s)
    for i in (0, 17, 29):
        frame = canonical_markers_to_frame(
            ts.deserialize_cdr(raw[i], 'visualization_msgs/msg/MarkerArray'))
        assert frame.stamp_ns == s.stamps_ns[i] and frame.rejections == []
        for k, body in enumerate(s.body_ids):
            np.testing.assert_array_equal(frame.bodies[body], s.positions[i, k])


def _result(n, *, missing=0, p99=10.0, mode='separate'):
    return RunResult(mode, n, 100, 30.0, latencies_ms=[1.0, p99], n_expected=2, n_matched=2,
                     n_missing=missing)


def test_sustained_and_largest():
    assert _result(4).sustained
    assert not _result(4, missing=1).sustained
    assert not _result(4, p99=900.0).sustained          # backlog above max_p99_s
    assert not RunResult('separate', 1, 10, 30.0).sustained   # nothing decided: unknown
    runs = [_result(1), _result(4), _result(8, missing=2), _result(16)]
    assert largest_sustained(runs) == 4                  # 16 passing after 8 failed: not counted
    text = format_results(runs)
    assert 'separate: largest number of bodies sustained at 30 Hz with no message dropped: 4' \
        in text and text.count('\n') == 5
    assert is_frame_triggered('neutral+unknown') and is_frame_triggered('max_run')
    assert not any(is_frame_triggered(r) for r in ('gap', 'flush', 'forget', ''))


def test_stage_times_of_a_decision_and_their_line():
    """Per-stage times come from the arrivals of the triggering frame's messages (the
    window messages of the deciding body); a decision missing one stage is not traced."""
    from mhstp_ros.ros.ros_bench import _trace, format_stages

    r = RunResult('separate', 2, 100, 30.0)
    key = (2, 'bend', 1_500_000)          # body 2, t_decided 1.5 s in us
    arrivals = {'skeletons': {(1_500_000, -1): 10.002},
                'short_mhstp': {(1_500_000, 1): 10.003, (1_500_000, 2): 10.004},
                'labelled_mhstp': {(1_500_000, 2): 10.006}}
    _trace(r, arrivals, key, published=10.0, received=10.010)
    assert {k: [round(x, 6) for x in v] for k, v in r.stages_ms.items()} == {
        'adapter': [2.0], 'features': [4.0], 'segmenter': [6.0], 'classifier': [10.0]}
    _trace(r, arrivals, (1, 'bend', 1_500_000), published=10.0, received=10.02)
    assert len(r.stages_ms['classifier']) == 1          # body 1's labelled window unseen
    line = format_stages(r)
    assert 'adapter 2.0 / 2.0' in line and 'classifier 10.0 / 10.0' in line
    assert '(1 decisions)' in line
    assert 'not traced' in format_stages(RunResult('composed', 1, 10, 30.0))
    feat = r.to_dict()['stages_ms']['features']
    assert feat['n'] == 1 and abs(feat['p50'] - 4.0) < 1e-6 and abs(feat['p99'] - 4.0) < 1e-6
