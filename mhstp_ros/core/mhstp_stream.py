"""Frame-by-frame short MH-STPs of one tracked body (:class:`MHSTPStream`), constant memory.

The streaming counterpart of :func:`mhstp_ros.core.mhstp.short_mhstps`: the same points,
cells and motion-history values (:mod:`mhstp_ros.core.motion_history`), with a causal
normalisation that uses past frames only. :mod:`mhstp_ros.core.streaming` runs one per body.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mhstp_ros.core.interpolation import (
    PointLayout,
    interpolate_pair,
    point_layout,
    reference_layout_lengths,
    skeleton_points,
)
from mhstp_ros.core.mhstp_config import MHSTPConfig, check_no_directions
from mhstp_ros.core.motion_history import cell_indices
from mhstp_ros.core.normalization import (
    TARGET_YAW,
    THESIS_BONE_LENGTHS,
    YAW_BINS,
    SizeNormalizer,
    frame_yaws,
    reference_lengths,
    rotate_yaw,
    size_normalizer,
    yaw_from_histogram,
)
from mhstp_ros.core.skeleton import JOINT_INDEX, N_JOINTS, NITE_TO_CANONICAL
from mhstp_ros.errors import ConfigError

__all__ = ['INTERFRAME_MAX_GAP', 'YAW_HALFLIFE', 'MHSTPStream', 'ShortMHSTP', 'stream_layout']

#: Default half-life (frames) of the stream's decaying yaw histogram.
YAW_HALFLIFE = 300.0
#: Default longest time (s) between two frames that are interpolated between.
INTERFRAME_MAX_GAP = 0.5

_HC, _SC = JOINT_INDEX['hip_center'], JOINT_INDEX['shoulder_center']
_HL, _HR = JOINT_INDEX['hip_left'], JOINT_INDEX['hip_right']
_SL, _SR = JOINT_INDEX['shoulder_left'], JOINT_INDEX['shoulder_right']


def _frame_yaw(pos: np.ndarray, method: int) -> float:
    """Facing yaw of one (20, 3) frame; same value as :func:`frame_yaws`, less overhead."""
    if method == 3:
        return float(frame_yaws(pos[None], 3)[0])
    if method == 1:
        o, p, q = pos[_SC].tolist(), pos[_HR].tolist(), pos[_HL].tolist()  # cross(b, a)
    else:
        o = pos[_HC] if not np.isnan(pos[_HC]).any() else 0.5 * (pos[_HL] + pos[_HR])
        o, p, q = o.tolist(), pos[_SL].tolist(), pos[_SR].tolist()  # cross(a, b)
    b0, b1, b2 = p[0] - o[0], p[1] - o[1], p[2] - o[2]
    a0, a1, a2 = q[0] - o[0], q[1] - o[1], q[2] - o[2]
    fx = b1 * a2 - b2 * a1
    fy = b2 * a0 - b0 * a2
    if not np.hypot(fx, fy) > 1e-9:  # also False for NaN
        return float('nan')
    return float(np.arctan2(fy, fx))


_NITE_MASK = np.zeros(N_JOINTS, dtype=bool)
_NITE_MASK[[JOINT_INDEX[c] for c in NITE_TO_CANONICAL.values()]] = True


def stream_layout(first: np.ndarray, config: MHSTPConfig, reference: np.ndarray | None
                  ) -> tuple[SizeNormalizer | None, PointLayout]:
    """Size normaliser and point layout of a stream, fixed by its first frame with a joint.

    The joint layout is the 20-joint Kinect one if the (20, 3) ``first`` frame has a joint
    outside the 15 NiTE joints, else NiTE's. Bone point counts come from the ``reference``
    lengths (1.5 x the thesis lengths where unknown): a stream cannot look ahead at the
    longest observed bone as the batch MH-STP does.
    """
    finite = np.isfinite(first).all(axis=1)
    full = np.ones(N_JOINTS, dtype=bool) if (finite & ~_NITE_MASK).any() else _NITE_MASK
    # size normalisation walks the whole skeleton; only the drawn layout is a subset
    present = full & config.joint_mask
    size = None
    if reference is not None:
        size = size_normalizer(full, reference)                # cached per layout
        lengths = reference_layout_lengths(present, reference)
    else:
        lengths = np.full(N_JOINTS, np.nan)
    bound = 1.5 * reference_layout_lengths(present, THESIS_BONE_LENGTHS)
    lengths = np.where(np.isfinite(lengths), lengths, bound)
    return size, point_layout(present, lengths, config.spacing)


@dataclass
class ShortMHSTP:
    """One short MH-STP emitted by :class:`MHSTPStream`.

    Attributes:
        raw: (nx, ny, nz) float32 raw MHI values (``delay`` = touched in the last frame).
        t_start: time of the window's first frame, seconds.
        t_end: time of the window's last frame, seconds.
        n_frames: frames in the window (``window``, fewer only from :meth:`MHSTPStream.flush`).
    """

    raw: np.ndarray
    t_start: float
    t_end: float
    n_frames: int


class MHSTPStream:
    """Frame-by-frame builder of short MH-STPs for one tracked body, constant memory.

    ``push`` normalises each frame using past data only, adds the frame's skeleton points
    (and the sub-steps from the previous frame) to the current window's last-touch grid and
    returns a :class:`ShortMHSTP` every ``window`` frames (else ``None``).

    Streaming normalisation (causal; otherwise as :func:`~mhstp_ros.core.normalization.normalize`):

    * size: as in batch (per frame);
    * location ``'per_frame'``: this frame's hip centre (the last known one when the hips are
      missing); ``'first_frame'``: the first known; ``'mean'``: running mean of the past;
    * yaw ``'robust'``: the robust histogram estimate of thesis-method yaws over the past
      frames, the histogram decaying with half-life ``yaw_halflife`` frames so it follows a
      person who turns; ``'first'``: the first frame's yaw; ``'none'``.

    The joint layout (20-joint Kinect or 15-joint NiTE) is fixed by the first frame with any
    joint. Frames more than ``max_gap`` seconds apart are not interpolated between. A joint
    missing in a frame keeps its last tracked position for up to ``normalization.bridge``
    frames (the causal counterpart of the batch path's
    :func:`~mhstp_ros.core.normalization.bridge_gaps`).
    """

    def __init__(self, config: MHSTPConfig | None = None, window: int = 5,
                 bone_lengths: np.ndarray | None = None, *,
                 yaw_halflife: float = YAW_HALFLIFE, max_gap: float = INTERFRAME_MAX_GAP):
        self.config = config or MHSTPConfig()
        self.config.validate()
        check_no_directions(self.config, 'the streaming MH-STP')
        if window < 1:
            raise ConfigError(f'window must be >= 1 frame, got {window}')
        self.window = int(window)
        self.bone_lengths = bone_lengths
        self.yaw_decay = 0.5 ** (1.0 / yaw_halflife) if yaw_halflife > 0 else 1.0
        self.max_gap = float(max_gap)
        self._ref = reference_lengths(self.config.normalization, bone_lengths)
        self.reset()

    def reset(self) -> None:
        """Forget everything (new person or lost track)."""
        self._layout: PointLayout | None = None
        self._size: SizeNormalizer | None = None
        self._last = np.full(self.config.n_cells, -1, dtype=np.int64)
        self._n = 0
        self._t_start = 0.0
        self._t_prev: float | None = None
        self._prev_points: np.ndarray | None = None
        self._centre: np.ndarray | None = None
        self._centre_sum = np.zeros(3)
        self._centre_count = 0
        self._yaw_hist = np.zeros((YAW_BINS, 3))
        self._yaw_first: float | None = None
        # joint-dropout hold (_hold): frames pushed, the last frame with every joint, and
        # for joints seen in frames with dropouts their last position and frame number
        self._frames_in = 0
        self._full: np.ndarray | None = None
        self._full_at = -1
        self._held = np.full((N_JOINTS, 3), np.nan)
        self._held_at = np.full(N_JOINTS, -1, dtype=np.int64)

    def _hold(self, pos: np.ndarray, max_frames: int) -> np.ndarray:
        """``pos`` with each missing joint at its last position if tracked <= max_frames ago.

        A frame with every joint only records itself (one check: the common case costs
        about 2 us); per-joint bookkeeping happens in frames with dropouts.
        """
        self._frames_in += 1
        n = self._frames_in
        if np.isfinite(pos).all():
            self._full, self._full_at = pos.copy(), n
            return pos
        if self._full is not None:          # joints last seen in the last complete frame
            older = self._held_at < self._full_at
            self._held[older] = self._full[older]
            self._held_at[older] = self._full_at
        seen = np.isfinite(pos).all(axis=1)
        self._held[seen] = pos[seen]
        self._held_at[seen] = n
        use = ~seen & (self._held_at >= 0) & (n - self._held_at <= max_frames)
        if not use.any():
            return pos
        pos = pos.copy()
        pos[use] = self._held[use]
        return pos

    def _init_layout(self, pos: np.ndarray) -> None:
        self._size, self._layout = stream_layout(pos, self.config, self._ref)

    def _normalize(self, pos: np.ndarray) -> np.ndarray:
        norm = self.config.normalization
        if self._size is not None:
            pos = self._size(pos[None])[0]
        if norm.location != 'none':
            centre = pos[_HC]
            if np.isnan(centre).any():
                centre = 0.5 * (pos[_HL] + pos[_HR])
            if not np.isnan(centre).any():
                self._centre_sum += centre
                self._centre_count += 1
                if norm.location == 'per_frame' or self._centre is None:
                    self._centre = centre
                if norm.location == 'mean':
                    self._centre = self._centre_sum / self._centre_count
            if self._centre is not None:
                pos = pos - self._centre
        if norm.yaw != 'none':
            yaw = _frame_yaw(pos, norm.facing_method)
            if norm.yaw == 'first':
                if self._yaw_first is None and np.isfinite(yaw):
                    self._yaw_first = yaw
                est = self._yaw_first
            else:
                self._yaw_hist *= self.yaw_decay
                if np.isfinite(yaw):
                    b = int(np.floor((yaw + np.pi) / (2 * np.pi) * YAW_BINS)) % YAW_BINS
                    self._yaw_hist[b] += (1.0, np.cos(yaw), np.sin(yaw))
                est = yaw_from_histogram(self._yaw_hist)
            if est is not None and np.isfinite(est):
                pos = rotate_yaw(pos, TARGET_YAW - est)
        return pos

    def push(self, t: float, positions: np.ndarray) -> ShortMHSTP | None:
        """Add one frame (``(20, 3)`` joints, internal frame, ``NaN`` = missing) at time ``t``.

        Returns the window's :class:`ShortMHSTP` when this frame completes it, else ``None``.
        """
        pos = np.asarray(positions, dtype=np.float64)
        if pos.shape != (N_JOINTS, 3):
            raise ValueError(f'positions must have shape ({N_JOINTS}, 3), got {pos.shape}')
        bridge = self.config.normalization.bridge
        if bridge:
            pos = self._hold(pos, bridge)
        if self._layout is None:
            if not np.isfinite(pos).any():
                return self._advance(t)
            self._init_layout(pos)
        pos = self._normalize(pos)
        points = skeleton_points(pos[None], self._layout)
        cfg = self.config
        prev = self._prev_points
        if prev is not None and self._t_prev is not None and t - self._t_prev > self.max_gap:
            prev = None
        if cfg.interframe and prev is not None:
            xyz = interpolate_pair(prev, points[0], cfg.step, cfg.max_substeps)
        else:
            xyz = points[0]
        index, _ = cell_indices(xyz, cfg)
        if cfg.noise_p <= 1:
            self._last[index] = self._n
        else:
            counts = np.bincount(index, minlength=cfg.n_cells)
            self._last[counts >= cfg.noise_p] = self._n
        self._prev_points = points[0]
        return self._advance(t)

    def _advance(self, t: float) -> ShortMHSTP | None:
        if self._n == 0:
            self._t_start = float(t)
        self._t_prev = float(t)
        self._n += 1
        if self._n < self.window:
            return None
        return self._emit()

    def _emit(self) -> ShortMHSTP:
        cfg = self.config
        last = self._last
        raw = np.where(last >= 0, np.maximum(cfg.delay - (self._n - 1 - last), 0), 0)
        short = ShortMHSTP(raw.astype(np.float32).reshape(cfg.shape), self._t_start,
                           float(self._t_prev), self._n)
        self._last = np.full(cfg.n_cells, -1, dtype=np.int64)
        self._n = 0
        return short

    def flush(self) -> ShortMHSTP | None:
        """Emit the current partial window (end of stream), or ``None`` if it is empty."""
        return self._emit() if self._n > 0 else None
