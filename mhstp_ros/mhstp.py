"""The Motion History Spatio-Temporal Pattern (MH-STP) of a skeleton sequence (thesis ch. 4).

A 4-D grid ``(segments, nx, ny, nz)`` over a cube centred on the normalised hip centre. Each
frame's skeleton points (joints, points along the bones and inter-frame interpolation, see
:mod:`mhstp_ros.interpolation`) *touch* the cells that hold at least ``noise_p`` of them, and
every cell keeps a motion-history value (thesis 4.1.1)::

    M_f = delay                 if the cell is touched in frame f
    M_f = max(M_{f-1} - 1, 0)   otherwise,  M_{-1} = 0

which equals ``max(delay - (f - last touch), 0)``; the implementation computes the last-touch
frame per cell with a few vectorised numpy operations instead of updating the grid per frame.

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
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass, field

import numpy as np

from mhstp_ros.errors import ConfigError
from mhstp_ros.interpolation import (
    PointLayout,
    interpolate_frames,
    layout_edges,
    observed_lengths,
    point_layout,
    skeleton_points,
)
from mhstp_ros.normalization import (
    THESIS_BONE_LENGTHS,
    Normalization,
    effective_length,
    learn_bone_lengths,
    normalize,
    reference_lengths,
)
from mhstp_ros.skeleton import N_JOINTS

__all__ = [
    'THESIS_BONE_LENGTHS', 'MHSTPConfig', 'Normalization', 'full_mhstp', 'learn_bone_lengths',
    'mhstp_features', 'raw_mhstp', 'scale_values',
]

HISTORY_MODES = ('continuous', 'per_segment')


@dataclass(frozen=True)
class MHSTPConfig:
    """Parameters of the MH-STP (defaults: thesis 5.2.1 plus the measured best choices).

    Attributes:
        cells: cells per axis, an int (cube) or ``(nx, ny, nz)``.
        extent: side of the cube in metres (cells are ``extent / n`` wide).
        z_offset: height of the cube centre above the normalised hip centre, metres.
        segments: number of time segments.
        delay: MHI delay ``M_delay`` in frames (value given to a touched cell).
        noise_p: a cell is touched in a frame when it holds at least this many points.
        spacing: maximum distance between consecutive points along a bone, metres.
        interframe: interpolate the moving skeleton between consecutive frames.
        interframe_step: maximum displacement of a point between sub-steps (default
            ``spacing``), metres.
        max_substeps: cap on the sub-step intervals per frame pair.
        history: ``'continuous'`` or ``'per_segment'`` (see the module docstring).
        clip_outside: clip points outside the cube onto the border cells instead of dropping.
        soft: vicinity update weight in [0, 1): after building, every untouched-or-lower cell
            next to a touched one gets ``soft`` times its face-neighbours' maximum (thesis
            ch. 8 idea; 0 = off). Not applied to short MH-STPs.
        normalization: the :class:`~mhstp_ros.normalization.Normalization` to apply.
    """

    cells: int | tuple[int, int, int] = 10
    extent: float = 2.0
    z_offset: float = 0.0
    segments: int = 3
    delay: int = 100
    noise_p: int = 1
    spacing: float = 0.025
    interframe: bool = True
    interframe_step: float | None = None
    max_substeps: int = 16
    history: str = 'continuous'
    clip_outside: bool = False
    soft: float = 0.0
    normalization: Normalization = field(default_factory=Normalization)

    @property
    def shape(self) -> tuple[int, int, int]:
        """Cells per axis ``(nx, ny, nz)``."""
        c = self.cells
        return (int(c), int(c), int(c)) if np.isscalar(c) else tuple(int(v) for v in c)

    @property
    def n_cells(self) -> int:
        """Cells of one time segment."""
        nx, ny, nz = self.shape
        return nx * ny * nz

    @property
    def n_features(self) -> int:
        """Length of the flattened MH-STP."""
        return self.segments * self.n_cells

    @property
    def step(self) -> float:
        """Inter-frame interpolation step in metres."""
        return self.spacing if self.interframe_step is None else float(self.interframe_step)

    def validate(self) -> None:
        """Raise :class:`ConfigError` naming the first invalid parameter."""
        shape = self.shape
        if len(shape) != 3 or min(shape) < 1:
            raise ConfigError(f'cells must be >= 1 per axis, got {self.cells!r}')
        checks = (
            ('extent', self.extent > 0), ('segments', self.segments >= 1),
            ('delay', self.delay >= 1), ('noise_p', self.noise_p >= 1),
            ('spacing', self.spacing > 0), ('interframe_step', self.step > 0),
            ('max_substeps', self.max_substeps >= 1), ('soft', 0 <= self.soft < 1),
            ('history', self.history in HISTORY_MODES),
        )
        for name, ok in checks:
            if not ok:
                raise ConfigError(f'invalid MH-STP parameter {name}={getattr(self, name)!r}')
        self.normalization.validate()

    def to_dict(self) -> dict:
        """JSON-able dict (for model metadata); inverse of :meth:`from_dict`."""
        d = asdict(self)
        d['cells'] = list(self.shape) if not np.isscalar(self.cells) else int(self.cells)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> MHSTPConfig:
        """Rebuild a config stored with :meth:`to_dict`; unknown keys are an error."""
        d = dict(d)
        norm = Normalization(**d.pop('normalization', {}))
        if isinstance(d.get('cells'), list):
            d['cells'] = tuple(d['cells'])
        try:
            cfg = cls(normalization=norm, **d)
        except TypeError as exc:
            raise ConfigError(f'bad MH-STP config: {exc}') from None
        cfg.validate()
        return cfg


# ----------------------------------------------------------------------------- low level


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
    with np.errstate(invalid='ignore'):
        f = [(points[:, a] - lo[a]) * scale[a] for a in range(3)]
        if config.clip_outside:
            valid = ~np.isnan(points).any(axis=1)
            f = [np.clip(fa, 0, n - 1) for fa, n in zip(f, (nx, ny, nz), strict=True)]
        else:
            valid = ((f[0] >= 0) & (f[0] < nx) & (f[1] >= 0) & (f[1] < ny)
                     & (f[2] >= 0) & (f[2] < nz))  # False for NaN
        # truncation == floor for the non-negative values that are kept
        i, j, k = (fa.astype(np.intp) for fa in f)
    return ((i * ny + j) * nz + k)[valid], valid


def touches(points: np.ndarray, frame: np.ndarray, n_frames: int,
            config: MHSTPConfig) -> tuple[np.ndarray, np.ndarray]:
    """Touched ``(frame, cell)`` pairs, sorted by frame then cell.

    Args:
        points: (N, 3) points (see :func:`~mhstp_ros.interpolation.interpolate_frames`).
        frame: (N,) frame of each point.
        n_frames: number of frames ``F``.
        config: grid and noise parameter ``noise_p``.

    Returns:
        ``(frames, cells)`` of the cells holding at least ``config.noise_p`` points in a frame.
    """
    index, valid = cell_indices(points, config)
    n_cells = config.n_cells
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
        history: ``'continuous'`` or ``'per_segment'`` (see the module docstring).

    Returns:
        (S, n_cells) float32 ``max(delay - (end_s - last_touch), 0)`` with ``end_s`` the last
        frame of segment ``s`` (0 where never touched).
    """
    n_seg = bounds.size - 1
    seg = np.searchsorted(bounds, frames, side='right') - 1
    last = np.full((n_seg, n_cells), -1, dtype=np.int64)
    np.maximum.at(last, (seg, cells), frames)
    if history == 'continuous':
        last = np.maximum.accumulate(last, axis=0)
    elif history != 'per_segment':
        raise ConfigError(f'history {history!r} is not one of {HISTORY_MODES}')
    end = (bounds[1:] - 1)[:, None]
    values = np.where(last >= 0, np.maximum(delay - (end - last), 0), 0)
    return values.astype(np.float32)


def scale_values(raw: np.ndarray) -> np.ndarray:
    """Map the non-zero values of one MH-STP to ``(0, 1]`` (see the module docstring)."""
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


# ----------------------------------------------------------------------------- batch API


def _check_sequence(positions: np.ndarray) -> np.ndarray:
    pos = np.asarray(positions, dtype=np.float64)
    if pos.ndim != 3 or pos.shape[1:] != (N_JOINTS, 3):
        raise ValueError(f'positions must have shape (frames, {N_JOINTS}, 3), got {pos.shape}')
    return pos


def reference_layout_lengths(present: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """(20,) drawn-bone lengths from reference bone lengths (``NaN`` where unknown)."""
    out = np.full(N_JOINTS, np.nan)
    for a, j in layout_edges(present):
        out[j] = effective_length(reference, a, j)
    return out


def sequence_layout(normalized: np.ndarray, config: MHSTPConfig,
                    reference: np.ndarray | None) -> PointLayout:
    """The point layout of one normalised sequence.

    Bone point counts come from the reference lengths when the skeleton is size-normalised
    (so batch and streaming use identical points), else from the longest observed bone.
    """
    present = np.isfinite(normalized).all(axis=2).any(axis=0)
    lengths = observed_lengths(normalized, present)
    if reference is not None:
        ref = reference_layout_lengths(present, reference)
        lengths = np.where(np.isfinite(ref), ref, lengths)
    return point_layout(present, lengths, config.spacing)


def sequence_touches(positions: np.ndarray, config: MHSTPConfig,
                     bone_lengths: np.ndarray | None = None
                     ) -> tuple[np.ndarray, np.ndarray, int]:
    """Normalise a sequence and return its touched ``(frames, cells)`` pairs and ``F``."""
    config.validate()
    pos = _check_sequence(positions)
    norm = normalize(pos, config.normalization, bone_lengths)
    ref = reference_lengths(config.normalization, bone_lengths)
    layout = sequence_layout(norm, config, ref)
    pts = skeleton_points(norm, layout)
    if config.interframe:
        rows, frame = interpolate_frames(pts, config.step, config.max_substeps)
    else:
        rows = pts.reshape(-1, 3)
        frame = np.repeat(np.arange(pts.shape[0], dtype=np.intp), pts.shape[1])
    frames, cells = touches(rows, frame, pos.shape[0], config)
    return frames, cells, pos.shape[0]


def raw_mhstp(positions: np.ndarray, config: MHSTPConfig | None = None, *,
              bone_lengths: np.ndarray | None = None) -> np.ndarray:
    """(segments, nx, ny, nz) float32 raw MHI values (frames) of one sequence."""
    config = config or MHSTPConfig()
    frames, cells, n_frames = sequence_touches(positions, config, bone_lengths)
    raw = mhi_from_touches(frames, cells, segment_bounds(n_frames, config.segments),
                           config.n_cells, config.delay, config.history)
    raw = raw.reshape((config.segments, *config.shape))
    return vicinity(raw, config.soft)


def full_mhstp(positions: np.ndarray, config: MHSTPConfig | None = None, *,
               bone_lengths: np.ndarray | None = None) -> np.ndarray:
    """(segments, nx, ny, nz) float32 MH-STP of one sequence, values scaled to [0, 1].

    Args:
        positions: (F, 20, 3) joint positions, internal frame, metres, ``NaN`` = missing.
        config: grid and normalisation parameters (default :class:`MHSTPConfig`).
        bone_lengths: (n_bones,) reference lengths from :func:`learn_bone_lengths` for
            ``size='learned'``; ``None`` falls back to the thesis' Table 7 lengths.
    """
    return scale_values(raw_mhstp(positions, config, bone_lengths=bone_lengths))


def mhstp_features(list_of_positions: Sequence[np.ndarray], config: MHSTPConfig | None = None,
                   bone_lengths: np.ndarray | None = None) -> np.ndarray:
    """(n, segments * n_cells) float32 flattened :func:`full_mhstp` of every sequence."""
    config = config or MHSTPConfig()
    out = np.zeros((len(list_of_positions), config.n_features), dtype=np.float32)
    for i, positions in enumerate(list_of_positions):
        out[i] = full_mhstp(positions, config, bone_lengths=bone_lengths).ravel()
    return out
