"""Joint-trajectory view: features, invariances, late fusion, model files (SYNTHETIC data).

Real-data effect of the view: test/test_online_regression.py floors (the batch stage 2 has
it on by default) and docs/offline.md (the ``trajectory`` view of `mhstp eval offline`).
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from _mhstp_synth import speed_samples, wave, yaw_rotate
from _views import trajectory_features
from hypothesis import given, settings
from hypothesis import strategies as st

from mhstp_ros.core.mhstp import MHSTPConfig
from mhstp_ros.core.normalization import Normalization
from mhstp_ros.core.skeleton import JOINT_INDEX, N_JOINTS, Sample
from mhstp_ros.errors import ConfigError, ModelError
from mhstp_ros.features.trajectory import (
    MOTION_TRIM,
    VELOCITY_WEIGHT,
    fill_gaps,
    motion_span,
    n_trajectory_features,
    resample,
    trajectory_vector,
)
from mhstp_ros.offline.config import TrajectoryConfig
from mhstp_ros.offline.recognizer import OfflineRecognizer
from mhstp_ros.online.config import OnlineConfig, Stage2Config


def test_fill_gaps_takes_the_last_observed_else_the_first_and_zero_for_absent_joints():
    pos = np.zeros((5, 3, 3))
    pos[:, 0, 0] = np.arange(5.0)
    pos[[0, 1, 3], 0] = np.nan                    # joint 0 seen in frames 2 and 4 only
    pos[:, 1] = np.nan                            # joint 1 never seen
    pos[:, 2, 2] = 7.0
    out = fill_gaps(pos)
    np.testing.assert_array_equal(out[:, 0, 0], [2.0, 2.0, 2.0, 2.0, 4.0])
    assert np.array_equal(out[:, 1], np.zeros((5, 3)))
    np.testing.assert_array_equal(out[:, 2, 2], np.full(5, 7.0))
    assert np.isnan(pos[0, 0, 0])                 # the input is not modified


def test_resample_keeps_the_end_frames_and_samples_linear_motion_exactly():
    f = np.arange(11.0)
    pos = np.stack([f, 2 * f, -f], axis=1)[:, None, :]           # (11, 1, 3) straight line
    out = resample(pos, 6)
    np.testing.assert_allclose(out[:, 0, 0], np.linspace(0, 10, 6))
    np.testing.assert_allclose(out[:, 0, 1], 2 * np.linspace(0, 10, 6))
    assert np.array_equal(resample(pos[:1], 4), np.repeat(pos[:1], 4, axis=0))


def test_velocity_half_is_the_weighted_displacement_per_action_duration():
    f = np.linspace(0.0, 1.0, 31)                                 # 1 m along x over the action
    pos = np.zeros((31, N_JOINTS, 3))
    pos[:, :, 0] = f[:, None]
    vec = trajectory_vector(pos, 8, trim=0.0)
    assert vec.shape == (n_trajectory_features(8),)
    vel = vec[8 * N_JOINTS * 3:].reshape(8, N_JOINTS, 3)
    np.testing.assert_allclose(vel[..., 0], VELOCITY_WEIGHT * 1.0)
    np.testing.assert_allclose(vel[..., 1:], 0.0, atol=1e-12)
    # with the motion trimmed, the span is the middle (1 - 2 trim) of the uniform motion
    vel = trajectory_vector(pos, 8, trim=0.25)[8 * N_JOINTS * 3:].reshape(8, N_JOINTS, 3)
    np.testing.assert_allclose(vel[..., 0], VELOCITY_WEIGHT * 0.5)


def test_motion_span_covers_the_middle_of_the_motion_and_refuses_bad_trims():
    pos = np.zeros((21, N_JOINTS, 3))
    pos[5:16, 0, 0] = np.arange(11.0)          # moves one unit per frame in frames 5-15
    pos[16:, 0, 0] = 10.0
    assert motion_span(pos, 0.0) == (0.0, 20.0)
    np.testing.assert_allclose(motion_span(pos, 0.1), (6.0, 14.0))
    assert motion_span(np.zeros((9, N_JOINTS, 3)), 0.2) == (0.0, 8.0)   # no motion at all
    for bad in (-0.1, 0.5):
        with pytest.raises(ConfigError, match='motion trim must be in'):
            motion_span(pos, bad)


@settings(max_examples=20, deadline=None)
@given(before=st.integers(0, 40), after=st.integers(0, 40), seed=st.integers(0, 1000))
def test_rest_frames_around_the_action_do_not_move_its_instants(before, after, seed):
    # what the online stage 2 relies on: a run cut shorter or longer than the training clip
    # (still, rest frames at either end) gives the same trajectory
    pos = wave(30, seed=seed)
    padded = np.concatenate([np.repeat(pos[:1], before, 0), pos, np.repeat(pos[-1:], after, 0)])
    fixed = Normalization(yaw='none')
    np.testing.assert_allclose(trajectory_features([padded], normalization=fixed),
                               trajectory_features([pos], normalization=fixed), atol=1e-6)
    # the default yaw is a robust average over all frames, which the rest frames join: the
    # vector turns by about a degree (first-to-last spreading moved joints by up to 0.9 m)
    a, b = trajectory_features([padded])[0], trajectory_features([pos])[0]
    assert np.linalg.norm(a - b) <= 0.03 * np.linalg.norm(b)
    assert MOTION_TRIM > 0


@settings(max_examples=25, deadline=None)
@given(angle=st.floats(-np.pi, np.pi), dx=st.floats(-2, 2), dy=st.floats(-2, 2),
       dz=st.floats(-0.5, 0.5), seed=st.integers(0, 1000))
def test_invariant_to_yaw_rotation_and_translation(angle, dx, dy, dz, seed):
    pos = wave(30, seed=seed)
    moved = yaw_rotate(pos, angle, about=(0.3, -0.2)) + np.array([dx, dy, dz])
    np.testing.assert_allclose(trajectory_features([moved]), trajectory_features([pos]),
                               atol=1e-5)


@settings(max_examples=15, deadline=None)
@given(scale=st.floats(0.6, 1.5), seed=st.integers(0, 1000))
def test_invariant_to_body_size_under_size_normalisation(scale, seed):
    pos = wave(30, seed=seed)
    hips = pos[:, :1]
    bigger = (pos - hips) * scale + hips
    norm = Normalization(size='thesis')
    np.testing.assert_allclose(trajectory_features([bigger], normalization=norm),
                               trajectory_features([pos], normalization=norm), atol=1e-5)


def test_a_missing_layout_gives_zeros_and_a_dropout_the_last_seen_position():
    pos = wave(30, seed=1)
    pos[:, JOINT_INDEX['foot_left']] = np.nan             # a layout without that joint
    pos[10:13, JOINT_INDEX['hand_right']] = np.nan        # a three-frame dropout
    x = trajectory_features([pos], 16).reshape(2, 16, N_JOINTS, 3)
    assert np.isfinite(x).all()
    assert np.array_equal(x[:, :, JOINT_INDEX['foot_left']], np.zeros((2, 16, 3)))


def test_bad_input_is_refused_with_what_was_wrong():
    with pytest.raises(ValueError, match=r'sequence 1: positions must have shape'):
        trajectory_features([wave(10), np.zeros((0, N_JOINTS, 3))], 8)
    with pytest.raises(ConfigError, match='trajectory_steps must be 0'):
        OfflineRecognizer(trajectory_steps=1).make_featurizer()
    with pytest.raises(ConfigError, match='trajectory_trim must be in'):
        OfflineRecognizer(trajectory_steps=8, trajectory_trim=0.5).make_featurizer()


# --------------------------------------------------------------------------- late fusion

def _samples(n: int = 12) -> list[Sample]:
    return speed_samples(n)


def _fit(steps: int, classifier: str = 'svm') -> OfflineRecognizer:
    return OfflineRecognizer(MHSTPConfig(), reducer='pca', n_components=5,
                             classifier=classifier, trajectory_steps=steps,
                             trajectory_components=4).fit(_samples())


@pytest.mark.parametrize('classifier', ['svm', 'cosine'])
def test_fused_scores_are_the_sum_of_both_views(classifier):
    m = _fit(8, classifier)
    x = m.features(_samples())
    assert x.shape[1] == m.featurizer_.n_mhstp_features + n_trajectory_features(8)
    s_main = m.classifier_.class_scores(m.reducer_.transform(m.mhstp_part(x)))
    s_traj = m.trajectory_classifier_.class_scores(
        m.trajectory_reducer_.transform(m.trajectory_part(x)))
    np.testing.assert_allclose(m.scores_features(x), s_main + s_traj)
    assert np.array_equal(m.predict_features(x), m.classes_[np.argmax(s_main + s_traj, 1)])
    p = m.predict_proba_features(x)
    np.testing.assert_allclose(p.sum(axis=1), 1.0)
    assert np.array_equal(np.argmax(p, 1), np.argmax(s_main + s_traj, 1))
    assert m.fusion_temperature_ > 0
    # the validation-free path of the online stage 2 gives the same, and checks the width
    z, zt, zk, _ = m.reduce_views(x)
    assert zk is None                                  # no kinematics view
    np.testing.assert_allclose(z, m.reducer_.transform(m.mhstp_part(x)))
    np.testing.assert_allclose(m.proba_reduced(z, zt), p)
    with pytest.raises(ConfigError, match='features must have shape'):
        m.reduce_views(x[:, :-1])
    with pytest.raises(ConfigError, match='features must have shape'):
        m.fit_features(x[:, :-1], m.predict_features(x))


def test_the_mhstp_view_is_unchanged_by_the_trajectory_view():
    plain, fused = _fit(0), _fit(8)
    x_plain, x_fused = plain.features(_samples()), fused.features(_samples())
    assert np.array_equal(fused.mhstp_part(x_fused), x_plain)
    # reduce() (e.g. the online novelty familiarity) works in the MH-STP view only
    np.testing.assert_allclose(fused.reduce(x_fused), plain.reduce(x_plain))


def test_fused_model_round_trips_and_refuses_a_damaged_file(tmp_path):
    m = _fit(8)
    path = m.save(tmp_path / 'fused.npz')
    back = OfflineRecognizer.load(path)
    assert back.trajectory_steps == 8 and back.trajectory_components == 4
    assert back.trajectory_trim == m.trajectory_trim == MOTION_TRIM
    np.testing.assert_allclose(back.predict_proba(_samples()), m.predict_proba(_samples()))
    with np.load(path, allow_pickle=False) as npz:
        data = {k: npz[k] for k in npz.files}
    for drop in ('fusion_temperature_', 'trajreducer_offset_', 'trajreducer_support_mask_'):
        broken = {k: v for k, v in data.items() if k != drop}
        np.savez(tmp_path / 'broken.npz', **broken)
        with pytest.raises(ModelError, match='broken.npz'):
            OfflineRecognizer.load(tmp_path / 'broken.npz')
    meta = json.loads(str(data['__meta__']))
    meta['trajectory_steps'] = 12                          # arrays built for 8 steps
    np.savez(tmp_path / 'steps.npz', **{**data, '__meta__': np.array(json.dumps(meta))})
    with pytest.raises(ModelError, match='reducer expects 960 features, the view has 1440'):
        OfflineRecognizer.load(tmp_path / 'steps.npz')


def test_online_config_trajectory_defaults_refusal_and_validation():
    assert OnlineConfig().stage2.trajectory == TrajectoryConfig(True, 16, 40)
    # a saved config without the view's fields is refused, not read as "view off"
    old = OnlineConfig().to_dict()
    del old['stage2']['trajectory']['steps'], old['stage2']['trajectory']['n_components']
    with pytest.raises(ConfigError, match=r'lacks stage2\.trajectory\.steps, '
                                          r'stage2\.trajectory\.n_components'):
        OnlineConfig.from_dict(old)
    with pytest.raises(ConfigError, match=r'stage2\.trajectory\.steps=1: must be an integer '
                                          r'>= 2'):
        OnlineConfig(stage2=Stage2Config(trajectory=TrajectoryConfig(steps=1))).validate()
    with pytest.raises(ConfigError, match=r'stage2\.trajectory\.n_components=0: must be an '
                                          r'integer >= 1'):
        OnlineConfig(stage2=Stage2Config(trajectory=TrajectoryConfig(n_components=0))).validate()
    with pytest.raises(ConfigError, match=r'stage2\.trajectory must be a TrajectoryConfig'):
        OnlineConfig(stage2=Stage2Config(trajectory=16)).validate()
