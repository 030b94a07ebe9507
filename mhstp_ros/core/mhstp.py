"""The Motion History Spatio-Temporal Pattern (MH-STP) of a skeleton sequence (thesis ch. 4).

A 4-D grid ``(segments, nx, ny, nz)`` over a cube centred on the normalised hip centre. Each
frame's skeleton points (joints, points along the bones and inter-frame interpolation, see
:mod:`mhstp_ros.core.interpolation`) *touch* the cells that hold at least ``noise_p`` of them, and
every cell keeps a motion-history value (thesis 4.1.1; see
:mod:`mhstp_ros.core.motion_history`)::

    M_f = delay                 if the cell is touched in frame f
    M_f = max(M_{f-1} - 1, 0)   otherwise,  M_{-1} = 0

* Grid axes follow the internal frame after normalisation: ``nx`` forward (the body faces
  ``-x``), ``ny`` left, ``nz`` up; ``grid[s, i, j, k]``. Points outside the cube are dropped
  (or clipped onto the border cells with ``clip_outside=True``).
* Time segments: frames ``[floor(s F / S), floor((s+1) F / S))`` form segment ``s``. With
  ``history='continuous'`` (default) segment ``s`` holds the MHI state at its last frame, the
  history running since the start of the sequence; ``'per_segment'`` restarts from an empty
  grid at the start of every segment.
* Value scaling (:func:`scale_values`): over the whole MH-STP, the non-zero values are mapped
  linearly from ``[vmin, vmax]`` to ``[1 / (vmax - vmin + 1), 1]`` (so the oldest touched cell
  stays distinguishable from an untouched one); zeros stay 0.
* Short MH-STPs (thesis 4.3/4.4) are one-segment raw MHIs of ``window`` frames, each window
  starting from an empty grid; :func:`superpose` rebuilds the raw full MH-STP from them.

This module builds the MH-STP of a whole sequence (:func:`full_mhstp`, :func:`raw_mhstp`,
:func:`mhstp_features`) and its short MH-STPs (:func:`short_mhstps`), and re-exports the
names of the modules it is made of: :mod:`mhstp_ros.core.mhstp_config` (the parameters),
:mod:`mhstp_ros.core.motion_history` (the update kernels) and
:mod:`mhstp_ros.core.mhstp_stream` (the frame-by-frame builder).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from mhstp_ros.core.interpolation import (
    PointLayout,
    interpolate_frames,
    observed_lengths,
    point_layout,
    reference_layout_lengths,
    skeleton_points,
)
from mhstp_ros.core.mhstp_config import (
    ARM_JOINTS,
    DIRECTIONS,
    HISTORY_MODES,
    MHSTPConfig,
    arm_grid,
    check_no_directions,
    direction_grid,
)
from mhstp_ros.core.mhstp_rows import mhstp_rows
from mhstp_ros.core.mhstp_stream import MHSTPStream, ShortMHSTP
from mhstp_ros.core.motion_history import (
    cell_indices,
    direction_channels,
    mhi_from_touches,
    scale_values,
    segment_bounds,
    touches,
    vicinity,
)
from mhstp_ros.core.normalization import (
    THESIS_BONE_LENGTHS,
    Normalization,
    learn_bone_lengths,
    nearest_present_ancestors,
    normalize,
    reference_lengths,
)
from mhstp_ros.core.skeleton import N_JOINTS
from mhstp_ros.errors import ConfigError

__all__ = [
    'ARM_JOINTS', 'DIRECTIONS', 'HISTORY_MODES', 'THESIS_BONE_LENGTHS', 'MHSTPConfig',
    'MHSTPStream', 'Normalization', 'ShortMHSTP', 'arm_grid', 'cell_indices',
    'direction_channels', 'direction_grid', 'full_mhstp', 'learn_bone_lengths',
    'mhi_from_touches', 'mhstp_features', 'normalized_sequence', 'raw_mhstp', 'scale_values',
    'segment_bounds',
    'sequence_layout', 'sequence_touches', 'short_mhstps', 'superpose', 'touches', 'vicinity',
]


def _check_sequence(positions: np.ndarray) -> np.ndarray:
    pos = np.asarray(positions, dtype=np.float64)
    if pos.ndim != 3 or pos.shape[1:] != (N_JOINTS, 3):
        raise ValueError(f'positions must have shape (frames, {N_JOINTS}, 3), got {pos.shape}')
    return pos


def sequence_layout(normalized: np.ndarray, config: MHSTPConfig,
                    reference: np.ndarray | None) -> PointLayout:
    """The point layout of one normalised sequence.

    Bone point counts come from the reference lengths when the skeleton is size-normalised
    (so batch and streaming use identical points), else from the longest observed bone.
    """
    present = np.isfinite(normalized).all(axis=2).any(axis=0)
    ref = None if reference is None else reference_layout_lengths(present, reference)
    # the joints drawn as a bone's end: only their lengths shape the layout (an arm grid's
    # shoulders hang off no present joint; their NaN reference needs no observed length)
    drawn = present & (nearest_present_ancestors(present) >= 0)
    if ref is None or not np.isfinite(ref[drawn]).all():
        lengths = observed_lengths(normalized, present)
        ref = lengths if ref is None else np.where(np.isfinite(ref), ref, lengths)
    return point_layout(present, ref, config.spacing)


def normalized_sequence(positions: np.ndarray, config: MHSTPConfig,
                        bone_lengths: np.ndarray | None = None) -> np.ndarray:
    """(F, 20, 3) float64 joints normalised as ``config.normalization`` says.

    The first step of :func:`sequence_touches`; grids that share a normalisation (the body,
    arm and direction grids of one feature row) can compute it once and pass it on.
    """
    return normalize(_check_sequence(positions), config.normalization, bone_lengths)


def sequence_touches(positions: np.ndarray, config: MHSTPConfig,
                     bone_lengths: np.ndarray | None = None, *,
                     normalized: np.ndarray | None = None
                     ) -> tuple[np.ndarray, np.ndarray, int]:
    """Normalise a sequence and return its touched ``(frames, cells)`` pairs and ``F``.

    ``normalized``: :func:`normalized_sequence` of the same positions, config and bone
    lengths, when the caller has it already (it is not modified).
    """
    rows, frame, channel, n_frames = _sequence_points(positions, config, bone_lengths,
                                                      normalized)
    frames, cells = touches(rows, frame, n_frames, config, channel=channel)
    return frames, cells, n_frames


def _sequence_points(positions: np.ndarray, config: MHSTPConfig,
                     bone_lengths: np.ndarray | None, normalized: np.ndarray | None
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, int]:
    """``(points (N, 3), frame (N,), channel (N,) or None, F)`` of one sequence."""
    config.validate()
    pos = _check_sequence(positions)
    if normalized is None:
        norm = normalize(pos, config.normalization, bone_lengths)
    else:
        norm = np.array(normalized, dtype=np.float64)       # a copy: the joint mask writes
        if norm.shape != pos.shape:
            raise ValueError(f'normalized joints have shape {norm.shape}, the positions '
                             f'{pos.shape}')
    if config.joints is not None:
        norm[:, ~config.joint_mask] = np.nan
    ref = reference_lengths(config.normalization, bone_lengths)
    layout = sequence_layout(norm, config, ref)
    pts = skeleton_points(norm, layout)
    channel = None
    if config.interframe and not config.directions:   # a direction grid has no sub-steps
        rows, frame = interpolate_frames(pts, config.step, config.max_substeps)
    else:
        rows = pts.reshape(-1, 3)
        frame = np.repeat(np.arange(pts.shape[0], dtype=np.intp), pts.shape[1])
    if config.directions:
        ch = direction_channels(pts, config.min_step).ravel()
        moving = ch >= 0                                # points at rest touch nothing
        rows, frame, channel = rows[moving], frame[moving], ch[moving]
    return rows, frame, channel, pos.shape[0]


def _touched_pairs(positions: np.ndarray, config: MHSTPConfig,
                   bone_lengths: np.ndarray | None, normalized: np.ndarray | None
                   ) -> tuple[np.ndarray, np.ndarray, int]:
    """Touched ``(frames, cells)`` pairs and ``F``, repeats allowed, in no order.

    The motion history only needs each cell's last touch per segment, so with
    ``noise_p = 1`` every point's cell is a touch and the sort and de-duplication of
    :func:`sequence_touches` (a pass over all frames x cells) are skipped.
    """
    rows, frame, channel, n_frames = _sequence_points(positions, config, bone_lengths,
                                                      normalized)
    if config.noise_p > 1:
        frames, cells = touches(rows, frame, n_frames, config, channel=channel)
        return frames, cells, n_frames
    index, valid = cell_indices(rows, config)
    if channel is not None:
        index = index + channel[valid] * config.n_cells
    return frame[valid], index, n_frames


def raw_mhstp(positions: np.ndarray, config: MHSTPConfig | None = None, *,
              bone_lengths: np.ndarray | None = None,
              normalized: np.ndarray | None = None) -> np.ndarray:
    """(segments, nx, ny, nz) float32 raw MHI values (frames) of one sequence.

    A motion-direction config (``directions=6``) gives (segments, 6, nx, ny, nz).
    ``normalized``: as for :func:`sequence_touches`.
    """
    config = config or MHSTPConfig()
    frames, cells, n_frames = _touched_pairs(positions, config, bone_lengths, normalized)
    raw = mhi_from_touches(frames, cells, segment_bounds(n_frames, config.segments),
                           config.n_cells * config.n_channels, config.delay, config.history)
    if config.directions:
        return vicinity(raw.reshape((config.segments, config.n_channels, *config.shape)),
                        config.soft)
    raw = raw.reshape((config.segments, *config.shape))
    return vicinity(raw, config.soft)


def full_mhstp(positions: np.ndarray, config: MHSTPConfig | None = None, *,
               bone_lengths: np.ndarray | None = None,
               normalized: np.ndarray | None = None) -> np.ndarray:
    """(segments, nx, ny, nz) float32 MH-STP of one sequence, values scaled to [0, 1].

    Args:
        positions: (F, 20, 3) joint positions, internal frame, metres, ``NaN`` = missing.
        config: grid and normalisation parameters (default :class:`MHSTPConfig`).
        bone_lengths: (n_bones,) reference lengths from :func:`learn_bone_lengths` for
            ``size='learned'``; ``None`` falls back to the thesis' Table 7 lengths.
        normalized: :func:`normalized_sequence` of these positions, if already computed.
    """
    return scale_values(raw_mhstp(positions, config, bone_lengths=bone_lengths,
                                  normalized=normalized))


def mhstp_features(list_of_positions: Sequence[np.ndarray], config: MHSTPConfig | None = None,
                   bone_lengths: np.ndarray | None = None, *,
                   normalized: Sequence[np.ndarray] | None = None,
                   out: np.ndarray | None = None) -> np.ndarray:
    """(n, segments * n_cells) float32 flattened :func:`full_mhstp` of every sequence.

    Short sequences are computed in chunks (:func:`mhstp_ros.core.mhstp_rows.mhstp_rows`:
    the same rows with fewer numpy calls), long ones one by one.

    ``normalized``: the :func:`normalized_sequence` of each sequence, if already computed.
    ``out``: an (n, n_features) float32 array (e.g. the columns of a wider feature matrix)
    to write the rows into and return, instead of a new one.
    """
    config = config or MHSTPConfig()
    shape = (len(list_of_positions), config.n_features)
    if out is None:
        out = np.zeros(shape, dtype=np.float32)
    elif out.shape != shape or out.dtype != np.float32:
        raise ValueError(f'out must be a {shape} float32 array, got {out.shape} {out.dtype}')
    return mhstp_rows(list_of_positions, config, bone_lengths, normalized=normalized, out=out)


def short_mhstps(positions: np.ndarray, config: MHSTPConfig | None = None, window: int = 5, *,
                 bone_lengths: np.ndarray | None = None) -> np.ndarray:
    """(n_windows, nx, ny, nz) float32 raw short MH-STPs of consecutive ``window``-frame windows.

    The sequence is normalised as a whole (as :func:`full_mhstp` does), window ``k`` covers
    frames ``[k N, (k+1) N)`` and starts from an empty grid; a trailing partial window is
    dropped. Sub-steps interpolated between the last frame of one window and the first of the
    next belong to the later window, so :func:`superpose` of the result equals the raw
    one-segment MH-STP of the first ``n_windows * N`` frames.
    """
    config = config or MHSTPConfig()
    if window < 1:
        raise ConfigError(f'window must be >= 1 frame, got {window}')
    check_no_directions(config, 'short MH-STPs')
    frames, cells, n_frames = sequence_touches(positions, config, bone_lengths)
    n_windows = n_frames // window
    if n_windows == 0:
        return np.zeros((0, *config.shape), dtype=np.float32)
    keep = frames < n_windows * window
    bounds = np.arange(n_windows + 1) * window
    raw = mhi_from_touches(frames[keep], cells[keep], bounds, config.n_cells, config.delay,
                           'per_segment')
    return raw.reshape((n_windows, *config.shape))


def superpose(shorts: np.ndarray | Sequence[np.ndarray], window: int) -> np.ndarray:
    """Rebuild the raw full MH-STP from consecutive raw short MH-STPs (thesis 4.4, Fig. 33).

    Start with the first short MH-STP; for each next one subtract ``window`` (the frames it
    spans) from the accumulated values, clamped at 0, then overwrite the cells where the next
    short MH-STP is non-zero.
    """
    shorts = [np.asarray(s, dtype=np.float32) for s in shorts]
    if not shorts:
        raise ValueError('superpose needs at least one short MH-STP')
    acc = shorts[0].copy()
    for nxt in shorts[1:]:
        np.maximum(acc - window, 0, out=acc)
        np.copyto(acc, nxt, where=nxt > 0)
    return acc
