"""Arm-kinematics view: features, invariances, fusion, model files (SYNTHETIC data).

Real-data effect: docs/offline.md (``scripts/explore_kinematics.py``, inner folds of the
training subjects) and the online regression floors (the batch stage 2 has it on).
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from _mhstp_synth import REST, speed_samples, wave, yaw_rotate
from _views import kinematics_features
from hypothesis import given, settings
from hypothesis import strategies as st

from mhstp_ros.core.mhstp import MHSTPConfig
from mhstp_ros.core.skeleton import JOINT_INDEX, N_JOINTS
from mhstp_ros.errors import ModelError
from mhstp_ros.features.kinematics import (
    ARM_JOINTS,
    N_KINEMATICS_FEATURES,
    kinematics_vector,
)
from mhstp_ros.learn.reduction import standardized_pca
from mhstp_ros.offline.recognizer import OfflineRecognizer

HAND = ARM_JOINTS.index(JOINT_INDEX['hand_right'])


def _blocks(v: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per arm joint: velocity-covariance (A, 6), log energy (A,), rotation (A, 3)."""
    per = v[:len(ARM_JOINTS) * 10].reshape(len(ARM_JOINTS), 10)
    return per[:, :6], per[:, 6], per[:, 7:]


def _oscillate(axis: int, n: int = 60, seed: int = 0) -> np.ndarray:
    """SYNTHETIC body facing -x (as _mhstp_synth.wave) whose right hand oscillates along one
    body axis (0 forward, 1 lateral, 2 up), elbow and wrist following at half amplitude."""
    rng = np.random.default_rng(seed)
    pos = np.repeat(REST[None], n, axis=0).copy()
    t = np.arange(n) / 15.0
    for name, amp in (('elbow_right', 0.05), ('wrist_right', 0.1), ('hand_right', 0.15)):
        j = JOINT_INDEX[name]
        pos[:, j, 2] += 0.5                                   # arm raised in front
        pos[:, j, 0] += 0.3
        pos[:, j, axis] += amp * np.sin(2 * np.pi * 1.5 * t)
    pos += rng.normal(scale=0.003, size=pos.shape)
    pos[..., :2] *= -1.0
    return pos + np.array([2.5, 0.1, 1.0])


def test_shape_and_finite_values():
    x = kinematics_features([wave(30), wave(45, seed=3)])
    assert x.shape == (2, N_KINEMATICS_FEATURES) and x.dtype == np.float32
    assert np.isfinite(x).all()
    cov, _, _ = _blocks(kinematics_features([wave(30)])[0])
    # each joint's covariance is divided by its trace: the diagonal sums to 1
    np.testing.assert_allclose(cov[:, [0, 3, 5]].sum(axis=1), 1.0, atol=1e-5)


def test_time_reversal_flips_the_rotation_sense_and_keeps_the_rest():
    # a circle drawn the other way round: same places, same speeds, opposite rotation
    pos = wave(40, seed=2)
    a = kinematics_features([pos])[0]
    b = kinematics_features([pos[::-1]])[0]
    ca, ea, ra = _blocks(a)
    cb, eb, rb = _blocks(b)
    np.testing.assert_allclose(cb, ca, atol=1e-5)
    np.testing.assert_allclose(eb, ea, atol=1e-4)
    np.testing.assert_allclose(rb, -ra, atol=1e-5)
    np.testing.assert_allclose(b[-4:], a[-4:], atol=1e-5)


def _circle(sense: float, n: int = 60) -> np.ndarray:
    """SYNTHETIC body facing -x drawing a 15 cm circle with the right hand in its frontal
    plane, clockwise or counter-clockwise (``sense`` +1 / -1), two turns."""
    pos = np.repeat(REST[None], n, axis=0).copy()
    a = sense * np.linspace(0.0, 4 * np.pi, n)
    for name, r in (('wrist_right', 0.1), ('hand_right', 0.15)):
        j = JOINT_INDEX[name]
        pos[:, j] += np.array([0.3, 0.0, 0.5])
        pos[:, j, 1] += r * np.cos(a)
        pos[:, j, 2] += r * np.sin(a)
    pos[..., :2] *= -1.0
    return pos + np.array([2.5, 0.1, 1.0])


def test_the_sense_of_a_circle_is_the_sign_of_its_rotation_feature():
    _, _, cw = _blocks(kinematics_features([_circle(1.0)])[0])
    _, _, ccw = _blocks(kinematics_features([_circle(-1.0)])[0])
    k = int(np.argmax(np.abs(cw[HAND])))
    # one plane carries the rotation (metres: about the radius, after size normalisation)
    assert abs(cw[HAND, k]) > 0.02
    assert abs(cw[HAND, k]) > 2 * np.delete(np.abs(cw[HAND]), k).max()
    assert np.sign(cw[HAND, k]) == -np.sign(ccw[HAND, k])
    np.testing.assert_allclose(ccw[HAND], -cw[HAND], atol=1e-3)


def test_the_axis_of_an_oscillation_is_what_tells_a_wave_from_a_knock():
    diag = [0, 3, 5]
    lateral, _, _ = _blocks(kinematics_features([_oscillate(1)])[0])
    forward, _, _ = _blocks(kinematics_features([_oscillate(0)])[0])
    assert np.argmax(lateral[HAND, diag]) != np.argmax(forward[HAND, diag])
    assert lateral[HAND, diag].max() > 0.9 and forward[HAND, diag].max() > 0.9


@settings(max_examples=20, deadline=None)
@given(angle=st.floats(-np.pi, np.pi), dx=st.floats(-2, 2), dy=st.floats(-2, 2),
       dz=st.floats(-0.5, 0.5), seed=st.integers(0, 1000))
def test_invariant_to_yaw_rotation_and_translation(angle, dx, dy, dz, seed):
    pos = wave(30, seed=seed)
    moved = yaw_rotate(pos, angle, about=(0.3, -0.2)) + np.array([dx, dy, dz])
    np.testing.assert_allclose(kinematics_features([moved]), kinematics_features([pos]),
                               atol=2e-4)


def test_a_layout_without_wrists_is_a_constant_not_a_crash():
    pos = wave(30, seed=1)
    pos[:, [JOINT_INDEX['wrist_left'], JOINT_INDEX['wrist_right']]] = np.nan
    a, b = kinematics_features([pos, wave(35, seed=4) * np.nan + pos[:1].repeat(35, 0)])
    assert np.isfinite(a).all() and np.isfinite(b).all()
    with pytest.raises(ValueError, match=r'sequence 0: positions must have shape'):
        kinematics_features([np.zeros((0, N_JOINTS, 3))])
    # one still frame: no motion, no NaN
    assert np.isfinite(kinematics_vector(np.repeat(REST[None], 3, axis=0))).all()


def test_standardized_pca_is_pca_of_the_standardised_columns():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(40, 6)) * np.array([1e-3, 1.0, 50.0, 2.0, 0.1, 7.0])
    x[:, 4] = 3.0                                         # a constant column
    red = standardized_pca(x, 5)
    scale = x.std(axis=0)
    scale[4] = 1.0
    xs = (x - x.mean(axis=0)) / scale
    z = red.transform(x)
    # same distances as the standardised data (full rank on the 5 varying columns)
    d = np.linalg.norm(z[:, None] - z[None], axis=2)
    ds = np.linalg.norm(xs[:, None] - xs[None], axis=2)
    np.testing.assert_allclose(d, ds, atol=1e-8)


def _fit(**kw) -> OfflineRecognizer:
    return OfflineRecognizer(MHSTPConfig(), reducer='pca', n_components=5, classifier='svm',
                             kinematics=True, **kw).fit(speed_samples(12))


def test_fused_scores_add_the_kinematics_view():
    m = _fit(trajectory_steps=8, trajectory_components=4)
    x = m.features(speed_samples(12))
    f = m.featurizer_
    assert x.shape[1] == f.n_mhstp_features + f.n_trajectory_features + N_KINEMATICS_FEATURES
    np.testing.assert_allclose(m.kinematics_part(x),
                               kinematics_features([s.skeleton.positions
                                                    for s in speed_samples(12)],
                                                   bone_lengths=f.bone_lengths_), atol=1e-6)
    z, zt, zk, _ = m.reduce_views(x)
    s = (m.classifier_.class_scores(z) + m.trajectory_classifier_.class_scores(zt)
         + m.kinematics_classifier_.class_scores(zk))
    np.testing.assert_allclose(m.scores_features(x), s)
    p = m.predict_proba_features(x)
    np.testing.assert_allclose(p.sum(axis=1), 1.0)
    assert np.array_equal(np.argmax(p, 1), np.argmax(s, 1))
    # the kinematics view alone with the MH-STP one works too
    m2 = _fit()
    z, zt, zk, _ = m2.reduce_views(m2.features(speed_samples(12)))
    assert zt is None and zk is not None


def test_kinematics_model_round_trips_and_refuses_a_damaged_file(tmp_path):
    m = _fit()
    path = m.save(tmp_path / 'kin.npz')
    back = OfflineRecognizer.load(path)
    assert back.kinematics
    np.testing.assert_allclose(back.predict_proba(speed_samples(12)),
                               m.predict_proba(speed_samples(12)))
    with np.load(path, allow_pickle=False) as npz:
        data = {k: npz[k] for k in npz.files}
    for drop in ('fusion_temperature_', 'kinreducer_offset_', 'kinclassifier_coef_'):
        np.savez(tmp_path / 'broken.npz', **{k: v for k, v in data.items() if k != drop})
        with pytest.raises(ModelError, match='broken.npz'):
            OfflineRecognizer.load(tmp_path / 'broken.npz')
    # metadata without the 'kinematics' key (written by other code): refused, naming the
    # file and the key, never loaded with a guessed value
    plain = OfflineRecognizer(MHSTPConfig(), reducer='pca', n_components=5,
                              classifier='svm').fit(speed_samples(12))
    p2 = plain.save(tmp_path / 'plain.npz')
    with np.load(p2, allow_pickle=False) as npz:
        d2 = {k: npz[k] for k in npz.files}
    meta = json.loads(str(d2['__meta__']))
    del meta['kinematics']
    d2['__meta__'] = np.array(json.dumps(meta))
    np.savez(tmp_path / 'old.npz', **d2)
    with pytest.raises(ModelError, match=r"old.npz: model metadata lacks 'kinematics'"):
        OfflineRecognizer.load(tmp_path / 'old.npz')
