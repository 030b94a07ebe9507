"""Short MH-STP windows per body, and their vectors: the first stage of the online pipeline.

:class:`WindowStage` owns the short-window grid (an :class:`~mhstp_ros.core.mhstp.MHSTPConfig`)
and the bone lengths learned on the training set; it makes the per-body
:class:`~mhstp_ros.core.streaming.StreamEngine` and turns each window into the flat vector the
neutral SVM and the action graph read (:func:`window_vector`, max-pooled by ``pool``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from mhstp_ros.core import mhstp
from mhstp_ros.core.batch_windows import sequence_windows
from mhstp_ros.core.normalization import learn_bone_lengths
from mhstp_ros.core.skeleton import N_JOINTS
from mhstp_ros.core.streaming import ShortWindow, StreamEngine, mhstp_builder_factory
from mhstp_ros.errors import ConfigError, DataError, ModelError
from mhstp_ros.online.config import WindowConfig
from mhstp_ros.online.state import FittedState

__all__ = ['WindowStage', 'compact_window', 'pool_grid', 'window_frames', 'window_vector']

#: Windows a time-based engine (``seconds``) may hold before it closes one.
_TIME_WINDOW_CAPACITY = 64


def pool_grid(raw: np.ndarray, factor: int) -> np.ndarray:
    """Max-pool the last three (cell) axes of a raw MH-STP by ``factor``.

    With ``noise_p = 1`` the raw MHI of a grid ``factor`` times coarser (same cube) is
    exactly this: a coarse cell's last touch is the latest last touch of its sub-cells.
    Each axis is pooled by elementwise maxima of its ``factor`` interleaved slices, which
    is much faster than a strided ``max`` reduction (it runs for every window).
    """
    if factor == 1:
        return raw
    *lead, nx, ny, nz = raw.shape
    if nx % factor or ny % factor or nz % factor:
        raise ConfigError(f'grid {nx}x{ny}x{nz} is not divisible by pool factor {factor}')
    out = np.asarray(raw)
    for axis in (-1, -2, -3):
        n = out.shape[axis]
        shaped = out.reshape(*out.shape[:out.ndim + axis], n // factor, factor,
                             *out.shape[out.ndim + axis + 1:])
        pick = [slice(None)] * shaped.ndim
        pick[shaped.ndim + axis] = 0
        acc = shaped[tuple(pick)].copy()
        for k in range(1, factor):
            pick[shaped.ndim + axis] = k
            np.maximum(acc, shaped[tuple(pick)], out=acc)
        out = acc
    return out


def window_vector(raw: np.ndarray, pool: int = 1) -> np.ndarray:
    """Feature vector of one raw (short or superposed) MH-STP, flattened.

    Values are scaled as the offline MH-STP's (:func:`mhstp_ros.core.mhstp.scale_values`:
    non-zero cells to (0, 1]); ``pool`` > 1 first max-pools the grid (:func:`pool_grid`).
    """
    return mhstp.scale_values(pool_grid(raw, pool)).ravel().astype(np.float64)


def window_frames(wins: Sequence[ShortWindow]) -> np.ndarray:
    """(F, 20, 3) frames of consecutive windows (the batch stage 2's input)."""
    if any(w.positions is None for w in wins):
        raise ConfigError('the batch stage 2 needs windows with their frames '
                          '(StreamEngine(keep_frames=True), as WindowStage.new_engine makes)')
    return np.concatenate([w.positions for w in wins])


def _recording_arrays(times, positions) -> tuple[np.ndarray, np.ndarray] | None:
    """``(times (F,), positions (F, 20, 3))`` as float64 arrays, or ``None`` to stream them.

    ``None`` for anything but an (F,) / (F, 20, 3) pair with finite or NaN coordinates.
    """
    try:
        t = np.asarray(times, dtype=np.float64)
        pos = np.asarray(positions, dtype=np.float64)
    except (TypeError, ValueError):
        return None
    if t.ndim != 1 or pos.shape != (t.shape[0], N_JOINTS, 3) or np.isinf(pos).any():
        return None
    return t, pos


def _window_bounds(times: np.ndarray, wins: Sequence[ShortWindow]) -> np.ndarray:
    """(n, 2) ``[start, stop)`` frame index of each window within ``times``.

    From each window's own time span: a gap inside the recording resets the engine and
    drops its partial window, so counting frames since the last emitted window would give
    the next window frames it never saw.
    """
    starts = np.searchsorted(times, [w.t_start for w in wins], side='left')
    stops = np.searchsorted(times, [w.t_end for w in wins], side='right')
    bounds = np.stack([starts, stops], axis=1) if wins else np.zeros((0, 2))
    return bounds.astype(np.int64).reshape(-1, 2)


def compact_window(raw: np.ndarray) -> np.ndarray:
    """A raw window as uint8 when that is lossless, else unchanged.

    MHI values are whole frames in [0, delay] (delay 100 by default). A run keeps up to
    ``max_run_windows`` windows per body; uint8 takes a quarter of float32's memory.
    """
    if raw.size and raw.min() >= 0 and raw.max() <= 255 and np.array_equal(raw, np.round(raw)):
        return raw.astype(np.uint8)
    return raw


class WindowStage(FittedState):
    """Short MH-STP windows of every body, and the vector of each.

    Args:
        config: window settings (frames or seconds per window, grid cells, pool factor).
        mhstp_config: the short-window grid's other settings (normalisation, cube, delay);
            ``None``: the defaults with ``config.cells``. Its shape must be
            ``config.cells`` cubed.
        arm_grid: also stream the arm grid's short MH-STPs beside the body grid (the
            superposed stage 2 with its arm grid superposes them); arm_cells: its cells
            per axis (:func:`mhstp_ros.core.mhstp.arm_grid`).
        keep_frames: attach each window's accepted frames (the batch stage 2 reads them).

    Fitted state: ``mhstp_config_`` (the grid in use), ``bone_lengths_`` (learned on the
    training sequences, used to normalise body size) and ``extra_grids_``.
    """

    FITTED = ('bone_lengths_',)

    def __init__(self, config: WindowConfig | None = None, mhstp_config=None, *,
                 arm_grid: bool = False, arm_cells: int = 20, keep_frames: bool = False):
        self.config = config or WindowConfig()
        self.mhstp_config = mhstp_config
        self.arm_grid = bool(arm_grid)
        self.arm_cells = int(arm_cells)
        self.keep_frames = bool(keep_frames)

    def grid(self) -> mhstp.MHSTPConfig:
        """The short-window grid this stage uses (checked against ``config.cells``)."""
        c = self.config
        grid = self.mhstp_config if self.mhstp_config is not None \
            else mhstp.MHSTPConfig(cells=int(c.cells))
        if tuple(grid.shape) != (int(c.cells),) * 3:
            raise ConfigError(f'windows.cells is {c.cells} but the MH-STP config has the grid '
                              f'{grid.shape}')
        if any(n % int(c.pool) for n in grid.shape):
            raise ConfigError(f'windows.pool {c.pool} does not divide the grid {grid.shape}')
        return grid

    def fit(self, positions: Sequence[np.ndarray]) -> WindowStage:
        """Learn the bone lengths from training sequences ``positions`` (each (F, 20, 3))."""
        self._set_grid(self.grid())
        self.bone_lengths_ = learn_bone_lengths(list(positions))
        return self

    def _set_grid(self, grid: mhstp.MHSTPConfig) -> None:
        self.mhstp_config_ = grid
        self.extra_grids_ = ((mhstp.arm_grid(grid, cells=self.arm_cells, segments=1),)
                             if self.arm_grid else ())

    def grid_shapes(self) -> list[tuple[int, int, int]]:
        """Shapes of the window's grids, main grid first, then each extra grid."""
        self.check_fitted()
        return [tuple(int(n) for n in g.shape)
                for g in (self.mhstp_config_, *self.extra_grids_)]

    def check_fitted(self) -> None:
        """Raise :class:`ModelError` unless fitted or loaded."""
        if not hasattr(self, 'bone_lengths_'):
            raise ModelError('the window stage is not fitted (fit or load it first)')

    def new_engine(self) -> StreamEngine:
        """A stream engine with this stage's window settings and grid."""
        self.check_fitted()
        c = self.config
        count = int(c.frames) if c.seconds is None else _TIME_WINDOW_CAPACITY
        make = mhstp_builder_factory(self.mhstp_config_, self.bone_lengths_, window=count,
                                     extra_configs=self.extra_grids_)
        return StreamEngine(make, factory=True, window_frames=int(c.frames),
                            window_s=c.seconds, max_gap_s=c.max_gap_s,
                            keep_frames=self.keep_frames)

    def vector(self, raw: np.ndarray) -> np.ndarray:
        """Stage-1 vector (neutral SVM and graph) of one raw short window."""
        return window_vector(raw, int(self.config.pool))

    def sample_windows(self, times: np.ndarray, positions: np.ndarray,
                       engine: StreamEngine | None = None) -> tuple[list[ShortWindow],
                                                                    np.ndarray, int]:
        """Short windows of one recorded sequence, all computed at once.

        The windows a :meth:`new_engine` engine gives when the frames are pushed one by one
        (:meth:`stream_windows`), from the vectorised batch engine
        (:func:`mhstp_ros.core.batch_windows.sequence_windows`). A recording that is not a
        finite-or-NaN ``(F, 20, 3)`` array with ``(F,)`` times (ragged frames, infinite
        coordinates) is streamed instead, so every bad frame meets the engine's checks.
        ``engine``: this stage's engine whose rejection counters count the frames.

        Returns:
            ``(windows, bounds, n_rejected)``: the windows, (n, 2) frame index ``[start,
            stop)`` of each within ``times``, and how many frames were rejected (e.g. all-NaN
            frames of MSR Action3D's zero padding).
        """
        arrays = _recording_arrays(times, positions)
        if arrays is None:
            return self.stream_windows(times, positions, engine)
        self.check_fitted()
        times, pos = arrays
        c = self.config
        count = int(c.frames) if c.seconds is None else _TIME_WINDOW_CAPACITY
        got = sequence_windows(times, pos, (self.mhstp_config_, *self.extra_grids_),
                               self.bone_lengths_, window_frames=int(c.frames),
                               window_s=c.seconds, max_gap_s=c.max_gap_s, capacity=count)
        if engine is not None:
            engine.rejected.update({k: v for k, v in got.check.rejected.items() if v})
            engine.accepted += int(got.check.accepted.sum())
        wins = []
        for i, idx in enumerate(got.frames):
            t0, t1 = float(times[idx[0]]), float(times[idx[-1]])
            kept = (times[idx], pos[idx]) if self.keep_frames else (None, None)
            wins.append(ShortWindow(0, got.raws[0][i], t0, t1, int(idx.size), got.index[i],
                                    tuple(r[i] for r in got.raws[1:]), *kept))
        return wins, _window_bounds(times, wins), sum(got.check.rejected.values())

    def stream_windows(self, times: np.ndarray, positions: np.ndarray,
                       engine: StreamEngine | None = None) -> tuple[list[ShortWindow],
                                                                    np.ndarray, int]:
        """:meth:`sample_windows` by pushing the frames one by one through an engine.

        The live path's own result, which the batch engine reproduces; it also serves
        recordings the batch engine does not take.
        """
        engine = engine or self.new_engine()
        engine.reset()
        times = np.asarray(times, dtype=np.float64)
        wins, rejected = [], 0
        for t, p in zip(times, positions, strict=True):
            try:
                w = engine.push(0, t, p)
            except DataError:
                rejected += 1
                continue
            if w is not None:
                wins.append(w)
        engine.reset()
        return wins, _window_bounds(times, wins), rejected

    def state(self, prefix: str = '') -> tuple[dict[str, np.ndarray], dict]:
        """Fitted state as plain arrays and JSON metadata (see :class:`FittedState`)."""
        self.check_fitted()
        arrays, meta = super().state(prefix)
        meta['mhstp_config'] = self.mhstp_config_.to_dict()
        return arrays, meta

    def restore(self, arrays: dict[str, np.ndarray], meta: dict, prefix: str = '', *,
                path: object = '<model>') -> WindowStage:
        """Set the fitted state from :meth:`state` output."""
        super().restore(arrays, meta, prefix, path=path)
        if 'mhstp_config' not in meta:
            raise ModelError(f'{path}: model metadata lacks the window grid (mhstp_config)')
        self.mhstp_config = mhstp.MHSTPConfig.from_dict(meta['mhstp_config'])
        self._set_grid(self.grid())
        self.bone_lengths_ = np.asarray(self.bone_lengths_, dtype=np.float64)
        return self
