"""The sliding-window action-point detector (:mod:`mhstp_ros.online.point_detector`).

Edge cases on SYNTHETIC data (labelled; no accuracy claim): the plain-array forest scores as
scikit-learn does, peak picking emits one point per peak with its refractory period, a
detector trained on synthetic repeated arm raises finds their points and survives its
state round trip, bad model arrays and settings are refused with a message naming them.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from _mhstp_synth import REST

from mhstp_ros.core.skeleton import JOINT_INDEX, Sample, SkeletonSequence
from mhstp_ros.errors import ConfigError, ModelError
from mhstp_ros.online.config import DetectorConfig, OnlineConfig, WindowConfig, preset
from mhstp_ros.online.point_detector import BACKGROUND, PeakPicker, PointDetector, pick_points
from mhstp_ros.online.point_forest import (
    check_forest,
    fit_forest,
    forest_arrays,
    forest_proba,
)
from mhstp_ros.online.windows import WindowStage

FPS = 30.0


def _raises(side: str, n: int, seed: int) -> tuple[np.ndarray, np.ndarray, list[float]]:
    """SYNTHETIC: a body raising one arm ``n`` times (0.7 s up, 0.7 s down, ~0.8 s rest).

    Returns times, (F, 20, 3) positions (sensor frame, facing -x) and the action points
    (arm at its top).
    """
    rng = np.random.default_rng(seed)
    angle, points = [0.0] * int(1.0 * FPS), []
    for _ in range(n):
        up = np.sin(np.linspace(0, np.pi / 2, int(0.7 * FPS))) * 2.6
        points.append((len(angle) + len(up) - 1) / FPS)
        angle += list(up) + list(up[::-1]) + [0.0] * int(FPS * rng.uniform(0.6, 1.0))
    angle = np.array(angle)
    pos = np.repeat(REST[None], len(angle), axis=0).copy()
    sign = -1.0 if side == 'right' else 1.0
    sh = pos[:, JOINT_INDEX[f'shoulder_{side}']]
    for name, r in ((f'elbow_{side}', 0.27), (f'wrist_{side}', 0.52), (f'hand_{side}', 0.6)):
        j = JOINT_INDEX[name]
        pos[:, j, 0] = sh[:, 0] + 0.05 * np.sin(angle)
        pos[:, j, 1] = sh[:, 1] + sign * r * np.sin(angle) * 0.3
        pos[:, j, 2] = sh[:, 2] - r * np.cos(angle)
    pos += rng.normal(scale=0.004, size=pos.shape)
    pos[..., :2] *= -1.0
    pos += np.array([2.5, 0.1, 1.0])
    return np.arange(len(pos)) / FPS, pos, points


def _samples(seed: int, subject: str) -> list[Sample]:
    out = []
    for k, side in enumerate(('right', 'left')):
        t, pos, points = _raises(side, 5, seed + k)
        seq = SkeletonSequence(t, pos)
        out += [Sample(f'{subject}-{side}', f'raise_{side}', seq, subject=subject,
                       start_s=p, end_s=p) for p in points]
    return out


@pytest.fixture(scope='module')
def fitted():
    train = _samples(0, 's1') + _samples(10, 's2')
    cfg = DetectorConfig(enabled=True, history_candidates=(), threshold_candidates=(),
                         refractory_candidates=(), trees=25, history_s=1.5)
    stage = WindowStage(WindowConfig(), keep_frames=True).fit(
        [s.skeleton.positions for s in train[::5]])
    return PointDetector(cfg, 3, random_state=0).fit(train, stage), stage


def _replay(det, stage, times, pos):
    wins, _, _ = stage.sample_windows(times, pos)
    tracker = det.new_tracker(stage)
    out = []
    for w in wins:
        out += tracker.push(0, w)
    return out


def test_forest_arrays_score_as_scikit_learn():
    rng = np.random.default_rng(0)
    X = rng.normal(size=(300, 6)).astype(np.float32)
    y = np.where(X[:, 0] > 0.3, 'a', np.where(X[:, 1] > 0, 'b', 'c'))
    clf = fit_forest(X, y, trees=12, random_state=1)
    arrays = forest_arrays(clf)
    check_forest(arrays, 6, 3, 'test')
    Z = rng.normal(size=(50, 6)).astype(np.float32)
    np.testing.assert_allclose(forest_proba(arrays, Z), clf.predict_proba(Z), atol=1e-6)


def test_forest_check_names_what_is_wrong():
    rng = np.random.default_rng(0)
    X = rng.normal(size=(80, 3)).astype(np.float32)
    arrays = forest_arrays(fit_forest(X, X[:, 0] > 0, trees=3, random_state=0))
    with pytest.raises(ModelError, match='lacks roots'):
        check_forest({k: v for k, v in arrays.items() if k != 'roots'}, 3, 2, 'm.npz')
    bad = dict(arrays, left=arrays['left'][:-1])
    with pytest.raises(ModelError, match='differ in length'):
        check_forest(bad, 3, 2, 'm.npz')
    with pytest.raises(ModelError, match='features out of range'):
        check_forest(arrays, 1, 2, 'm.npz')


def test_peak_picking_one_point_per_peak_and_refractory():
    classes = [BACKGROUND, 'a', 'b']
    t = np.arange(12) * 0.2
    p = np.zeros((12, 3))
    p[:, 0] = 0.9                                   # background scores high: never emits
    p[1:4, 1] = [0.4, 0.8, 0.3]                     # peak of 'a' at t=0.4 -> decided at 0.6
    p[5:8, 1] = [0.4, 0.6, 0.2]                     # 2nd peak of 'a' at 1.2: 0.8 s later
    p[8:11, 2] = [0.1, 0.25, 0.1]                   # 'b' below the threshold
    out = pick_points(t, p, classes, 0.3, [0.0, 0.5, 0.5], history_s=1.0)
    assert [(d.label, round(d.t_decided, 3), round(d.t_end, 3)) for d in out] == \
        [('a', 0.6, 0.4), ('a', 1.4, 1.2)]
    assert all(d.reason == 'point' and d.confidence > 0.5 for d in out)
    # a refractory period longer than the spacing of the peaks keeps only the first one
    out = pick_points(t, p, classes, 0.3, [0.0, 1.0, 1.0], history_s=1.0)
    assert [d.label for d in out] == ['a']
    # a plateau (equal scores) emits once, at its end
    picker = PeakPicker(classes, 0.3, [0, 0, 0])
    hits = [picker.step(i * 0.2, [0, s, 0]) for i, s in enumerate([0.1, 0.5, 0.5, 0.5, 0.1])]
    assert [h is not None for h in hits] == [False, False, False, False, True]


def test_detector_finds_synthetic_repetitions(fitted):
    det, stage = fitted
    t, pos, points = _raises('left', 6, seed=99)
    out = _replay(det, stage, t, pos)
    assert [d.label for d in out].count('raise_left') >= 5
    assert len(out) <= 7
    near = [min(abs(d.t_decided - p) for d in out if d.label == 'raise_left') for p in points]
    assert sum(x <= 1.0 for x in near) >= 5


def test_detector_state_round_trip(fitted):
    det, stage = fitted
    arrays, meta = det.state('detector__')
    back = PointDetector(det.config, 3).restore(arrays, meta, 'detector__', path='m.npz')
    t, pos, _ = _raises('right', 3, seed=5)
    a = [(d.label, d.t_decided) for d in _replay(det, stage, t, pos)]
    b = [(d.label, d.t_decided) for d in _replay(back, stage, t, pos)]
    assert a == b and a
    bad = dict(arrays, **{'detector__refractory_s_': np.zeros(1)})
    with pytest.raises(ModelError, match='refractory_s_'):
        PointDetector(det.config, 3).restore(bad, meta, 'detector__', path='m.npz')


def test_detector_needs_action_points():
    t, pos, _ = _raises('left', 2, seed=1)
    clip = Sample('c', 'raise_left', SkeletonSequence(t, pos), subject='s1')
    stage = WindowStage(WindowConfig(), keep_frames=True).fit([pos])
    with pytest.raises(ConfigError, match='action points'):
        PointDetector(DetectorConfig(enabled=True), 3).fit([clip], stage)


def test_detector_config_defaults_and_old_files():
    assert not OnlineConfig().detector.enabled
    assert not preset('thesis').detector.enabled
    d = OnlineConfig().to_dict()
    del d['detector']                                # a model file from before the detector
    assert OnlineConfig.from_dict(d).detector == DetectorConfig()
    with pytest.raises(ConfigError, match='detector.threshold'):
        OnlineConfig(detector=DetectorConfig(threshold=1.5)).validate()
    with pytest.raises(ConfigError, match='detector.grid_pool'):
        OnlineConfig(detector=DetectorConfig(enabled=True, grid_pool=3)).validate()
    assert math.isfinite(DetectorConfig().history_s)


@pytest.fixture(scope='module')
def detector_model(tmp_path_factory):
    """The whole online model with ``detector.enabled`` on SYNTHETIC raises, and its file.

    Two segmentation candidates: the inner calibration runs (its inner models' sessions
    decide runs, their detector is not fitted).
    """
    from mhstp_ros.configuration import from_dict
    from mhstp_ros.online.recognizer import OnlineRecognizer

    cfg = from_dict(OnlineConfig, {
        'graph': {'n_poses': 6, 'dim': 5}, 'stage2': {'reduction': {'n_components': 5}},
        'segmentation': {'neutral_dim': 10, 'neutral_max_samples': 600,
                         'n_edge_candidates': [2, 3], 'confirm_candidates': [2],
                         'min_run_candidates': [2], 'split_level_candidates': []},
        'detector': {'enabled': True, 'history_candidates': [], 'threshold_candidates': [],
                     'refractory_candidates': [], 'trees': 25, 'history_s': 1.5}},
        base=OnlineConfig())
    train = _samples(0, 's1') + _samples(10, 's2') + _samples(20, 's3')
    rec = OnlineRecognizer(cfg).fit(train)
    return rec, rec.save(tmp_path_factory.mktemp('detector') / 'm.npz')


def _frames(seed: int) -> list[tuple[float, np.ndarray]]:
    t, pos, _ = _raises('right', 4, seed=seed)
    return [(float(ti), p) for ti, p in zip(t, pos, strict=True)]


def test_session_decides_with_the_detector_after_save_and_load(detector_model):
    """Trained with the detector, saved, loaded, fed frame by frame: one point a repetition."""
    from mhstp_ros.online.recognizer import OnlineRecognizer

    rec, path = detector_model
    assert 'detector' in rec.train_info_['phase_seconds']
    back = OnlineRecognizer.load(path)
    session = back.new_session()
    out = []
    for t, p in _frames(77):
        out += session.push(0, t, p)
    out += session.flush(_frames(77)[-1][0])
    assert out and all(d.reason == 'point' for d in out)
    assert [d.label for d in out].count('raise_right') >= 3


@pytest.mark.ros
def test_classifier_node_publishes_the_sessions_points(detector_model, ros_context):
    """The stage nodes chained in process publish the points a session decides."""
    import json

    from rclpy.parameter import Parameter

    from mhstp_ros.msg_adapters.skeleton_cloud import (
        CloudClasses,
        encode_skeleton_points,
        skeleton_points,
    )
    from mhstp_ros.ros.classifier_node import ClassifierNode
    from mhstp_ros.ros.features_node import FeaturesNode
    from mhstp_ros.ros.segmenter_node import SegmenterNode

    rec, path = detector_model
    model = Parameter('model_path', Parameter.Type.STRING, str(path))
    features = FeaturesNode(context=ros_context, parameter_overrides=[model])
    segmenter = SegmenterNode(context=ros_context, parameter_overrides=[model])
    classifier = ClassifierNode(context=ros_context, parameter_overrides=[
        model, Parameter('danger_labels', Parameter.Type.STRING_ARRAY, [])])

    class Forward:
        def __init__(self, sink):
            self.sink, self.topic_name = sink, 'stub'

        def publish(self, msg):
            self.sink(msg)

        def wait_for_all_acked(self, timeout=None):
            return True

    actions = []
    frames = [(int(round(t * 1e9)), p) for t, p in _frames(78)]
    try:
        features.pub = Forward(segmenter.on_window)
        segmenter.pub = Forward(classifier.on_window)
        segmenter.events_pub = Forward(lambda m: None)
        classifier.pub = Forward(lambda m: actions.append(json.loads(m.data)))
        classes = CloudClasses.for_rclpy()
        for ns, p in frames:
            features.on_skeletons(encode_skeleton_points(ns, skeleton_points({0: p}), classes))
        features.shutdown()
        segmenter.shutdown()
        classifier.shutdown()
    finally:
        for node in (features, segmenter, classifier):
            node.destroy_node()
    session = rec.new_session()
    expected = []
    for ns, p in frames:
        expected += session.push(0, ns * 1e-9, p)
    assert expected and all(d.reason == 'point' for d in expected)
    assert [(a['label'], a['t_decided'], a['reason']) for a in actions] == \
        [(d.label, d.t_decided, d.reason) for d in expected]


def test_a_restarted_body_starts_its_history_again(fitted):
    """A window numbered 0 (the engine restarted the body after a gap) drops the history."""
    import dataclasses

    det, stage = fitted
    t, pos, _ = _raises('left', 2, seed=3)
    wins, _, _ = stage.sample_windows(t, pos)
    tracker = det.new_tracker(stage)
    for w in wins[:12]:
        tracker.push(0, w)
    assert len(tracker._bodies[0][0]) > 1
    tracker.push(0, dataclasses.replace(wins[12], index=0))
    assert len(tracker._bodies[0][0]) == 1
