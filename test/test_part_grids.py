"""Joint-subset MH-STPs (the arm grid), stacked feature blocks and training augmentation."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from _mhstp_synth import speed_samples, wave

from mhstp_ros.core.mhstp import (
    ARM_JOINTS,
    MHSTPConfig,
    MHSTPStream,
    arm_grid,
    cell_indices,
    raw_mhstp,
    short_mhstps,
)
from mhstp_ros.core.normalization import Normalization, normalize
from mhstp_ros.core.skeleton import JOINT_INDEX, Dataset, Sample
from mhstp_ros.errors import ConfigError, ModelError
from mhstp_ros.features.augmentation import augment_sequence, time_warp
from mhstp_ros.features.featurizer import MHSTPFeaturizer

NO_NORM = Normalization(location='none', yaw='none', size='none')


def test_joint_subset_equals_masking_after_normalisation():
    # The subset grid must be the MH-STP of the normalised skeleton with the other joints
    # removed (normalising the arms alone would lose the hip centre and the facing).
    pos = wave(40)
    cfg = arm_grid(MHSTPConfig(cells=10))
    norm = normalize(pos, cfg.normalization)
    masked = np.full_like(norm, np.nan)
    keep = [JOINT_INDEX[j] for j in ARM_JOINTS]
    masked[:, keep] = norm[:, keep]
    expect = raw_mhstp(masked, dataclasses.replace(cfg, joints=None, normalization=NO_NORM))
    np.testing.assert_array_equal(raw_mhstp(pos, cfg), expect)


def test_single_joint_grid_touches_only_that_joints_cells():
    pos = wave(30)
    pos = pos - pos[:, [JOINT_INDEX['hip_center']]]   # into the cube, no normalisation
    cfg = MHSTPConfig(cells=10, segments=1, joints=('hand_right',), interframe=False,
                      normalization=NO_NORM)
    raw = raw_mhstp(pos, cfg)[0]
    cells, _ = cell_indices(pos[:, JOINT_INDEX['hand_right']], cfg)
    touched = np.flatnonzero(raw.ravel() > 0)
    np.testing.assert_array_equal(touched, np.unique(cells))
    # the whole body touches strictly more
    body = raw_mhstp(pos, dataclasses.replace(cfg, joints=None))[0]
    assert (body > 0).sum() > touched.size


def test_stream_with_joint_subset_equals_batch_short_mhstps():
    pos = wave(42, speed=1.5)
    cfg = dataclasses.replace(arm_grid(MHSTPConfig(cells=10)), segments=1,
                              normalization=Normalization(yaw='first'))
    st = MHSTPStream(cfg, 5)
    outs = [o for o in (st.push(i / 15.0, p) for i, p in enumerate(pos)) if o is not None]
    np.testing.assert_array_equal(np.stack([o.raw for o in outs]), short_mhstps(pos, cfg, 5))


def test_joint_subset_validation_and_roundtrip():
    cfg = arm_grid(MHSTPConfig(soft=0.6))
    assert cfg.shape == (20, 20, 20) and cfg.segments == 5 and cfg.soft == 0.6
    assert MHSTPConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(ConfigError, match=r"unknown joint name\(s\) \['hand_middle'\]"):
        MHSTPConfig(joints=('hand_left', 'hand_middle')).validate()
    with pytest.raises(ConfigError, match='non-empty list'):
        MHSTPConfig(joints='hand_left').validate()
    with pytest.raises(ConfigError, match='non-empty list'):
        MHSTPConfig(joints=()).validate()


def _samples(n: int = 6) -> list[Sample]:
    return speed_samples(n)


def test_stacked_blocks_are_each_unit_norm():
    feat = MHSTPFeaturizer(MHSTPConfig(), extra_grids=(arm_grid(MHSTPConfig()),)).fit(
        _samples())
    x = feat.transform(_samples())
    n_body = MHSTPConfig().n_features
    assert x.shape == (6, n_body + arm_grid(MHSTPConfig()).n_features) == (6, feat.n_features)
    np.testing.assert_allclose(np.linalg.norm(x[:, :n_body], axis=1), 1.0, rtol=1e-5)
    np.testing.assert_allclose(np.linalg.norm(x[:, n_body:], axis=1), 1.0, rtol=1e-5)
    # a single grid keeps the thesis' [0, 1] values
    single = MHSTPFeaturizer(MHSTPConfig()).fit(_samples()).transform(_samples())
    assert single.max() == pytest.approx(1.0)


def test_grids_sharing_a_normalisation_equal_each_grid_on_its_own():
    # the featurizer normalises a sequence once for the grids and views that share the
    # normalisation; the reference computes every grid from the raw positions
    from mhstp_ros.core.mhstp import direction_grid, mhstp_features
    from mhstp_ros.features.trajectory import normalized_sequences, trajectory_vector
    cfg = MHSTPConfig()
    extra = (arm_grid(cfg), direction_grid(cfg),
             dataclasses.replace(arm_grid(cfg), normalization=NO_NORM))
    feat = MHSTPFeaturizer(cfg, extra_grids=extra, trajectory_steps=6).fit(_samples())
    x = feat.transform(_samples())
    positions = [s.segment().positions for s in _samples()]
    blocks = [mhstp_features(positions, g, bone_lengths=feat.bone_lengths_)
              for g in feat.grids]
    blocks = [b / np.maximum(np.linalg.norm(b, axis=1, keepdims=True), 1e-12) for b in blocks]
    traj = [trajectory_vector(n, 6, feat.trajectory_trim) for n in
            normalized_sequences(positions, cfg.normalization, feat.bone_lengths_)]
    np.testing.assert_allclose(x[:, :feat.n_mhstp_features], np.hstack(blocks), rtol=1e-6,
                               atol=1e-7)
    np.testing.assert_allclose(x[:, feat.columns('trajectory')], np.array(traj), rtol=1e-6,
                               atol=1e-6)
    assert x[:, feat.n_mhstp_features - extra[-1].n_features:].any()


def test_augmentation_variants():
    pos = wave(40)
    pos[3, JOINT_INDEX['head']] = np.nan
    out = augment_sequence(pos)
    assert [len(v) for v in out] == [40, 40, 32, 50, 32]
    # turns keep the height and the distances from the vertical axis
    np.testing.assert_allclose(out[0][..., 2], pos[..., 2])
    np.testing.assert_allclose(np.hypot(out[1][..., 0], out[1][..., 1]),
                               np.hypot(pos[..., 0], pos[..., 1]))
    # a warp keeps both end frames exactly; the missing head stays missing (NaN, never a
    # zero-filled blend) where it was interpolated from, every other joint stays finite
    head = JOINT_INDEX['head']
    others = np.arange(pos.shape[1]) != head
    for v in out[2:4]:
        np.testing.assert_array_equal(v[[0, -1]], pos[[0, -1]])
        assert np.isnan(v[:, head]).any() and np.isfinite(v[:, head]).sum() >= len(v) - 3
        assert np.isfinite(v[:, others]).all()
    assert np.isnan(time_warp(pos, 1.0)[3, head]).all()
    np.testing.assert_array_equal(out[4], pos[4:36])
    assert augment_sequence(pos[:5]) == []
    with pytest.raises(ConfigError, match='crop'):
        augment_sequence(pos, crop=0.3)
    with pytest.raises(ConfigError, match='factor'):
        time_warp(pos, 0.0)


def test_augmented_training_rows_point_at_their_source():
    samples = _samples()
    feat = MHSTPFeaturizer(MHSTPConfig(), augment=True).fit(samples)
    x, source = feat.transform_train(samples)
    assert x.shape == (6 * 6, feat.n_features)
    np.testing.assert_array_equal(source[:6], np.arange(6))
    np.testing.assert_array_equal(np.bincount(source), np.full(6, 6))
    np.testing.assert_array_equal(x[:6], feat.transform(samples))
    # without augmentation transform_train is transform
    plain = MHSTPFeaturizer(MHSTPConfig()).fit(samples)
    x2, src2 = plain.transform_train(samples)
    np.testing.assert_array_equal(x2, plain.transform(samples))
    np.testing.assert_array_equal(src2, np.arange(6))


def test_offline_model_with_arm_grid_and_augmentation_roundtrip(tmp_path):
    from mhstp_ros.offline.recognizer import OfflineRecognizer
    samples = _samples()
    model = OfflineRecognizer(MHSTPConfig(), reducer='pca', n_components=5, classifier='svm',
                              extra_grids=(arm_grid(MHSTPConfig()),), augment=True).fit(samples)
    assert model.reducer_.n_features_in_ == model.featurizer_.n_features
    path = model.save(tmp_path / 'm.npz')
    again = OfflineRecognizer.load(path)
    assert again.extra_grids == model.extra_grids and again.augment
    np.testing.assert_array_equal(again.predict(samples), model.predict(samples))
    np.testing.assert_allclose(again.predict_proba(samples), model.predict_proba(samples))


def test_offline_model_refuses_arrays_that_do_not_fit_its_grids(tmp_path):
    from mhstp_ros.io.model_files import load_model, save_model
    from mhstp_ros.offline.recognizer import MODEL_KIND, OfflineRecognizer
    model = OfflineRecognizer(MHSTPConfig(), reducer='pca', n_components=3,
                              extra_grids=(arm_grid(MHSTPConfig()),)).fit(_samples())
    arrays, meta = load_model(model.save(tmp_path / 'm.npz'), MODEL_KIND)
    meta['extra_grids'] = []          # metadata says one grid, arrays were fitted on two
    path = save_model(tmp_path / 'bad.npz', arrays, meta)
    with pytest.raises(ModelError, match='features but the grids have 3000'):
        OfflineRecognizer.load(path)


def test_eval_offline_cli_with_arm_grid(tmp_path, capsys):
    # SYNTHETIC skeleton-csv dataset (3 subjects, 2 speeds): the options are wired through
    import json

    from mhstp_ros.cli.main import main
    from mhstp_ros.io.datasets import write_skeleton_csv
    samples = _samples(12)
    for i, s in enumerate(samples):
        s.subject = str(i % 4 + 1)
    root = tmp_path / 'ds'
    write_skeleton_csv(Dataset('synthetic', samples), root)
    out = tmp_path / 'r.json'
    rc = main(['eval', 'offline', '--dataset', str(root), '--protocol', 'cross-subject',
               '--preset', 'thesis', '--set', 'arm_grid.enabled=true', 'arm_grid.cells=10',
               '--set', 'augmentation.enabled=true', 'reduction.n_components=4', '--quiet',
               '--json', str(out)])
    assert rc == 0
    assert '+ arm grid 10x10x10x5 + augmented training' in capsys.readouterr().out
    doc = json.loads(out.read_text())
    cfg = doc['params']['config']
    assert doc['params']['preset'] == 'thesis' and cfg['augmentation']['enabled'] is True
    assert cfg['arm_grid'] == {'enabled': True, 'cells': 10, 'segments': 5}
    assert cfg['reduction']['n_components'] == 4 and not cfg['frames']['enabled']
    assert doc['results'][0]['n_test'] == 6


def test_eval_offline_sweep_fits_every_model_on_shared_features(tmp_path, capsys,
                                                                 monkeypatch):
    # SYNTHETIC skeleton-csv dataset: one row per grid setting, one column per model, and
    # the features of a grid are computed once per split for all its models
    import json

    from mhstp_ros.cli.main import main
    from mhstp_ros.io.datasets import write_skeleton_csv
    samples = _samples(12)
    for i, s in enumerate(samples):
        s.subject = str(i % 4 + 1)
    root = tmp_path / 'ds'
    write_skeleton_csv(Dataset('synthetic', samples), root)
    fits = []
    original = MHSTPFeaturizer.fit
    monkeypatch.setattr(MHSTPFeaturizer, 'fit',
                        lambda self, s: fits.append(self.config.shape) or original(self, s))
    out = tmp_path / 'sweep.json'
    rc = main(['eval', 'offline', '--dataset', str(root), '--protocol', 'cross-subject',
               '--preset', 'thesis', '--set', 'reduction.n_components=4', '--quiet',
               '--sweep', 'grid.cells=4,5', 'classifier.kind=cosine,svm', '--json', str(out)])
    assert rc == 0
    text = capsys.readouterr().out
    assert 'kind=cosine' in text and 'grid.cells=5' in text
    assert fits == [(4, 4, 4), (5, 5, 5)]
    runs = json.loads(out.read_text())['runs']
    assert [(r['features'], r['model']) for r in runs] == [
        ('grid.cells=4', 'kind=cosine'), ('grid.cells=4', 'kind=svm'),
        ('grid.cells=5', 'kind=cosine'), ('grid.cells=5', 'kind=svm')]
    assert [r['config']['classifier']['kind'] for r in runs] == ['cosine', 'svm'] * 2
    assert all(r['results'][0]['n_test'] == 6 for r in runs)
    assert main(['eval', 'offline', '--dataset', str(root), '--sweep', 'grid.cellz=4']) == 2
    assert 'unknown key grid.cellz' in capsys.readouterr().err
