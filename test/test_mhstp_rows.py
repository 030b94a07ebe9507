"""The feature rows of many sequences at once equal each sequence's own full MH-STP.

:func:`mhstp_ros.core.mhstp.mhstp_features` computes all rows together
(:mod:`mhstp_ros.core.mhstp_rows`); :func:`~mhstp_ros.core.mhstp.full_mhstp` is the
one-sequence reference. Rows are compared exactly: the values are whole frames of motion
history scaled by the same float32 operations. Sequences: SYNTHETIC waves of every length
(shorter than the time segments, one frame), with missing joints and teleporting limbs,
15-joint NiTE layouts mixed in (a different point layout in the same batch), and real clips.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from _mhstp_synth import wave

from mhstp_ros.core.mhstp import (
    MHSTPConfig,
    Normalization,
    arm_grid,
    direction_grid,
    full_mhstp,
    learn_bone_lengths,
    mhstp_features,
    normalized_sequence,
)
from mhstp_ros.core.mhstp_rows import mhstp_rows
from mhstp_ros.core.skeleton import JOINT_INDEX, N_JOINTS, NITE_TO_CANONICAL

_NOT_NITE = [j for j in range(N_JOINTS)
             if j not in {JOINT_INDEX[c] for c in NITE_TO_CANONICAL.values()}]


def sequences(seed: int) -> list[np.ndarray]:
    """SYNTHETIC sequences of many lengths and layouts, with gaps and glitches."""
    rng = np.random.default_rng(seed)
    out = []
    for k, n in enumerate((1, 2, 3, 7, 40, 65, 120, 33)):
        pos = wave(n, seed=seed * 10 + k, speed=rng.uniform(0.5, 2.5))
        if n > 5:
            pos[rng.integers(n), rng.integers(N_JOINTS)] = np.nan
            pos[rng.integers(n):, rng.integers(N_JOINTS)] = np.nan     # lost for good
            pos[rng.integers(n), JOINT_INDEX['hand_right']] += 1.2     # a teleporting hand
        if k % 3 == 1:
            pos[:, _NOT_NITE] = np.nan                                  # NiTE layout
        out.append(pos)
    return out


GRIDS = [
    MHSTPConfig(),
    MHSTPConfig(cells=(8, 6, 9), segments=5, soft=0.6),
    MHSTPConfig(noise_p=3, spacing=0.03, segments=2),
    MHSTPConfig(history='per_segment', delay=7, segments=4),
    MHSTPConfig(interframe=False, clip_outside=True, extent=1.0),
    MHSTPConfig(interframe_step=0.01, max_substeps=3, z_offset=0.2),
    arm_grid(MHSTPConfig(soft=0.6)),
    direction_grid(),
    replace(direction_grid(), soft=0.5, min_step=0.0, joints=None),
    MHSTPConfig(normalization=Normalization(size='none', yaw='first', location='mean')),
]


@pytest.mark.parametrize('chunk_points', [None, 10 ** 6], ids=['default', 'one-chunk'])
@pytest.mark.parametrize('config', GRIDS, ids=range(len(GRIDS)))
def test_rows_equal_each_sequences_full_mhstp(config, chunk_points, monkeypatch):
    import mhstp_ros.core.mhstp_rows as rows_module

    if chunk_points is not None:                     # every sequence in one chunk
        monkeypatch.setattr(rows_module, '_CHUNK_POINTS', chunk_points)
        monkeypatch.setattr(rows_module, '_CHUNK_ENTRIES', 10 ** 9)
    seqs = sequences(0) + sequences(1)
    lengths = learn_bone_lengths(seqs)
    rows = mhstp_features(seqs, config, lengths)
    assert rows.dtype == np.float32 and rows.shape == (len(seqs), config.n_features)
    for row, pos in zip(rows, seqs, strict=True):
        np.testing.assert_array_equal(row, full_mhstp(pos, config, bone_lengths=lengths).ravel())
    assert (rows > 0).any(axis=1).sum() >= len(seqs) // 2        # not a test of empty rows


def test_rows_from_given_normalised_sequences_and_small_chunks(monkeypatch):
    import mhstp_ros.core.mhstp_rows as rows_module

    seqs = sequences(2)
    config = arm_grid(MHSTPConfig(soft=0.6))
    norms = [normalized_sequence(p, config) for p in seqs]
    whole = mhstp_features(seqs, config, normalized=norms)
    monkeypatch.setattr(rows_module, '_CHUNK_POINTS', 10)           # one sequence a chunk
    out = np.full_like(whole, -1.0)
    mhstp_rows(seqs, config, None, normalized=norms, out=out)
    np.testing.assert_array_equal(out, whole)
    for n, p in zip(norms, seqs, strict=True):                       # inputs left alone
        np.testing.assert_array_equal(n, normalized_sequence(p, config))
    with pytest.raises(ValueError, match='float32'):
        mhstp_features(seqs, config, out=np.zeros(whole.shape))


def test_rows_equal_full_mhstp_on_real_clips(datasets):
    from mhstp_ros.features.augmentation import augment_sequence
    from mhstp_ros.io.datasets import load_dataset

    for spec, folder in (('kard', 'KARD'), ('msr3d', 'MSRAction3D')):
        samples = load_dataset(f'{spec}:{datasets / folder}').samples[::97][:8]
        seqs = [s.segment().positions for s in samples]
        seqs += augment_sequence(seqs[0])
        lengths = learn_bone_lengths(seqs)
        for config in (GRIDS[1], GRIDS[6], GRIDS[7]):
            rows = mhstp_features(seqs, config, lengths)
            for row, pos in zip(rows, seqs, strict=True):
                np.testing.assert_array_equal(
                    row, full_mhstp(pos, config, bone_lengths=lengths).ravel())
