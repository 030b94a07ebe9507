"""The batch window engine equals the frame-by-frame engine (property tests).

:meth:`WindowStage.sample_windows` computes all short windows of a recording at once
(:mod:`mhstp_ros.core.batch_windows`); :meth:`WindowStage.stream_windows` pushes the frames
one by one through the live engine. Both must give the same windows: raw grids are whole
frames of motion history, compared exactly. Sequences: SYNTHETIC waving bodies made messy
(a turning, walking person; joint dropouts short and long; all-NaN, NaN-time, repeated and
backwards frames; dropped frames, gaps that stop the inter-frame sweep and gaps that reset;
15-joint NiTE layouts), and real recordings of three datasets.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from _mhstp_synth import wave, yaw_rotate

from mhstp_ros.core.batch_windows import accepted_frames, window_spans
from mhstp_ros.core.mhstp import MHSTPConfig, Normalization
from mhstp_ros.core.skeleton import JOINT_INDEX, N_JOINTS, NITE_TO_CANONICAL
from mhstp_ros.online.config import WindowConfig
from mhstp_ros.online.windows import WindowStage

_NITE = sorted(JOINT_INDEX[c] for c in NITE_TO_CANONICAL.values())
_NOT_NITE = [j for j in range(N_JOINTS) if j not in _NITE]


def messy(seed: int, n: int = 160, nite: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """SYNTHETIC (F,) times and (F, 20, 3) joints with every kind of trouble a recording has."""
    rng = np.random.default_rng(seed)
    pos = wave(n, seed=seed, speed=rng.uniform(0.5, 2.0))
    turn = np.cumsum(rng.normal(scale=0.04, size=n))           # the person turns and walks
    for f in range(n):
        pos[f] = yaw_rotate(pos[f][None], turn[f], about=(2.5, 0.1))[0]
    pos[..., :2] += np.cumsum(rng.normal(scale=0.01, size=(n, 2)), axis=0)[:, None]
    dt = np.full(n, 1 / 30)
    dt[rng.choice(n, 6, replace=False)] = rng.uniform(0.1, 0.45, 6)   # dropped frames
    dt[rng.choice(n, 2, replace=False)] = rng.uniform(0.55, 0.95, 2)  # no sweep, no reset
    dt[rng.choice(n, 1)] = 1.6                                         # a reset
    times = np.cumsum(dt)
    for _ in range(8):                                                  # joint dropouts
        j, f0 = rng.integers(N_JOINTS), rng.integers(n)
        pos[f0:f0 + rng.choice([1, 3, 12, 20, 40]), j] = np.nan
    pos[rng.choice(n, 3), rng.integers(N_JOINTS), rng.integers(3)] = np.nan   # one coordinate
    pos[rng.choice(n, 3)] = np.nan                                      # untracked frames
    times[rng.choice(n, 2)] = np.nan                                    # a bad stamp
    k = rng.integers(1, n, 3)
    times[k] = times[k - 1] - rng.choice([0.0, 0.02], 3)               # repeated / backwards
    if nite:
        pos[:, _NOT_NITE] = np.nan
    if rng.random() < 0.5:                                              # tracking starts late
        pos[:5] = np.nan
    return times, pos


def assert_same_windows(stage: WindowStage, times, positions) -> int:
    """Batch and streamed windows of one recording are the same; returns how many."""
    batch, b_bounds, b_rej = stage.sample_windows(times, positions)
    stream, s_bounds, s_rej = stage.stream_windows(times, positions)
    assert len(batch) == len(stream)
    assert b_rej == s_rej
    np.testing.assert_array_equal(b_bounds, s_bounds)
    for b, s in zip(batch, stream, strict=True):
        assert (b.body, b.t_start, b.t_end, b.n_frames, b.index) == \
            (s.body, s.t_start, s.t_end, s.n_frames, s.index)
        assert b.raw.dtype == s.raw.dtype and b.raw.shape == s.raw.shape
        np.testing.assert_array_equal(b.raw, s.raw)
        assert len(b.extra) == len(s.extra)
        for x, y in zip(b.extra, s.extra, strict=True):
            np.testing.assert_array_equal(x, y)
        if s.times is None:
            assert b.times is None and b.positions is None
        else:
            np.testing.assert_array_equal(b.times, s.times)
            np.testing.assert_array_equal(b.positions, s.positions)
    return len(batch)


def _stage(windows: dict | None = None, grid: dict | None = None, norm: dict | None = None,
           *, arm: bool = False, fit_on=None) -> WindowStage:
    wc = WindowConfig(**(windows or {}))
    cfg = MHSTPConfig(cells=wc.cells, **(grid or {}))
    cfg = replace(cfg, normalization=Normalization(**(norm or {})))
    stage = WindowStage(wc, cfg, arm_grid=arm, arm_cells=9, keep_frames=True)
    return stage.fit(fit_on if fit_on is not None else [wave(60, seed=9)])


#: One option changed at a time from a small default grid (12 cells), and a few together.
OPTIONS = [
    {},
    {'arm': True},
    {'windows': {'frames': 1}},
    {'windows': {'frames': 3, 'max_gap_s': 0.3}},
    {'windows': {'seconds': 1 / 6}},
    {'windows': {'seconds': 0.5, 'max_gap_s': 2.0}, 'arm': True},
    {'windows': {'seconds': 3.0, 'max_gap_s': 2.0}},      # capped at the builder's frames
    {'grid': {'noise_p': 2}},
    {'grid': {'interframe': False}},
    {'grid': {'interframe_step': 0.01, 'max_substeps': 4}},
    {'grid': {'clip_outside': True, 'extent': 1.2}},
    {'grid': {'z_offset': 0.3, 'spacing': 0.05}},
    {'grid': {'delay': 3}},
    {'grid': {'joints': ('hand_left', 'hand_right', 'head', 'hip_center')}},
    {'norm': {'location': 'first_frame'}},
    {'norm': {'location': 'mean', 'yaw': 'first'}},
    {'norm': {'location': 'none', 'yaw': 'none'}},
    {'norm': {'facing_method': 2}},
    {'norm': {'facing_method': 3}},
    {'norm': {'size': 'thesis', 'bridge': 0}},
    {'norm': {'size': 'none', 'bridge': 3}},
    {'windows': {'frames': 4, 'cells': 6, 'pool': 2}, 'grid': {'noise_p': 3},
     'norm': {'location': 'mean', 'facing_method': 3}, 'arm': True},
]


@pytest.mark.parametrize('options', OPTIONS, ids=lambda o: repr(o)[:60])
def test_batch_equals_stream_on_messy_sequences(options):
    stage = _stage(**options)
    total = 0
    for seed in range(4):
        total += assert_same_windows(stage, *messy(seed, nite=seed == 3))
    assert total > 0


def test_batch_equals_stream_for_learned_lengths_of_a_nite_layout():
    nite = [messy(s, nite=True)[1] for s in range(3)]
    stage = _stage(arm=True, fit_on=nite)
    assert np.isnan(stage.bone_lengths_).any()          # wrists / ankles never seen
    for seed in range(3, 6):
        assert assert_same_windows(stage, *messy(seed, nite=True)) > 0


def test_frame_checks_count_like_the_engine():
    times, pos = messy(1)
    stage = _stage()
    check = accepted_frames(times, pos, stage.config.max_gap_s)
    engine = stage.new_engine()
    stage.stream_windows(times, pos, engine)
    assert check.rejected == {k: engine.rejected[k] for k in check.rejected}
    assert int(check.accepted.sum()) == engine.accepted
    counted = stage.new_engine()
    stage.sample_windows(times, pos, counted)
    assert counted.rejected == engine.rejected and counted.accepted == engine.accepted


def test_time_mode_spans_close_like_the_engine():
    t = np.cumsum(np.random.default_rng(4).uniform(0.02, 0.3, 300))
    spans = window_spans(t, 5, 0.4, 2, 64)
    n = spans[:, 1] - spans[:, 0]
    span = t[spans[:, 1] - 1] - t[spans[:, 0]]
    assert np.all(n >= 2) and np.all(span >= 0.4 - 1e-9)
    before = t[spans[:, 1] - 2] - t[spans[:, 0]]        # one frame earlier it was open
    assert np.all((n == 2) | (before < 0.4 - 1e-9))
    np.testing.assert_array_equal(spans[1:, 0], spans[:-1, 1])
    assert window_spans(t[:3], 5, None, 2, 5).shape == (0, 2)


def test_recordings_the_batch_engine_does_not_take_are_streamed():
    times, pos = messy(2)
    pos[10, 3] = np.inf                                   # infinite coordinate: streamed
    stage = _stage()
    assert assert_same_windows(stage, times, pos) > 0
    ragged = [p for p in pos]
    ragged[7] = pos[7, :10]                               # a malformed frame: rejected
    wins, _, rejected = stage.sample_windows(times, ragged)
    assert wins and rejected > stage.sample_windows(times, pos)[2]


def _real_samples(datasets):
    from mhstp_ros.io.datasets import load_dataset

    out = []
    for spec, n in (('kard', 'KARD'), ('msr3d', 'MSRAction3D'), ('utd-mhad', 'UTD-MHAD')):
        ds = load_dataset(f'{spec}:{datasets / n}')
        out.append(ds.samples[::max(1, len(ds.samples) // 6)][:6])
    return out


def test_batch_equals_stream_on_real_recordings(datasets):
    for group in _real_samples(datasets):
        stage = WindowStage(WindowConfig(), arm_grid=True, keep_frames=True)
        stage.fit([s.skeleton.positions for s in group])
        total = 0
        for s in group:
            total += assert_same_windows(stage, s.skeleton.times, s.skeleton.positions)
        assert total > 0


def test_vectorised_yaw_estimate_equals_the_one_histogram_form():
    from mhstp_ros.core.normalization import (
        yaw_from_histogram,
        yaw_histogram,
        yaws_from_histograms,
    )

    rng = np.random.default_rng(3)
    hists = [yaw_histogram(rng.vonmises(rng.uniform(-3, 3), 2.0, rng.integers(1, 40)))
             for _ in range(20)]
    hists.append(np.zeros_like(hists[0]))                       # no yaw yet: NaN
    got = yaws_from_histograms(np.stack(hists) * 0.97)
    want = [yaw_from_histogram(h * 0.97) for h in hists]
    np.testing.assert_array_equal(got, want)
    assert np.isnan(got[-1])
