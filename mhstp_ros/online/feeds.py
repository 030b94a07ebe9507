"""The three stages of live recognition as separate objects, one per pipeline node.

:class:`WindowFeed` (features) turns frames into short windows and body events,
:class:`SegmentFeed` (segmenter, and the classifier with the neutral verdict given) cuts each
body's windows into runs, :class:`RunDecider` (classifier) decides each ended run. They talk
through :class:`~mhstp_ros.core.stage_messages.WindowMessage` objects, which the message codec
(:mod:`mhstp_ros.msg_adapters.short_mhstp`) carries between processes unchanged.
:class:`~mhstp_ros.online.session.RecognitionSession` chains the three in one process, so
the logic of a stage exists once whichever way it runs.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Iterable
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

from mhstp_ros.core.stage_messages import (
    FLUSH,
    FORGET,
    GAP,
    WINDOW,
    SegmentEvent,
    WindowMessage,
)
from mhstp_ros.core.streaming import ShortWindow
from mhstp_ros.online.classification import PreparedOutcome
from mhstp_ros.online.decision import Decision
from mhstp_ros.online.runs import Run

if TYPE_CHECKING:  # annotations only: the recognizer imports the session, which imports this
    from mhstp_ros.online.recognizer import OnlineRecognizer

__all__ = ['RunDecider', 'SegmentFeed', 'WindowFeed']


class WindowFeed:
    """Frames of many bodies in, window messages and body events out (not thread-safe).

    Wraps the model's per-body :class:`~mhstp_ros.core.streaming.StreamEngine`; a tracking
    gap (the engine reset a body) becomes a :data:`GAP` event at the body's last frame
    before the gap, so the run that was pending is decided where it really ended.
    """

    def __init__(self, recognizer: OnlineRecognizer):
        self.engine = recognizer.windows_.new_engine()

    @property
    def rejected(self) -> Counter[str]:
        """Rejected frames by reason (see :data:`mhstp_ros.core.streaming.REJECT_REASONS`)."""
        return self.engine.rejected

    @property
    def bodies(self) -> list[int]:
        """Bodies with state."""
        return self.engine.bodies

    def last_time(self, body: int) -> float | None:
        """Time of the body's last accepted frame (s), ``None`` for an unknown body."""
        return self.engine.last_time(body)

    def push(self, body: int, t: float, positions: np.ndarray) -> list[WindowMessage]:
        """Feed one (20, 3) frame of ``body`` at ``t`` (s): a gap event, then a window.

        Usually returns nothing; a :data:`GAP` event when this frame follows a tracking gap,
        a :data:`WINDOW` message when it completes a window (both, in that order, possible).

        Raises:
            DataError: malformed frame (counted in :attr:`rejected`; state unchanged).
        """
        engine = self.engine
        before = engine.resets[body]
        last = engine.last_time(body)
        win = engine.push(body, t, positions)
        out: list[WindowMessage] = []
        if engine.resets[body] != before:
            out.append(WindowMessage(GAP, body, float(t) if last is None else last))
        if win is not None:
            out.append(WindowMessage(WINDOW, body, win.t_end, win))
        return out

    def forget(self, body: int) -> list[WindowMessage]:
        """The body left: a :data:`FORGET` event at its last frame (none if unknown)."""
        last = self.engine.last_time(body)
        self.engine.forget(body)
        return [] if last is None else [WindowMessage(FORGET, body, last)]

    def flush(self, t: float | None = None) -> list[WindowMessage]:
        """End of stream: a :data:`FLUSH` event per body, at ``t`` or (``None``) its last frame."""
        return [WindowMessage(FLUSH, b, self.engine.last_time(b) if t is None else float(t))
                for b in self.engine.bodies]


class SegmentFeed:
    """Window messages in, ended runs and start / end events out (not thread-safe).

    The segmenter computes each window's neutral verdict (:meth:`classify`); the classifier
    passes the verdict that travelled with the window, so both hold the same runs.

    Args:
        recognizer: a trained :class:`~mhstp_ros.online.recognizer.OnlineRecognizer`.
        confirm_windows, min_run_windows, max_run_windows, split_level: override the
            model's run segmentation (see
            :class:`~mhstp_ros.online.config.SegmentationConfig`; ``split_level`` ``nan``:
            no split).
    """

    def __init__(self, recognizer: OnlineRecognizer, *, confirm_windows: int | None = None,
                 min_run_windows: int | None = None, max_run_windows: int | None = None,
                 split_level: float | None = None):
        self.recognizer = recognizer
        self.tracker = recognizer.new_tracker(confirm_windows=confirm_windows,
                                              min_run_windows=min_run_windows,
                                              max_run_windows=max_run_windows,
                                              split_level=split_level)
        self.n_windows = 0
        #: windows that never arrived (gaps in a body's window numbers, see :meth:`feed`)
        self.n_missing_windows = 0
        #: body -> (number its next window must have, ``t_end`` of its last window)
        self._expected: dict[int, tuple[int, float]] = {}

    def classify(self, win: ShortWindow) -> tuple[np.ndarray, bool]:
        """The window's stage-1 vector and the neutral SVM's verdict on it."""
        rec = self.recognizer
        vec = rec.window_vector(win.raw)
        return vec, bool(rec.neutral_windows(vec[None])[0])

    def neutral(self, win: ShortWindow) -> bool:
        """True when the neutral SVM calls ``win`` a neutral pose."""
        return self.classify(win)[1]

    def feed(self, m: WindowMessage, neutral: bool | None = None, *,
             vec: np.ndarray | None = None) -> tuple[list[Run], list[SegmentEvent]]:
        """Feed one message; the runs it ended and the start / end events.

        A window whose number shows that windows of its body were lost first ends the run
        in progress at the last window that arrived (reason ``gap``, see :meth:`_missed`).

        Args:
            m: a window or a body event.
            neutral: the window's neutral verdict when known (else computed).
            vec: the window's vector when already computed (:meth:`classify`).
        """
        if m.kind == WINDOW:
            missed = self._missed(m.body, m.window)
            runs, events = self.feed_window(m.body, m.window, vec, neutral=neutral)
            return missed + runs, [_end_event(r) for r in missed] + events
        tracker = self.tracker
        if m.kind == GAP:
            runs = tracker.gap(m.body, m.t)
            self._expected[m.body] = (0, m.t)       # the engine numbers afresh after a gap
        elif m.kind == FORGET:
            runs = tracker.forget(m.body, m.t)
            self._expected.pop(m.body, None)
        else:
            assert m.kind == FLUSH
            runs = tracker.flush_body(m.body, m.t)
        return runs, [_end_event(r) for r in runs]

    def _missed(self, body: int, win: ShortWindow) -> list[Run]:
        """Runs ended because windows of ``body`` before ``win`` never arrived.

        The features stage numbers each body's windows 0, 1, 2, ... from its first frame
        after a reset (a gap event says so). A window whose number is not the next one
        means windows were lost on the way (a stage restarted, a reader queue overflowed):
        the run in progress is then decided at the last window that arrived, as at a
        tracking gap, instead of being joined to motion seconds later. The first window
        seen of a body (e.g. after this stage restarted) is accepted with any number.
        """
        expected = self._expected.get(body)
        self._expected[body] = (int(win.index) + 1, float(win.t_end))
        if expected is None or int(win.index) == expected[0]:
            return []
        self.n_missing_windows += max(1, int(win.index) - expected[0])
        return self.tracker.gap(body, expected[1])

    def feed_window(self, body: int, win: ShortWindow, vec: np.ndarray | None = None, *,
                    neutral: bool | None = None, score: float | None = None
                    ) -> tuple[list[Run], list[SegmentEvent]]:
        """Feed one short window of ``body`` (its vector and verdict computed if not given).

        ``score``: the neutral SVM's score of the window if already computed (``neutral``
        is then ``score > 0`` unless given); the run splitter marks the window with it.
        """
        tracker = self.tracker
        tracker.check_window(win)
        self.n_windows += 1
        if vec is None:
            vec = self.recognizer.window_vector(win.raw)
        if score is not None:
            score = float(score)
            if neutral is None:
                neutral = score > 0
        elif neutral is None:
            # the neutral score once: the verdict and the run splitter's mark
            score = float(self.recognizer.neutral_scores(vec[None])[0])
            neutral = score > 0
        was_open = tracker.open_since(body) is not None
        runs = tracker.push_window(body, win, vec, neutral, score)
        events: list[SegmentEvent] = []
        if not neutral and not was_open:
            # a run opens on its first non-neutral window (and may end on it: max_run 1)
            events.append(SegmentEvent(body, 'start', win.t_end, win.t_start, win.t_end,
                                       'motion'))
        events.extend(_end_event(r) for r in runs)
        since = tracker.open_since(body)
        if since is not None and any(r.reason == 'split' for r in runs):
            # the rest of a split run stays open: it starts where the ended part stopped
            events.append(SegmentEvent(body, 'start', win.t_end, since, win.t_end, 'split'))
        return runs, events

    def flush_all(self, t: float) -> tuple[list[Run], list[SegmentEvent]]:
        """End of stream for every body with state: pending runs ended at ``t``."""
        runs = self.tracker.flush(t)
        return runs, [_end_event(r) for r in runs]


def _end_event(run: Run) -> SegmentEvent:
    reason = f'{run.reason}+short' if run.short else run.reason
    return SegmentEvent(run.body, 'end', run.t_decided, run.t_start, run.t_end, reason)


class RunDecider:
    """Ended runs in, decisions out (stage 1, routing, stage 2, novelty).

    Args:
        recognizer: a trained :class:`~mhstp_ros.online.recognizer.OnlineRecognizer`.
        keep_short_labels: runs shorter than ``min_run_windows`` are normally dropped as
            fragments; with labels here they are classified, and a decision with one of
            these labels is reported anyway (``reason`` ending ``+short``). The nodes pass
            the danger labels, so a short dangerous motion is not lost.
    """

    def __init__(self, recognizer: OnlineRecognizer, keep_short_labels: Iterable[str] = ()):
        self.recognizer = recognizer
        self.keep_short_labels = frozenset(str(x) for x in keep_short_labels)
        self.n_discarded_runs = 0
        self.n_kept_short_runs = 0
        #: runs decided ahead (:meth:`prepare`), and those whose outcome a decision used
        self.n_prepared = 0
        self.n_prepared_used = 0
        self._prepared: dict[int, PreparedOutcome] = {}
        self._decided_start: dict[int, float] = {}   # body -> t_start of its last decided run

    def prepare(self, run: Run) -> bool:
        """Decide ``run`` ahead of its end; False if there was nothing to do.

        ``run`` is a :meth:`RunTracker.ending_run
        <mhstp_ros.online.runs.RunTracker.ending_run>` snapshot. The outcome is kept
        for the body (one per body, the newest) and used by
        :meth:`decide` when the run that ends there has the same inputs, so the decision
        is the one :meth:`decide` alone makes; a run that goes on instead wastes it.
        Nothing is done for a short run that would be dropped unseen, or for a run of the
        body that was decided already (a snapshot that waited behind its own decision).
        """
        if run.short and not self.keep_short_labels:
            return False
        if self._decided_start.get(run.body, -math.inf) >= run.t_start:
            return False
        self._prepared[run.body] = self.recognizer.classifier_.prepare(
            run.vecs, run.raws, run.n_frames, extras=run.extras, positions=run.positions())
        self.n_prepared += 1
        return True

    def decide(self, runs: Iterable[Run]) -> list[Decision]:
        """Decisions of ended runs; short runs only when their label is kept."""
        out = []
        for run in runs:
            prepared = self._prepared.pop(run.body, None)
            self._decided_start[run.body] = max(run.t_start,
                                                self._decided_start.get(run.body, -math.inf))
            if run.short and not self.keep_short_labels:
                self.n_discarded_runs += 1
                continue
            used = self.recognizer.classifier_.n_prepared_used
            d = self.recognizer.decide(run.vecs, run.raws, run.n_frames, body=run.body,
                                       t_start=run.t_start, t_end=run.t_end,
                                       t_decided=run.t_decided, reason=run.reason,
                                       extras=run.extras, positions=run.positions(),
                                       prepared=prepared)
            self.n_prepared_used += self.recognizer.classifier_.n_prepared_used - used
            if run.short:
                if d.label not in self.keep_short_labels and \
                        d.rejected_label not in self.keep_short_labels:
                    self.n_discarded_runs += 1
                    continue
                self.n_kept_short_runs += 1
                d = replace(d, reason=f'{d.reason}+short')
            out.append(d)
        return out
