"""Short MH-STP windows of a whole recorded sequence at once: the batch stream engine.

The vectorised counterpart of feeding a recording frame by frame through a
:class:`~mhstp_ros.core.streaming.StreamEngine` with
:class:`~mhstp_ros.core.mhstp_stream.MHSTPStream` builders (what training does for every
clip): the same accepted frames, resets, windows and raw grids, computed with numpy over all
frames instead of one ``push`` per frame. The live
path keeps the per-frame engine; this one only serves recorded sequences, where every frame
is known in advance. Each causal rule of the stream has a whole-sequence form:

* frame checks (:func:`accepted_frames`): a frame is accepted when its time is finite, it has
  a finite joint and its time is after every earlier accepted frame's; a gap longer than
  ``max_gap_s`` starts a new *segment* (the engine's reset: fresh normalisation state);
* the joint-dropout hold: a missing joint takes its last tracked position within the segment
  if that is at most ``bridge`` frames old (a running maximum of the frames it was seen in);
* location: this frame's hip centre or the last known one (``per_frame``), the first known
  one (``first_frame``) or the running mean (``mean``), forward-filled over frames without
  hips, as cumulative sums;
* yaw ``robust``: the decaying yaw histogram is a first-order recursive filter over frames
  (``scipy.signal.lfilter``, the same multiply-add per frame as the stream), its robust
  estimate evaluated for all frames at once; ``first``: the first finite yaw;
* inter-frame sub-steps between consecutive frames of a segment at most the stream's
  ``max_gap`` apart; windows of ``window`` frames (or closed by time, as the engine does),
  a trailing partial window dropped (a recording ends without ``flush``).

Values agree with the stream's to the last bit on the data the property tests use
(``test/test_batch_windows.py``): both paths share the layout, point, interpolation and cell
code; only the order of a few reductions could differ.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mhstp_ros.core.interpolation import interpolate_frames, skeleton_points
from mhstp_ros.core.mhstp_config import MHSTPConfig, check_no_directions
from mhstp_ros.core.mhstp_stream import (
    INTERFRAME_MAX_GAP,
    YAW_HALFLIFE,
    stream_layout,
)
from mhstp_ros.core.motion_history import cell_indices
from mhstp_ros.core.normalization import (
    TARGET_YAW,
    YAW_BINS,
    SizeNormalizer,
    frame_yaws,
    reference_lengths,
    yaws_from_histograms,
)
from mhstp_ros.core.skeleton import JOINT_INDEX

__all__ = ['FrameCheck', 'SequenceWindows', 'accepted_frames', 'causal_normalize',
           'sequence_windows', 'window_spans']

_HC = JOINT_INDEX['hip_center']
_HL, _HR = JOINT_INDEX['hip_left'], JOINT_INDEX['hip_right']

#: Windows whose grids share one block of memory (bounds what one kept window holds alive).
_BLOCK_WINDOWS = 64


@dataclass
class FrameCheck:
    """Which frames of a recording the engine accepts, and where it resets.

    Attributes:
        accepted: (F,) bool, the frame is accepted.
        rejected: rejected frames per reason (:data:`~mhstp_ros.core.streaming.REJECT_REASONS`).
        segment: (F,) segment number of each accepted frame (-1 for rejected ones); a new
            segment starts after a gap longer than ``max_gap_s`` (a reset).
    """

    accepted: np.ndarray
    rejected: dict[str, int]
    segment: np.ndarray


def accepted_frames(times: np.ndarray, positions: np.ndarray, max_gap_s: float) -> FrameCheck:
    """The engine's frame checks and gap resets for a whole (F,) / (F, 20, 3) recording."""
    t = np.asarray(times, dtype=np.float64)
    finite_t = np.isfinite(t)
    has_joint = np.isfinite(positions).all(axis=2).any(axis=1)
    basic = finite_t & has_joint
    # a frame failing the basic checks changes nothing; one that passes them is accepted
    # when it is after every earlier such frame (a time_backwards one is not after the
    # latest accepted, so including it in the running maximum changes nothing)
    before = np.maximum.accumulate(np.where(basic, t, -np.inf))
    latest = np.concatenate([[-np.inf], before[:-1]])
    accepted = basic & (t > latest)
    rejected = {'bad_shape': 0, 'bad_time': int((~finite_t).sum()),
                'no_joints': int((finite_t & ~has_joint).sum()),
                'time_backwards': int((basic & ~accepted).sum())}
    idx = np.flatnonzero(accepted)
    seg = np.full(t.shape[0], -1, dtype=np.int64)
    if idx.size:
        seg[idx] = np.concatenate([[0], np.cumsum(np.diff(t[idx]) > max_gap_s)])
    return FrameCheck(accepted, rejected, seg)


def window_spans(times: np.ndarray, window_frames: int, window_s: float | None,
                 min_window_frames: int, capacity: int) -> np.ndarray:
    """(n, 2) ``[start, stop)`` frame spans of the complete windows of one segment.

    Frame mode: consecutive ``window_frames`` frames. Time mode: a window closes at the
    first frame where it has ``min_window_frames`` frames and spans ``window_s`` seconds, or
    at ``capacity`` frames (the builder's own count), as :meth:`StreamEngine.push` decides.
    """
    n = times.shape[0]
    if window_s is None:
        starts = np.arange(0, n - window_frames + 1, window_frames)
        return np.stack([starts, starts + window_frames], axis=1).reshape(-1, 2)
    spans = []
    start = 0
    while start < n:
        # first frame k >= start + min - 1 with times[k] - times[start] >= window_s - 1e-9
        first = start + min_window_frames - 1
        stop = start + capacity
        if first < min(n, stop):
            k = first + int(np.searchsorted(times[first:], times[start] + window_s - 1e-9,
                                            side='left'))
            # searchsorted on t >= x; recheck the rule exactly on the frame found
            while k < n and not times[k] - times[start] >= window_s - 1e-9:
                k += 1
            while k > first and times[k - 1] - times[start] >= window_s - 1e-9:
                k -= 1
            stop = min(stop, k + 1)
        if stop > n:
            break
        spans.append((start, stop))
        start = stop
    return np.array(spans, dtype=np.int64).reshape(-1, 2)


def _hold(pos: np.ndarray, max_frames: int) -> np.ndarray:
    """Each missing joint at its last tracked position if that is <= max_frames old."""
    seen = np.isfinite(pos).all(axis=2)
    if seen.all():
        return pos
    frames = np.arange(pos.shape[0])[:, None]
    last = np.maximum.accumulate(np.where(seen, frames, -1), axis=0)
    use = ~seen & (last >= 0) & (frames - last <= max_frames)
    if not use.any():
        return pos
    out = pos.copy()
    f, j = np.nonzero(use)
    out[f, j] = pos[last[f, j], j]
    return out


def _forward_index(ok: np.ndarray) -> np.ndarray:
    """(F,) index of the last frame <= f where ``ok`` holds, -1 before the first."""
    return np.maximum.accumulate(np.where(ok, np.arange(ok.shape[0]), -1))


def _causal_yaw(yaws: np.ndarray, decay: float) -> np.ndarray:
    """(F,) robust yaw estimate after each frame from the decaying yaw histogram."""
    from scipy.signal import lfilter

    n = yaws.shape[0]
    ok = np.isfinite(yaws)
    events = np.zeros((n, YAW_BINS, 3))
    f = np.flatnonzero(ok)
    y = yaws[f]
    b = np.floor((y + np.pi) / (2 * np.pi) * YAW_BINS).astype(np.intp) % YAW_BINS
    events[f, b, 0] = 1.0
    events[f, b, 1] = np.cos(y)
    events[f, b, 2] = np.sin(y)
    return yaws_from_histograms(lfilter([1.0], [1.0, -decay], events, axis=0))


def _rotate(pos: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """Rotate each frame by its angle about the vertical axis (as ``rotate_yaw`` per frame)."""
    c, s = np.cos(angles), np.sin(angles)
    rot = np.zeros((angles.shape[0], 3, 3))
    rot[:, 0, 0], rot[:, 0, 1], rot[:, 1, 0], rot[:, 1, 1] = c, -s, s, c
    rot[:, 2, 2] = 1.0
    return pos @ rot.transpose(0, 2, 1)


def causal_normalize(pos: np.ndarray, config: MHSTPConfig, size: SizeNormalizer | None,
                     yaw_decay: float) -> np.ndarray:
    """(F, 20, 3) joints of one segment normalised as the stream does, frame by frame.

    ``pos``: the segment's frames after the dropout hold; ``size``: the segment's size
    normaliser (``None``: no size normalisation).
    """
    norm = config.normalization
    if size is not None:
        pos = size(pos)
    if norm.location != 'none':
        centre = pos[:, _HC].copy()
        lost = np.isnan(centre).any(axis=1)
        centre[lost] = 0.5 * (pos[lost, _HL] + pos[lost, _HR])
        ok = ~np.isnan(centre).any(axis=1)
        if ok.any():
            if norm.location == 'per_frame':
                at = _forward_index(ok)
                offset = centre[np.maximum(at, 0)]
            elif norm.location == 'first_frame':
                first = int(np.argmax(ok))
                at = np.where(np.arange(ok.shape[0]) >= first, first, -1)
                offset = np.broadcast_to(centre[first], centre.shape)
            else:                                                  # 'mean'
                at = _forward_index(ok)
                sums = np.cumsum(np.where(ok[:, None], centre, 0.0), axis=0)
                counts = np.cumsum(ok)
                k = np.maximum(at, 0)
                offset = sums[k] / counts[k][:, None]
            pos = np.where((at >= 0)[:, None, None], pos - offset[:, None, :], pos)
    if norm.yaw != 'none':
        yaws = frame_yaws(pos, norm.facing_method)
        if norm.yaw == 'first':
            ok = np.isfinite(yaws)
            est = np.full(yaws.shape, np.nan)
            if ok.any():
                first = int(np.argmax(ok))
                est[first:] = yaws[first]
        else:
            est = _causal_yaw(yaws, yaw_decay)
        turn = np.isfinite(est)
        if turn.any():
            pos = pos.copy()
            pos[turn] = _rotate(pos[turn], TARGET_YAW - est[turn])
    return pos


def _grid_raws(config: MHSTPConfig, first: np.ndarray, norm: np.ndarray, times: np.ndarray,
               spans: np.ndarray, ref: np.ndarray | None) -> list[np.ndarray]:
    """Raw (nx, ny, nz) float32 grid of each window span of one normalised segment."""
    _, layout = stream_layout(first, config, ref)
    n = spans[-1, 1]                                   # frames after the last window: unused
    pts = skeleton_points(norm[:n], layout)            # (n, P, 3)
    if config.interframe:
        xyz, fr = interpolate_frames(pts, config.step, config.max_substeps,
                                     pair_ok=np.diff(times[:n]) <= INTERFRAME_MAX_GAP)
    else:
        xyz = pts.reshape(-1, 3)
        fr = np.repeat(np.arange(n, dtype=np.intp), pts.shape[1])
    index, valid = cell_indices(xyz, config)
    fr = fr[valid]
    n_cells = config.n_cells
    if config.noise_p > 1:
        keys, counts = np.unique(fr.astype(np.int64) * n_cells + index, return_counts=True)
        keys = keys[counts >= config.noise_p]
        fr, index = keys // n_cells, keys % n_cells
    win = np.full(n, -1, dtype=np.int64)
    for w, (a, b) in enumerate(spans):
        win[a:b] = w
    w_of = win[fr]
    keep = w_of >= 0
    fr, index, w_of = fr[keep], index[keep], w_of[keep]
    ends = spans[w_of, 1] - 1
    vals = np.maximum(config.delay - (ends - fr), 0).astype(np.float32)
    out = []
    for lo in range(0, spans.shape[0], _BLOCK_WINDOWS):
        hi = min(lo + _BLOCK_WINDOWS, spans.shape[0])
        block = np.zeros((hi - lo) * n_cells, dtype=np.float32)
        sel = (w_of >= lo) & (w_of < hi)
        np.maximum.at(block, (w_of[sel] - lo) * n_cells + index[sel], vals[sel])
        out.extend(block.reshape(hi - lo, *config.shape))
    return out


@dataclass
class SequenceWindows:
    """The windows of one recording (see :func:`sequence_windows`).

    Attributes:
        check: the frame checks (accepted frames, rejections, segments).
        frames: per window, the (n_frames,) indices into the recording of its frames.
        index: per window, its running number within its segment (the engine's
            ``ShortWindow.index``).
        raws: per grid (main first), per window, the raw (nx, ny, nz) float32 grid.
    """

    check: FrameCheck
    frames: list[np.ndarray]
    index: list[int]
    raws: list[list[np.ndarray]]


def sequence_windows(times: np.ndarray, positions: np.ndarray,
                     configs: Sequence[MHSTPConfig], bone_lengths: np.ndarray | None, *,
                     window_frames: int = 5, window_s: float | None = None,
                     max_gap_s: float = 1.0, min_window_frames: int = 2,
                     capacity: int | None = None,
                     yaw_halflife: float = YAW_HALFLIFE) -> SequenceWindows:
    """Every short window of one recording on each grid of ``configs``, as the engine gives.

    Args:
        times: (F,) frame times, s.
        positions: (F, 20, 3) float64 joints, ``NaN`` = missing (no infinite values: the
            caller streams those).
        configs: the window grids (main grid first); none may be a motion-direction grid.
        bone_lengths: the learned reference bone lengths (as the builders get them).
        window_frames: frames per window (frame mode).
        window_s: time mode's window span, s (``None``: frame mode).
        max_gap_s: a longer gap between accepted frames resets (a new segment).
        min_window_frames: time mode's fewest frames per window.
        capacity: the builders' frame count (``window_frames`` in frame mode, the time
            mode's cap otherwise).
        yaw_halflife: the streams' yaw histogram half-life, frames.
    """
    for c in configs:
        c.validate()
        check_no_directions(c, 'the batch window engine')
    times = np.asarray(times, dtype=np.float64)
    check = accepted_frames(times, positions, max_gap_s)
    cap = int(capacity or window_frames)
    decay = 0.5 ** (1.0 / yaw_halflife) if yaw_halflife > 0 else 1.0
    frames: list[np.ndarray] = []
    index: list[int] = []
    raws: list[list[np.ndarray]] = [[] for _ in configs]
    seg_of = check.segment
    order = np.flatnonzero(check.accepted)
    cuts = np.flatnonzero(np.diff(seg_of[order])) + 1
    for idx in np.split(order, cuts) if order.size else []:
        t = times[idx]
        spans = window_spans(t, int(window_frames), window_s, int(min_window_frames), cap)
        if spans.shape[0] == 0:
            continue
        n = int(spans[-1, 1])
        raw_pos = positions[idx[:n]]
        cache: dict = {}
        for g, cfg in enumerate(configs):
            norm_cfg = cfg.normalization
            pos = _hold(raw_pos, norm_cfg.bridge) if norm_cfg.bridge else raw_pos
            ref = reference_lengths(norm_cfg, bone_lengths)
            key = norm_cfg
            if key not in cache:
                size, _ = stream_layout(pos[0], cfg, ref)
                cache[key] = causal_normalize(pos, cfg, size, decay)
            raws[g].extend(_grid_raws(cfg, pos[0], cache[key], t, spans, ref))
        frames.extend(idx[a:b] for a, b in spans)
        index.extend(range(spans.shape[0]))
    return SequenceWindows(check, frames, index, raws)
