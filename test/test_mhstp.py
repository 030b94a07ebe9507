"""MH-STP grid, motion-history update, short MH-STPs and superposition (thesis 4.1, 4.4)."""

from __future__ import annotations

import numpy as np
import pytest
from _mhstp_synth import wave

from mhstp_ros.errors import ConfigError
from mhstp_ros.mhstp import (
    MHSTPConfig,
    full_mhstp,
    mhi_from_touches,
    mhstp_features,
    raw_mhstp,
    scale_values,
    segment_bounds,
)
from mhstp_ros.normalization import Normalization

NO_NORM = Normalization(location='none', yaw='none', size='none')


def test_full_mhstp_shape_range_and_dtype():
    m = full_mhstp(wave(45))
    assert m.shape == (3, 10, 10, 10)
    assert m.dtype == np.float32
    assert m.min() >= 0.0 and m.max() == pytest.approx(1.0)
    # a whole body touches many cells in every segment, far from all of them
    touched = (m > 0).sum(axis=(1, 2, 3))
    assert np.all(touched > 30) and np.all(touched < 400)


@pytest.mark.parametrize('cells', [10, 20, 30])
def test_grid_sizes(cells):
    m = full_mhstp(wave(30), MHSTPConfig(cells=cells))
    assert m.shape == (3, cells, cells, cells)
    assert (m > 0).any()


def test_features_rows_are_flattened_mhstps():
    seqs = [wave(30, seed=1), wave(50, seed=2)]
    feats = mhstp_features(seqs)
    assert feats.shape == (2, 3000) and feats.dtype == np.float32
    np.testing.assert_array_equal(feats[1], full_mhstp(seqs[1]).ravel())


def test_mhi_update_values():
    # one cell touched at frames 0 and 3, another at frame 5, 8 frames, one segment
    frames = np.array([0, 3, 5])
    cells = np.array([0, 0, 1])
    raw = mhi_from_touches(frames, cells, segment_bounds(8, 1), 3, delay=100)
    np.testing.assert_array_equal(raw, [[96, 98, 0]])
    # delay shorter than the age: decays to 0 and stays there
    raw = mhi_from_touches(frames, cells, segment_bounds(8, 1), 3, delay=3)
    np.testing.assert_array_equal(raw, [[0, 1, 0]])


def test_continuous_vs_per_segment_history():
    frames = np.array([0, 4])
    cells = np.array([0, 1])
    bounds = segment_bounds(6, 2)  # [0, 3) [3, 6)
    cont = mhi_from_touches(frames, cells, bounds, 2, 100, 'continuous')
    per = mhi_from_touches(frames, cells, bounds, 2, 100, 'per_segment')
    np.testing.assert_array_equal(cont, [[98, 0], [95, 99]])
    np.testing.assert_array_equal(per, [[98, 0], [0, 99]])


def test_scale_values_keeps_oldest_cell_nonzero():
    raw = np.array([0, 90, 95, 100], dtype=np.float32)
    out = scale_values(raw)
    assert out[0] == 0 and out[3] == 1
    assert 0 < out[1] < out[2] < 1
    np.testing.assert_allclose(out[1], 1 / 11)
    assert not scale_values(np.zeros(4)).any()


def test_noise_parameter_needs_more_points():
    pos = wave(20)
    loose = raw_mhstp(pos, MHSTPConfig(noise_p=1))
    strict = raw_mhstp(pos, MHSTPConfig(noise_p=8))
    assert (strict > 0).sum() < (loose > 0).sum()
    assert np.all((strict > 0) <= (loose > 0))


def test_interframe_interpolation_fills_more_cells():
    pos = wave(30, speed=2.0)
    cfg = MHSTPConfig(cells=20)
    with_i = raw_mhstp(pos, cfg)
    without = raw_mhstp(pos, MHSTPConfig(cells=20, interframe=False))
    assert (with_i > 0).sum() > (without > 0).sum()


def test_missing_frames_and_joints_are_skipped():
    pos = wave(30)
    pos[5] = np.nan                      # whole frame lost
    pos[10:, 7] = np.nan                 # left hand lost
    m = full_mhstp(pos)
    assert np.isfinite(m).all() and (m > 0).any()
    assert full_mhstp(np.full((10, 20, 3), np.nan)).sum() == 0


def test_invalid_config_names_the_parameter():
    with pytest.raises(ConfigError, match='history'):
        full_mhstp(wave(10), MHSTPConfig(history='forever'))
    with pytest.raises(ConfigError, match='facing_method'):
        full_mhstp(wave(10), MHSTPConfig(normalization=Normalization(facing_method=4)))


def test_config_dict_roundtrip():
    cfg = MHSTPConfig(cells=(10, 12, 14), noise_p=2, normalization=Normalization(yaw='first'))
    assert MHSTPConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(ConfigError):
        MHSTPConfig.from_dict({'cellz': 10})
