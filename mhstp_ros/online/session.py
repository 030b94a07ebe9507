"""Live recognition over one stream of many bodies: frames in, decisions out.

A :class:`RecognitionSession` chains the three stages of :mod:`mhstp_ros.online.feeds` in
one process: the :class:`~mhstp_ros.online.feeds.WindowFeed` (per-body stream engine), the
:class:`~mhstp_ros.online.feeds.SegmentFeed` (neutral SVM and run tracker) and the
:class:`~mhstp_ros.online.feeds.RunDecider` (run classifier). The pipeline nodes run the
same three objects, one per process.

With ``detector.enabled`` the decisions are the action points of the model's
:class:`~mhstp_ros.online.point_detector.PointTracker` (one per repetition of a gesture) instead
of one per neutral-pose run; the runs are still tracked (segments) but not decided.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Iterable
from typing import TYPE_CHECKING

import numpy as np

from mhstp_ros.core.stage_messages import FORGET, WINDOW, WindowMessage
from mhstp_ros.core.streaming import ShortWindow, StreamEngine
from mhstp_ros.online.decision import Decision
from mhstp_ros.online.early_warning import EarlySettings, EarlyWarning
from mhstp_ros.online.feeds import RunDecider, SegmentFeed, WindowFeed
from mhstp_ros.online.runs import RunTracker

if TYPE_CHECKING:  # annotations only: the recognizer imports this module and passes itself
    from mhstp_ros.online.recognizer import OnlineRecognizer

__all__ = ['RecognitionSession']


class RecognitionSession:
    """Live recognition over one stream of many bodies (not thread-safe).

    Args:
        recognizer: a trained :class:`~mhstp_ros.online.recognizer.OnlineRecognizer`.
        confirm_windows, min_run_windows, max_run_windows, split_level: override the
            model's run segmentation (see
            :class:`~mhstp_ros.online.config.SegmentationConfig`; ``split_level`` ``nan``:
            no split).
        keep_short_labels: runs shorter than ``min_run_windows`` are normally dropped as
            fragments; with labels here they are classified, and a decision with one of
            these labels is reported anyway (``reason`` ending ``+short``). The recognizer
            node passes its danger labels, so a short dangerous motion is not lost.
        early: early-warning settings; with them, open runs are scored while they go on
            and :meth:`push` also returns provisional decisions (``provisional=True``;
            :mod:`mhstp_ros.online.early_warning`). ``None`` (default): off.
        early_labels: the classes that may raise a provisional decision (``None``: all).
    """

    def __init__(self, recognizer: OnlineRecognizer, *, confirm_windows: int | None = None,
                 min_run_windows: int | None = None, max_run_windows: int | None = None,
                 split_level: float | None = None, keep_short_labels: Iterable[str] = (),
                 early: EarlySettings | None = None, early_labels: Iterable[str] | None = None):
        self.recognizer = recognizer
        self.segments = SegmentFeed(recognizer, confirm_windows=confirm_windows,
                                    min_run_windows=min_run_windows,
                                    max_run_windows=max_run_windows, split_level=split_level)
        self.decider = RunDecider(recognizer, keep_short_labels)
        self.feed = WindowFeed(recognizer)
        self.early = None if early is None else EarlyWarning(
            recognizer, early, early_labels, min_run_windows=self.tracker.min_run_windows)
        # an inner model of the training calibrations has the detector unfitted: runs decide
        detector = getattr(recognizer, 'detector_', None)
        self.points = detector.new_tracker(recognizer.windows_) \
            if detector is not None and detector.fitted else None

    @property
    def engine(self) -> StreamEngine:
        """The per-body stream engine (of the window feed)."""
        return self.feed.engine

    @property
    def tracker(self) -> RunTracker:
        """The per-body run tracker (of the segment feed)."""
        return self.segments.tracker

    @property
    def keep_short_labels(self) -> frozenset[str]:
        """Labels of short runs that are decided and reported anyway."""
        return self.decider.keep_short_labels

    @property
    def n_windows(self) -> int:
        """Windows fed so far."""
        return self.segments.n_windows

    @property
    def n_discarded_runs(self) -> int:
        """Short runs dropped as fragments."""
        return self.decider.n_discarded_runs

    @property
    def n_kept_short_runs(self) -> int:
        """Short runs reported because of their label."""
        return self.decider.n_kept_short_runs

    @property
    def confirm_windows(self) -> int:
        """Neutral windows that end a run (the session's setting)."""
        return self.tracker.confirm_windows

    @property
    def min_run_windows(self) -> int:
        """Shortest run (windows) the session decides."""
        return self.tracker.min_run_windows

    @property
    def max_run_windows(self) -> int:
        """Longest run (windows) before it is decided at once."""
        return self.tracker.max_run_windows

    @property
    def rejected(self) -> Counter[str]:
        """Rejected frames by reason (see :data:`mhstp_ros.core.streaming.REJECT_REASONS`)."""
        return self.feed.rejected

    @property
    def bodies(self) -> list[int]:
        """Bodies with state."""
        return self.tracker.bodies

    def push(self, body: int, t: float, positions: np.ndarray) -> list[Decision]:
        """Feed one frame of one body; returns the decisions it triggered (usually none).

        Raises:
            DataError: malformed frame (counted in :attr:`rejected`; state unchanged).
        """
        messages = self.feed.push(body, t, positions)
        self.tracker.see(body)                  # a body exists from its first frame
        out: list[Decision] = []
        for m in messages:                       # a gap event first, then the window
            out += self._decide(self.segments.feed(m)[0])
            if m.kind == WINDOW:
                out += self._check_open(body, m.window) + self._point(body, m.window)
            elif self.points is not None:
                self.points.reset(body)
        return out

    def push_window(self, body: int, win: ShortWindow, vec: np.ndarray | None = None, *,
                    neutral: bool | None = None, score: float | None = None
                    ) -> list[Decision]:
        """Feed one already built short window of ``body``.

        This is what :meth:`push` does once the engine completes a window; it is public to
        replay precomputed windows (training-time calibration). ``vec``: its window vector
        and ``neutral`` / ``score``: the neutral SVM's decision / score on it, if already
        computed (a score also spares the run splitter its own evaluation).
        """
        runs, _ = self.segments.feed_window(body, win, vec, neutral=neutral, score=score)
        return self._decide(runs) + self._check_open(body, win) + self._point(body, win)

    def flush(self, t: float) -> list[Decision]:
        """End of stream: decide every body's pending run (decided at time ``t``)."""
        return self._decide(self.segments.flush_all(t)[0])

    def forget(self, body: int) -> list[Decision]:
        """The body left: decide its pending run and drop its state."""
        events = self.feed.forget(body)
        # a body the engine never saw (windows pushed directly) still has a run to end
        m = events[0] if events else WindowMessage(FORGET, body, math.nan)
        out = self._decide(self.segments.feed(m)[0])
        if self.early is not None:
            self.early.forget(body)
        if self.points is not None:
            self.points.forget(body)
        return out

    def _point(self, body: int, win: ShortWindow) -> list[Decision]:
        """The detector's action point after ``win`` (none without the detector)."""
        return [] if self.points is None else self.points.push(body, win)

    def _decide(self, runs) -> list[Decision]:
        if self.points is not None:
            return []                            # the detector decides instead of the runs
        decisions = self.decider.decide(runs)
        return decisions if self.early is None else self.early.settle(decisions)

    def _check_open(self, body: int, win: ShortWindow) -> list[Decision]:
        """The early warning's provisional decision after ``win`` joined an open run."""
        if self.early is None:
            return []
        run = self.tracker.open_run(body)
        if run is None or run.t_end != win.t_end:   # neutral window: the run did not grow
            return []
        d = self.early.check(run, win.t_end)
        return [] if d is None else [d]
