"""The motion-history update on the MH-STP grid: touched cells in, MHI values out.

Each frame's skeleton points *touch* the cells that hold at least ``noise_p`` of them
(:func:`touches`), and every cell keeps a motion-history value (thesis 4.1.1)::

    M_f = delay                 if the cell is touched in frame f
    M_f = max(M_{f-1} - 1, 0)   otherwise,  M_{-1} = 0

which equals ``max(delay - (f - last touch), 0)``: :func:`mhi_from_touches` computes the
last-touch frame per cell with a few vectorised numpy operations instead of updating the
grid per frame. :func:`scale_values` maps the values of one MH-STP to ``(0, 1]`` and
:func:`vicinity` is the optional soft update of the cells next to touched ones.
"""

from __future__ import annotations

import numpy as np

from mhstp_ros.core.mhstp_config import HISTORY_MODES, MHSTPConfig
from mhstp_ros.errors import ConfigError

__all__ = ['cell_indices', 'direction_channels', 'mhi_from_touches', 'scale_values',
           'segment_bounds', 'touches', 'vicinity']


def direction_channels(points: np.ndarray, min_step: float) -> np.ndarray:
    """(F, P) direction channel of every point of a (F, P, 3) sequence, -1 = at rest.

    The channel of a point in frame ``f`` is the axis direction (0..5 = +x +y +z -x -y -z)
    of its largest displacement component from frame ``f - 1`` (frame 0 uses the step to
    frame 1); points that moved ``min_step`` metres or less, or are missing, get -1.
    """
    pts = np.asarray(points, dtype=np.float64)
    if pts.shape[0] < 2:
        return np.full(pts.shape[:2], -1, dtype=np.intp)
    d = np.empty_like(pts)
    d[1:] = pts[1:] - pts[:-1]
    d[0] = d[1]
    ch = np.argmax(np.concatenate([d, -d], axis=2), axis=2)
    with np.errstate(invalid='ignore'):
        moving = np.sqrt(np.sum(d * d, axis=2)) > min_step     # False for NaN
    return np.where(moving, ch, -1).astype(np.intp)


def cell_indices(points: np.ndarray, config: MHSTPConfig) -> tuple[np.ndarray, np.ndarray]:
    """Linear cell index of the points that lie inside the grid.

    Args:
        points: (N, 3) normalised points (``NaN`` rows are ignored).
        config: the grid.

    Returns:
        ``(index, valid)``: (N,) bool ``valid`` and the ``(i * ny + j) * nz + k`` index of
        the ``valid.sum()`` points inside the cube (all finite points with ``clip_outside``).
    """
    nx, ny, nz = config.shape
    half = config.extent / 2.0
    scale = [n / config.extent for n in (nx, ny, nz)]
    lo = (-half, -half, -half + config.z_offset)
    # per-axis 1-D passes are ~5x faster than (N, 3) reductions over the short axis
    f = [(points[:, a] - lo[a]) * scale[a] for a in range(3)]
    if config.clip_outside:
        valid = ~np.isnan(points).any(axis=1)
        f = [np.clip(fa[valid], 0, n - 1) for fa, n in zip(f, (nx, ny, nz), strict=True)]
    else:
        valid = ((f[0] >= 0) & (f[0] < nx) & (f[1] >= 0) & (f[1] < ny)
                 & (f[2] >= 0) & (f[2] < nz))  # False for NaN
        f = [fa[valid] for fa in f]
    # truncation == floor for the non-negative values that are kept
    i, j, k = (fa.astype(np.intp) for fa in f)
    return (i * ny + j) * nz + k, valid


def touches(points: np.ndarray, frame: np.ndarray, n_frames: int,
            config: MHSTPConfig, channel: np.ndarray | None = None
            ) -> tuple[np.ndarray, np.ndarray]:
    """Touched ``(frame, cell)`` pairs, sorted by frame then cell.

    Args:
        points: (N, 3) points (see :func:`~mhstp_ros.core.interpolation.interpolate_frames`).
        frame: (N,) frame of each point.
        n_frames: number of frames ``F``.
        config: grid and noise parameter ``noise_p``.
        channel: (N,) direction channel of each point (``config.directions`` grids);
            cell ``c`` of channel ``k`` is reported as ``k * n_cells + c``.

    Returns:
        ``(frames, cells)`` of the cells holding at least ``config.noise_p`` points in a frame.
    """
    index, valid = cell_indices(points, config)
    n_cells = config.n_cells * config.n_channels
    if channel is not None:
        index = index + channel[valid] * config.n_cells
    key = frame[valid] * n_cells + index
    if config.noise_p <= 1:
        hit = np.zeros(n_frames * n_cells, dtype=bool)
        hit[key] = True
        keys = np.flatnonzero(hit)
    else:
        counts = np.bincount(key, minlength=n_frames * n_cells)
        keys = np.flatnonzero(counts >= config.noise_p)
    return keys // n_cells, keys % n_cells


def segment_bounds(n_frames: int, segments: int) -> np.ndarray:
    """(segments + 1,) frame boundaries; segment ``s`` is ``[b[s], b[s+1])``."""
    return (np.arange(segments + 1) * n_frames) // segments


def mhi_from_touches(frames: np.ndarray, cells: np.ndarray, bounds: np.ndarray,
                     n_cells: int, delay: int, history: str = 'continuous') -> np.ndarray:
    """Raw MHI values at the end of every segment from touched ``(frame, cell)`` pairs.

    Args:
        frames: (T,) frame of each touched pair (any order).
        cells: (T,) cell of each touched pair.
        bounds: (S + 1,) segment boundaries (:func:`segment_bounds`).
        n_cells: cells per segment.
        delay: MHI delay.
        history: ``'continuous'`` or ``'per_segment'`` (see :mod:`mhstp_ros.core.mhstp`).

    Returns:
        (S, n_cells) float32 ``max(delay - (end_s - last_touch), 0)`` with ``end_s`` the last
        frame of segment ``s`` (0 where never touched).
    """
    n_seg = bounds.size - 1
    seg = np.searchsorted(bounds, frames, side='right') - 1
    last = np.full(n_seg * n_cells, -1, dtype=np.int64)
    np.maximum.at(last, seg * n_cells + cells, frames)       # flat index: 3x faster than 2-D
    last = last.reshape(n_seg, n_cells)
    if history == 'continuous':
        last = np.maximum.accumulate(last, axis=0)
    elif history != 'per_segment':
        raise ConfigError(f'history {history!r} is not one of {HISTORY_MODES}')
    end = (bounds[1:] - 1)[:, None]
    values = np.where(last >= 0, np.maximum(delay - (end - last), 0), 0)
    return values.astype(np.float32)


def scale_values(raw: np.ndarray) -> np.ndarray:
    """Map the non-zero values of one MH-STP to ``(0, 1]`` (see :mod:`mhstp_ros.core.mhstp`)."""
    raw = np.asarray(raw, dtype=np.float32)
    nz = raw > 0
    if not nz.any():
        return np.zeros_like(raw)
    vmin, vmax = raw[nz].min(), raw[nz].max()
    out = np.zeros_like(raw)
    out[nz] = (raw[nz] - vmin + 1.0) / (vmax - vmin + 1.0)
    return out


def vicinity(raw: np.ndarray, weight: float) -> np.ndarray:
    """Soft update: raise each cell to ``weight`` x the max of its 6 face neighbours."""
    if weight <= 0:
        return raw
    g = raw
    neigh = np.zeros_like(g)
    for axis in (-3, -2, -1):
        n = g.shape[axis]
        if n < 2:
            continue
        lo = [slice(None)] * g.ndim
        hi = [slice(None)] * g.ndim
        lo[axis], hi[axis] = slice(0, n - 1), slice(1, n)
        neigh[tuple(lo)] = np.maximum(neigh[tuple(lo)], g[tuple(hi)])
        neigh[tuple(hi)] = np.maximum(neigh[tuple(hi)], g[tuple(lo)])
    return np.maximum(g, np.floor(weight * neigh)).astype(raw.dtype)
