"""Flattened full MH-STPs of many sequences at once (the feature rows of a data set).

:func:`mhstp_rows` gives, for a list of sequences, exactly the rows
``full_mhstp(p).ravel()`` of :func:`mhstp_ros.core.mhstp.full_mhstp` would. Short sequences
(few skeleton points: a grid of a few joints such as the arm and direction grids, or short
clips) are processed in chunks, since one clip costs about a hundred small numpy calls
whose fixed overhead outweighs their arithmetic: per sequence stay only the normalisation
and the point layout; the points of the sequences sharing a layout are made in one
product, swept between frames within each sequence only (``pair_ok``), and the chunk's
touches go through one cell lookup, one last-touch reduction, one vicinity update and one
row-wise value scaling. A sequence with more points than a chunk holds takes the
one-sequence path: past a few thousand points the arrays of a chunk cost more in memory
traffic than the calls they save.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from mhstp_ros.core.interpolation import interpolate_frames, skeleton_points
from mhstp_ros.core.mhstp_config import MHSTPConfig
from mhstp_ros.core.motion_history import cell_indices, segment_bounds, vicinity
from mhstp_ros.core.normalization import normalize, reference_lengths
from mhstp_ros.core.skeleton import N_JOINTS
from mhstp_ros.errors import ConfigError

__all__ = ['mhstp_rows']

#: A chunk's last-touch entries (sequences x segments x cells) and skeleton points (frames x
#: points per frame): past about these sizes the chunk's arrays cost more in memory traffic
#: (fresh pages, cache misses) than the calls they save.
_CHUNK_ENTRIES = 400_000
_CHUNK_POINTS = 5_000


def mhstp_rows(list_of_positions: Sequence[np.ndarray], config: MHSTPConfig,
               bone_lengths: np.ndarray | None, *,
               normalized: Sequence[np.ndarray] | None, out: np.ndarray) -> np.ndarray:
    """Write ``full_mhstp(p, config, bone_lengths=...).ravel()`` of every sequence into ``out``.

    Args:
        list_of_positions: (F, 20, 3) joint positions of each sequence.
        config: the grid (validated here).
        bone_lengths: reference lengths for ``size='learned'`` (as for ``full_mhstp``).
        normalized: each sequence's :func:`~mhstp_ros.core.mhstp.normalized_sequence`, or
            ``None`` to normalise here.
        out: (n, config.n_features) float32, filled and returned.
    """
    config.validate()
    from mhstp_ros.core.mhstp import full_mhstp, sequence_layout  # (mhstp imports this module)

    per = config.segments * config.n_cells * config.n_channels
    ref = reference_lengths(config.normalization, bone_lengths)
    n = len(list_of_positions)
    lo, per_frame = 0, None          # per_frame: points per frame of the last layout seen
    while lo < n:
        if n == 1 or (per_frame is not None
                      and len(list_of_positions[lo]) * per_frame >= _CHUNK_POINTS):
            # a chunk of its own (a single or long sequence): the one-sequence path
            out[lo] = full_mhstp(list_of_positions[lo], config, bone_lengths=bone_lengths,
                                 normalized=None if normalized is None else normalized[lo]
                                 ).ravel()
            lo += 1
            continue
        hi, points, norms, layouts = lo, 0, [], []
        while hi < n and (hi == lo or ((hi - lo + 1) * per <= _CHUNK_ENTRIES
                                       and points < _CHUNK_POINTS)):
            norm = _normalized(list_of_positions[hi], config, bone_lengths,
                               None if normalized is None else normalized[hi])
            layout = sequence_layout(norm, config, ref)        # cached: equal ones shared
            norms.append(norm)
            layouts.append(layout)
            points += norm.shape[0] * layout.n_points
            per_frame = layout.n_points
            hi += 1
        out[lo:hi] = _chunk_rows(norms, layouts, config)
        lo = hi
    return out


def _normalized(positions: np.ndarray, config: MHSTPConfig, bone_lengths: np.ndarray | None,
                normalized: np.ndarray | None) -> np.ndarray:
    """The sequence normalised (a copy when given) with the grid's joint mask applied."""
    pos = np.asarray(positions, dtype=np.float64)
    if pos.ndim != 3 or pos.shape[1:] != (N_JOINTS, 3):
        raise ValueError(f'positions must have shape (frames, {N_JOINTS}, 3), got {pos.shape}')
    if normalized is None:
        norm = normalize(pos, config.normalization, bone_lengths)
    else:
        norm = np.array(normalized, dtype=np.float64)
        if norm.shape != pos.shape:
            raise ValueError(f'normalized joints have shape {norm.shape}, the positions '
                             f'{pos.shape}')
    if config.joints is not None:
        norm[:, ~config.joint_mask] = np.nan
    return norm


def _group_points(norms: list[np.ndarray], members: list[int], layout, config: MHSTPConfig,
                  offsets: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Points, global frame and direction channel of the sequences sharing ``layout``."""
    lengths = np.array([norms[i].shape[0] for i in members])
    cat = np.concatenate([norms[i] for i in members])
    pts = skeleton_points(cat, layout)                           # (sum F, P, 3)
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]])
    gframe = np.concatenate([offsets[i] + np.arange(norms[i].shape[0]) for i in members])
    pair_ok = np.ones(max(cat.shape[0] - 1, 0), dtype=bool)
    cut = starts[1:][starts[1:] > 0]
    pair_ok[cut - 1] = False                                     # no sweep across sequences
    if config.interframe and not config.directions:
        rows, frame = interpolate_frames(pts, config.step, config.max_substeps,
                                         pair_ok=pair_ok)
    else:
        rows = pts.reshape(-1, 3)
        frame = np.repeat(np.arange(pts.shape[0], dtype=np.intp), pts.shape[1])
    channel = None
    if config.directions:
        channel = _direction_channels(pts, starts, lengths, config.min_step).ravel()
        moving = channel >= 0
        rows, frame, channel = rows[moving], frame[moving], channel[moving]
    return rows, gframe[frame], channel


def _direction_channels(pts: np.ndarray, starts: np.ndarray, lengths: np.ndarray,
                        min_step: float) -> np.ndarray:
    """:func:`~mhstp_ros.core.motion_history.direction_channels` of each sequence of ``pts``."""
    d = np.empty_like(pts)
    d[1:] = pts[1:] - pts[:-1]
    long = lengths >= 2
    d[starts[long]] = d[starts[long] + 1]                        # frame 0: the step to frame 1
    ch = np.argmax(np.concatenate([d, -d], axis=2), axis=2)
    with np.errstate(invalid='ignore'):
        moving = np.sqrt(np.sum(d * d, axis=2)) > min_step       # False for NaN
    for s, n in zip(starts[~long], lengths[~long], strict=True):
        moving[s:s + n] = False                                  # one frame: no motion
    return np.where(moving, ch, -1).astype(np.intp)


def _chunk_rows(norms: list[np.ndarray], layouts: list, config: MHSTPConfig) -> np.ndarray:
    n, n_seg = len(norms), config.segments
    n_cells = config.n_cells * config.n_channels
    frames_per = np.array([x.shape[0] for x in norms], dtype=np.int64)
    offsets = np.concatenate([[0], np.cumsum(frames_per)[:-1]])
    groups: dict[int, tuple[object, list[int]]] = {}
    for i, layout in enumerate(layouts):
        groups.setdefault(id(layout), (layout, []))[1].append(i)
    frames, cells = [], []
    for layout, members in groups.values():
        rows, frame, channel = _group_points(norms, members, layout, config, offsets)
        index, valid = cell_indices(rows, config)
        if channel is not None:
            index = index + channel[valid] * config.n_cells
        frames.append(frame[valid])
        cells.append(index)
    frames = np.concatenate(frames).astype(np.int64)
    cells = np.concatenate(cells).astype(np.int64)
    if config.noise_p > 1:
        keys, counts = np.unique(frames * n_cells + cells, return_counts=True)
        keys = keys[counts >= config.noise_p]
        frames, cells = keys // n_cells, keys % n_cells
    bounds = np.concatenate([o + segment_bounds(f, n_seg)[:-1]
                             for o, f in zip(offsets, frames_per, strict=True)]
                            + [[int(frames_per.sum())]])
    seg = np.searchsorted(bounds, frames, side='right') - 1      # sequence * S + segment
    last = np.full(n * n_seg * n_cells, -1, dtype=np.int64)
    np.maximum.at(last, seg * n_cells + cells, frames)
    last = last.reshape(n, n_seg, n_cells)
    if config.history == 'continuous':
        for s in range(1, n_seg):
            np.maximum(last[:, s], last[:, s - 1], out=last[:, s])
    elif config.history != 'per_segment':
        raise ConfigError(f'history {config.history!r} is not a history mode')
    end = (bounds[1:] - 1).reshape(n, n_seg)[:, :, None]
    raw = np.where(last >= 0, np.maximum(config.delay - (end - last), 0), 0)
    raw = raw.astype(np.float32)
    shape = (n, n_seg, config.n_channels, *config.shape) if config.directions \
        else (n, n_seg, *config.shape)
    raw = vicinity(raw.reshape(shape), config.soft).reshape(n, -1)
    return _scale_rows(raw)


def _scale_rows(raw: np.ndarray) -> np.ndarray:
    """:func:`~mhstp_ros.core.motion_history.scale_values` of every row of ``raw``."""
    nz = raw > 0
    vmin = np.where(nz, raw, np.float32(np.inf)).min(axis=1)
    vmin = np.where(np.isfinite(vmin), vmin, np.float32(0.0))[:, None]
    vmax = raw.max(axis=1)[:, None]
    return np.where(nz, (raw - vmin + 1.0) / (vmax - vmin + 1.0), np.float32(0.0))
