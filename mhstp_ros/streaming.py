"""Per-body stream engine: timestamped frames in, short MH-STP windows out.

A :class:`StreamEngine` keeps one small state per tracked body. Frames arrive one at a time
(``push(body, t, positions)``); every ``window_frames`` accepted frames of a body (default 5,
thesis 4.3), or, with ``window_s`` set, as soon as a window spans at least ``window_s``
seconds (for low or irregular rate drivers: the Azure Kinect ROS driver publishes bodies at
5 Hz by default), the body's frames of that window are turned into one short MH-STP and
returned as a :class:`ShortWindow` with its time span.

Robustness rules (every rejection is counted by reason in :attr:`StreamEngine.rejected`
and raised as :class:`~mhstp_ros.errors.DataError`, and never changes the body's state):

* ``bad_shape``: positions not (20, 3); ``bad_time``: time not finite;
* ``no_joints``: no joint with three finite coordinates (all NaN);
* ``time_backwards``: time earlier than, or equal to, the body's previous accepted frame.

A gap longer than ``max_gap_s`` between two accepted frames of a body resets that body's
state first (counted in :attr:`StreamEngine.resets`): a window never spans a tracking loss.
Bodies appear on their first frame and disappear with :meth:`StreamEngine.forget`.
Memory per body is bounded: one window of frames (at most ``max_window_frames``).

The short MH-STP itself (:func:`mhstp_grid_fn`) is the one-segment raw MH-STP
(:func:`mhstp_ros.mhstp.raw_mhstp`) of the window's frames, starting from an empty grid;
training runs its samples through this same engine, so training and live recognition see
identical features. :func:`superpose_windows` rebuilds the raw full MH-STP of a run from its
windows (thesis 4.4, Figure 33), also for windows of different frame counts (time mode).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from mhstp_ros.errors import ConfigError, DataError
from mhstp_ros.skeleton import N_JOINTS

#: Reasons a frame can be rejected (keys of :attr:`StreamEngine.rejected`).
REJECT_REASONS: tuple[str, ...] = ('bad_shape', 'bad_time', 'no_joints', 'time_backwards')

#: ``grid_fn(times (n,), positions (n, 20, 3)) -> raw short MH-STP grid``.
GridFn = Callable[[np.ndarray, np.ndarray], np.ndarray]


def mhstp_grid_fn(config=None, bone_lengths: np.ndarray | None = None) -> GridFn:
    """Grid function of the stream engine: one-segment raw MH-STP of a window's frames.

    Args:
        config: :class:`mhstp_ros.mhstp.MHSTPConfig` (its ``segments`` and ``soft`` are
            overridden to 1 and 0: a short MH-STP is one raw segment).
        bone_lengths: reference bone lengths for size normalisation.
    """
    from mhstp_ros.mhstp import MHSTPConfig, raw_mhstp

    cfg = replace(config or MHSTPConfig(), segments=1, soft=0.0)
    cfg.validate()

    def grid(times: np.ndarray, positions: np.ndarray) -> np.ndarray:
        return raw_mhstp(positions, cfg, bone_lengths=bone_lengths)[0]
    return grid


def superpose_windows(raws: Sequence[np.ndarray] | np.ndarray,
                      n_frames: Sequence[int] | np.ndarray) -> np.ndarray:
    """Raw full MH-STP of consecutive short windows (thesis Figure 33).

    Walking from the first window to the last: age everything so far by the next window's
    frame count (values are frames of motion history, clipped at 0), then overwrite every
    cell where the next window is non-zero. Equivalent vectorised form: each cell takes its
    value from the *last* window where it is non-zero, minus the frames of all later windows.

    Args:
        raws: (W, ...) raw short MH-STPs (MHI values, not scaled).
        n_frames: (W,) frames of each window.

    Returns:
        The raw grid (same shape as one window), float32.
    """
    raws = np.asarray(raws, dtype=np.float32)
    n = np.asarray(n_frames, dtype=np.float64)
    if raws.ndim < 2 or n.shape != (raws.shape[0],):
        raise ValueError(f'need (W, ...) windows and (W,) frame counts, got {raws.shape} '
                         f'and {n.shape}')
    later = np.concatenate([np.cumsum(n[::-1])[::-1][1:], [0.0]])   # frames after window w
    nonzero = raws > 0
    w = raws.shape[0]
    last = w - 1 - np.argmax(nonzero[::-1], axis=0)                  # last non-zero window
    any_nz = nonzero.any(axis=0)
    val = np.take_along_axis(raws, last[None], axis=0)[0] - later[last]
    return np.where(any_nz, np.maximum(val, 0.0), 0.0).astype(np.float32)


@dataclass
class ShortWindow:
    """One short MH-STP of a body.

    Attributes:
        body: body id.
        raw: raw (un-scaled) short MH-STP grid, as :func:`mhstp_ros.mhstp.short_mhstps`.
        t_start: time of the window's first frame (s); t_end: time of its last frame (s).
        n_frames: frames in the window.
        index: running window number of the body since its last reset.
    """

    body: int
    raw: np.ndarray
    t_start: float
    t_end: float
    n_frames: int
    index: int


@dataclass
class _BodyState:
    times: np.ndarray
    positions: np.ndarray
    n: int = 0
    last_t: float = -np.inf
    n_windows: int = 0
    n_frames_total: int = 0
    extra: dict = field(default_factory=dict)


class StreamEngine:
    """Frames of many bodies in, short MH-STP windows out (see the module docstring).

    Args:
        grid_fn: computes the raw short MH-STP of one window's frames.
        window_frames: frames per window (frame-count mode, default 5).
        window_s: if set, close a window once it spans at least this many seconds
            (time mode) instead of counting frames; needs at least ``min_window_frames``.
        max_gap_s: a longer gap between two frames of a body resets that body.
        min_window_frames: time mode: fewest frames a window may have (default 2).
        max_window_frames: time mode: a window is closed at this many frames regardless of
            its span (bounds memory on a very high rate stream).
    """

    def __init__(self, grid_fn: GridFn, *, window_frames: int = 5, window_s: float | None = None,
                 max_gap_s: float = 1.0, min_window_frames: int = 2,
                 max_window_frames: int = 64):
        if window_frames < 1:
            raise ConfigError(f'window_frames must be >= 1, got {window_frames}')
        if window_s is not None and not window_s > 0:
            raise ConfigError(f'window_s must be > 0, got {window_s}')
        if not max_gap_s > 0:
            raise ConfigError(f'max_gap_s must be > 0, got {max_gap_s}')
        if not 1 <= min_window_frames <= max_window_frames:
            raise ConfigError('need 1 <= min_window_frames <= max_window_frames, got '
                              f'{min_window_frames} and {max_window_frames}')
        self.grid_fn = grid_fn
        self.window_frames = int(window_frames)
        self.window_s = None if window_s is None else float(window_s)
        self.max_gap_s = float(max_gap_s)
        self.min_window_frames = int(min_window_frames)
        self.max_window_frames = int(max_window_frames)
        self._cap = self.window_frames if self.window_s is None else self.max_window_frames
        self._bodies: dict[int, _BodyState] = {}
        self.rejected: Counter[str] = Counter()
        self.resets: Counter[int] = Counter()
        self.accepted = 0

    @property
    def bodies(self) -> list[int]:
        """Ids of the bodies with state."""
        return list(self._bodies)

    def _new_state(self) -> _BodyState:
        return _BodyState(np.empty(self._cap), np.empty((self._cap, N_JOINTS, 3)))

    def _reject(self, reason: str, detail: str) -> None:
        self.rejected[reason] += 1
        raise DataError(f'{reason}: {detail}')

    def validate(self, body: int, t: float, positions: np.ndarray) -> np.ndarray:
        """The frame as a float (20, 3) array, or raise :class:`DataError` (counted)."""
        try:
            pos = np.asarray(positions, dtype=np.float64)
        except (TypeError, ValueError):
            self._reject('bad_shape', 'positions are not numeric')
        if pos.shape != (N_JOINTS, 3):
            self._reject('bad_shape', f'positions must be ({N_JOINTS}, 3), got {pos.shape}')
        try:
            t = float(t)
        except (TypeError, ValueError):
            self._reject('bad_time', f'time {t!r} is not a number')
        if not np.isfinite(t):
            self._reject('bad_time', f'time {t} is not finite')
        if not np.isfinite(pos).all(axis=1).any():
            self._reject('no_joints', f'body {body} at t={t:.3f}: no finite joint')
        st = self._bodies.get(body)
        if st is not None and t <= st.last_t:
            self._reject('time_backwards',
                         f'body {body}: t={t:.6f} s is not after the previous frame '
                         f't={st.last_t:.6f} s')
        return pos

    def push(self, body: int, t: float, positions: np.ndarray) -> ShortWindow | None:
        """Add one frame; returns the window it completes, if any.

        Raises:
            DataError: the frame is malformed (see :data:`REJECT_REASONS`); nothing changed.
        """
        pos = self.validate(body, t, positions)
        t = float(t)
        st = self._bodies.get(body)
        if st is None:
            st = self._bodies[body] = self._new_state()
        elif t - st.last_t > self.max_gap_s:
            self.resets[body] += 1
            st = self._bodies[body] = self._new_state()
        self.accepted += 1
        st.times[st.n] = t
        st.positions[st.n] = pos
        st.n += 1
        st.last_t = t
        st.n_frames_total += 1
        if self.window_s is None:
            done = st.n >= self.window_frames
        else:
            span = t - st.times[0]
            done = ((span >= self.window_s - 1e-9 and st.n >= self.min_window_frames)
                    or st.n >= self.max_window_frames)
        if not done:
            return None
        return self._close(body, st)

    def _close(self, body: int, st: _BodyState) -> ShortWindow:
        times, positions = st.times[:st.n].copy(), st.positions[:st.n].copy()
        raw = self.grid_fn(times, positions)
        win = ShortWindow(body, raw, float(times[0]), float(times[-1]), st.n, st.n_windows)
        st.n_windows += 1
        st.n = 0
        return win

    def pending_frames(self, body: int) -> int:
        """Frames of ``body`` waiting for their window to complete."""
        st = self._bodies.get(body)
        return 0 if st is None else st.n

    def last_time(self, body: int) -> float | None:
        """Time of the last accepted frame of ``body`` (``None`` if unknown)."""
        st = self._bodies.get(body)
        return None if st is None else float(st.last_t)

    def forget(self, body: int) -> None:
        """Drop a body's state (it left the scene); unknown ids are ignored."""
        self._bodies.pop(body, None)

    def reset(self) -> None:
        """Drop every body's state (rejection counters are kept)."""
        self._bodies.clear()
