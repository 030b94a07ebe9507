"""Live run segmentation: the per-body state that cuts a window stream into runs.

A *run* is the stretch of non-neutral windows of one body between neutral poses. It ends when
``confirm_windows`` neutral windows follow it, when it reaches ``max_run_windows``, at a
tracking gap, when the body is forgotten or at the end of the stream. With a splitter
(:class:`~mhstp_ros.online.run_split.RunSplitter`) an open run is also cut where the splitter
finds the boundary between two actions that followed one another without rest: the part
before it ends at once (reason ``split``) and the rest stays open. :class:`RunTracker` keeps
what the run classifier needs of each body's current run (window vectors for stage 1, raw
grids and frames for stage 2) and hands back each ended run as a :class:`Run`.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from mhstp_ros.core.streaming import ShortWindow
from mhstp_ros.errors import ConfigError
from mhstp_ros.online.run_split import RunSplitter
from mhstp_ros.online.windows import compact_window

__all__ = ['Run', 'RunTracker']


@dataclass
class Run:
    """One ended run of one body, ready to be classified.

    Attributes:
        body: body id.
        vecs: (T, D) window vectors of the run's non-neutral windows (stage 1).
        raws: raw grids of every window from the run's first to its last non-neutral one
            (neutral blips inside included: they age the motion history); ``n_frames`` and
            ``extras`` (extra-grid windows) likewise.
        frames: with ``keep_frames``: the frames of the context windows before the run and of
            its windows (see :meth:`positions`); ``after`` the frames of the confirming
            neutral windows after it, at most ``context`` of them.
        t_start, t_end: span of the run's windows (s); t_decided: stream time it ended (s).
        reason: why it ended (``neutral``, ``split``, ``max_run``, ``gap``, ``flush``,
            ``forget``).
        short: fewer than ``min_run_windows`` non-neutral windows.
    """

    body: int
    vecs: np.ndarray
    raws: list
    n_frames: list
    extras: list
    frames: list
    after: list
    t_start: float
    t_end: float
    t_decided: float
    reason: str
    short: bool

    def positions(self) -> np.ndarray | None:
        """(F, 20, 3) frames of the run with its context, or ``None`` without frames."""
        if not self.frames and not self.after:
            return None
        return np.concatenate([*self.frames, *self.after])


@dataclass
class _Open:
    raws: list = field(default_factory=list)      # every window from the run's start
    n_frames: list = field(default_factory=list)
    extras: list = field(default_factory=list)    # their extra-grid windows (arm grid)
    vecs: list = field(default_factory=list)      # non-neutral windows only
    kept: list = field(default_factory=list)      # index into raws of each of vecs
    marks: list = field(default_factory=list)     # the splitter's value of every raws window
    starts: list = field(default_factory=list)    # t_start of every raws window
    ends: list = field(default_factory=list)      # t_end of every raws window
    pending: list = field(default_factory=list)   # neutral windows not yet confirmed
    pending_marks: list = field(default_factory=list)
    frames: list = field(default_factory=list)    # with keep_frames: frames, context first
    n_context: int = 0                            # context windows at the head of frames
    t_start: float = math.nan
    t_end: float = math.nan


@dataclass
class _Body:
    run: _Open | None = None
    recent: deque = field(default_factory=deque)  # frames of the last idle windows
                                                  # (maxlen = the tracker's context)


class RunTracker:
    """Per-body run segmentation of a window stream (not thread-safe).

    Args:
        confirm_windows: neutral windows that end a run.
        min_run_windows: runs with fewer non-neutral windows are marked ``short``.
        max_run_windows: a run this long ends at once (``reason='max_run'``).
        context: windows of idle frames kept before a run, and confirming windows' frames
            given after it (the batch stage 2 reads them); 0 without ``keep_frames``.
        keep_frames: keep the frames of the run's windows (windows must carry them).
        splitter: cuts an open run between two actions without rest (``None``: never).
    """

    def __init__(self, *, confirm_windows: int, min_run_windows: int, max_run_windows: int,
                 context: int = 0, keep_frames: bool = False,
                 splitter: RunSplitter | None = None):
        self.splitter = splitter
        self.confirm_windows = int(confirm_windows)
        self.min_run_windows = int(min_run_windows)
        self.max_run_windows = int(max_run_windows)
        self.keep_frames = bool(keep_frames)
        self.context = int(context) if self.keep_frames else 0
        self._bodies: dict[int, _Body] = {}

    @property
    def bodies(self) -> list[int]:
        """Bodies with state."""
        return list(self._bodies)

    def see(self, body: int) -> None:
        """Create the state of ``body`` if it has none (a body exists from its first frame)."""
        if body not in self._bodies:
            self._bodies[body] = _Body(recent=deque(maxlen=self.context))

    def check_window(self, win: ShortWindow) -> None:
        """Raise :class:`ConfigError` if ``win`` lacks the frames this tracker keeps."""
        if self.keep_frames and win.positions is None:
            raise ConfigError('the batch stage 2 needs windows with their frames (an engine '
                              'with keep_frames=True, as WindowStage.new_engine makes)')

    def push_window(self, body: int, win: ShortWindow, vec: np.ndarray,
                    neutral: bool, score: float | None = None) -> list[Run]:
        """Feed one window of ``body`` with its vector and neutral decision; ended runs.

        ``score``: the window's neutral score when already computed (the splitter's mark;
        else the splitter computes it from ``vec``).
        """
        self.check_window(win)
        self.see(body)
        st = self._bodies[body]
        run = st.run
        split = self.splitter
        if neutral:
            if run is not None:
                run.pending.append(win)
                if split is not None:
                    run.pending_marks.append(split.mark_window(win, vec, score))
                if len(run.pending) >= self.confirm_windows:
                    return self._end(body, st, win.t_end, 'neutral')
            else:
                st.recent.append(win.positions)      # a no-op without context
            return []
        if run is None:
            run = st.run = _Open(t_start=win.t_start)
            if self.keep_frames:
                run.frames.extend(st.recent)
                run.n_context = len(st.recent)
                st.recent.clear()
        if split is not None:
            run.marks.extend(run.pending_marks)
            run.marks.append(split.mark_window(win, vec, score))
            run.pending_marks.clear()
        for w in (*run.pending, win):   # a neutral blip inside the action: history only
            run.raws.append(compact_window(w.raw))
            run.n_frames.append(w.n_frames)
            run.extras.append(w.extra)
            run.starts.append(w.t_start)
            run.ends.append(w.t_end)
            if self.keep_frames:
                run.frames.append(w.positions)
        run.pending.clear()
        run.kept.append(len(run.raws) - 1)
        run.vecs.append(vec)
        run.t_end = win.t_end
        if len(run.vecs) >= self.max_run_windows:
            return self._end(body, st, win.t_end, 'max_run')
        if split is not None:
            cut = split.split_point(run.marks, run.kept)
            if cut is not None:
                return [self._split(body, run, cut, win.t_end)]
        return []

    def _split(self, body: int, run: _Open, cut: int, t: float) -> Run:
        """End the part of the open ``run`` before raws window ``cut``; the rest stays open.

        The window at ``cut`` (the boundary, most like rest) is the first one of the part
        that stays open; up to ``context`` windows from it on are the ended part's frames
        after it, and the ended part's last ``context`` windows the open part's context.
        """
        n_vec = sum(1 for k in run.kept if k < cut)
        c0 = run.n_context
        frames = run.frames
        part = Run(body=body, vecs=np.stack(run.vecs[:n_vec]), raws=run.raws[:cut],
                   n_frames=run.n_frames[:cut], extras=run.extras[:cut],
                   frames=frames[:c0 + cut], after=frames[c0 + cut:c0 + cut + self.context],
                   t_start=run.t_start, t_end=run.ends[cut - 1], t_decided=t,
                   reason='split', short=n_vec < self.min_run_windows)
        ctx = min(self.context, c0 + cut)
        run.frames = frames[c0 + cut - ctx:] if self.keep_frames else []
        run.n_context = ctx if self.keep_frames else 0
        run.raws, run.n_frames, run.extras = run.raws[cut:], run.n_frames[cut:], \
            run.extras[cut:]
        run.marks, run.starts, run.ends = run.marks[cut:], run.starts[cut:], run.ends[cut:]
        run.vecs = run.vecs[n_vec:]
        run.kept = [k - cut for k in run.kept[n_vec:]]
        run.t_start = run.starts[0]
        return part

    def gap(self, body: int, t: float) -> list[Run]:
        """A tracking gap: end the pending run at ``t`` and drop the idle context."""
        self.see(body)
        st = self._bodies[body]
        out = self._end(body, st, t, 'gap') if st.run is not None else []
        st.recent.clear()            # frames before a gap are no context for what follows
        return out

    def flush(self, t: float) -> list[Run]:
        """End of stream: end every body's pending run at ``t``."""
        out: list[Run] = []
        for body, st in list(self._bodies.items()):
            out.extend(self._end(body, st, t, 'flush'))
        return out

    def flush_body(self, body: int, t: float) -> list[Run]:
        """End of stream for one body: end its pending run at ``t`` (state kept)."""
        st = self._bodies.get(body)
        return [] if st is None else self._end(body, st, t, 'flush')

    def open_since(self, body: int) -> float | None:
        """``t_start`` of the body's open run, or ``None`` when it has none."""
        st = self._bodies.get(body)
        return None if st is None or st.run is None else st.run.t_start

    def open_run(self, body: int) -> Run | None:
        """A snapshot of the body's open run so far (reason ``open``), ``None`` without one.

        The run stays open; the snapshot holds its windows up to the last non-neutral one
        (what the early warning scores, :mod:`mhstp_ros.online.early_warning`).
        """
        st = self._bodies.get(body)
        run = None if st is None else st.run
        if run is None or not run.vecs:
            return None
        return self._as_run(body, run, run.t_end, 'open', after=[], copy=True)

    def ending_run(self, body: int) -> Run | None:
        """The run the body's open run becomes if its pending neutral windows confirm the end.

        Given only right after the window that makes the run's inputs final (its ``after``
        frames complete: ``max(context, 1)`` pending neutral windows) while the end is not
        yet confirmed (fewer than ``confirm_windows``); else ``None``. It is what
        :meth:`push_window` hands back (reason ``neutral``) if the next windows are
        neutral too, but for ``t_decided`` (``nan``), so the run can be decided while the
        confirmation is awaited (:meth:`mhstp_ros.online.feeds.RunDecider.prepare`).
        """
        st = self._bodies.get(body)
        run = None if st is None else st.run
        if run is None or not run.vecs:
            return None
        n = len(run.pending)
        if n != max(self.context, 1) or n >= self.confirm_windows:
            return None
        return self._as_run(body, run, math.nan, 'neutral', copy=True)

    def forget(self, body: int, t: float) -> list[Run]:
        """The body left: end its pending run at ``t`` and drop its state."""
        st = self._bodies.pop(body, None)
        return [] if st is None else self._end(body, st, t, 'forget')

    def _end(self, body: int, st: _Body, t: float, reason: str) -> list[Run]:
        run, st.run = st.run, None
        if run is None:
            return []
        # the confirming neutral windows are the context before the next run
        st.recent.extend(w.positions for w in run.pending)
        if not run.vecs:
            return []
        return [self._as_run(body, run, t, reason)]

    def _as_run(self, body: int, run: _Open, t_decided: float, reason: str, *,
                after: list | None = None, copy: bool = False) -> Run:
        """The :class:`Run` of an open run's windows (``copy``: the run stays open).

        ``after``: the frames after it (default: those of its pending neutral windows, at
        most ``context``); one constructor for ended runs, decided-ahead ones and
        snapshots, so they agree.
        """
        if after is None:
            after = ([w.positions for w in run.pending[:self.context]]
                     if self.keep_frames else [])
        lists = (run.raws, run.n_frames, run.extras, run.frames)
        raws, n_frames, extras, frames = (list(x) for x in lists) if copy else lists
        return Run(body=body, vecs=np.stack(run.vecs), raws=raws, n_frames=n_frames,
                   extras=extras, frames=frames, after=after, t_start=run.t_start,
                   t_end=run.t_end, t_decided=t_decided, reason=reason,
                   short=len(run.vecs) < self.min_run_windows)
