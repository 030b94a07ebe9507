"""Where an open run splits between two actions that followed one another without rest.

The neutral-pose SVM ends a run only after ``confirm_windows`` neutral windows; a person who
goes from one action straight into the next passes through a pose that is only nearly
neutral, or neutral for fewer windows, and the two actions would merge into one late run.
A :class:`RunSplitter` marks every window of an open run with the SVM's neutral score (its
decision function: > 0 neutral) and cuts the run at a *dip*: a window whose score,
averaged with its two neighbours (the score flickers around zero where a person passes
through rest), is at least ``level`` and the highest such average of the ``settle``
windows either side, with at least ``min_part`` non-neutral windows before it. The cut
waits until ``min_part`` non-neutral windows follow the dip too, so the tail of an action
after a pause is never cut off as a fragment of its own; then the part before the dip is
decided at once, a few windows after the boundary instead of after the next rest.

A :class:`MotionSplitter` marks each window with its motion instead (minus the mean joint
speed of its frames) and cuts at a motion minimum: repetitions of one gesture performed in a
row pass no rest pose between them, but the body slows down where one ends and the next
begins. The same dip rule applies, with the level a speed (m/s) a minimum must stay under.

A :class:`EitherSplitter` cuts where the first of two splitters would (``split_on``
``both``: a neutral-score dip or a motion minimum).

A splitter needs only each window's vector (or frames), so every holder of the same windows
(the segmenter and the classifier node, or one session) cuts the same runs.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

__all__ = ['EitherSplitter', 'MotionSplitter', 'RunSplitter', 'window_speed']


class RunSplitter:
    """Cut an open run at a dip of the neutral score (see the module docstring).

    Args:
        score: ``score(vecs)`` (n,) neutral scores of window vectors (n, D), > 0 neutral.
        level: the least (three-window mean) neutral score of a dip; ``0``: the dip is
            about as neutral as not.
        min_part: non-neutral windows each part needs: the cut is made when the part
            after the dip has them.
        settle: windows either side a dip must top.
        min_before: non-neutral windows the part before the dip needs (``None``:
            ``min_part``); the part after it still needs ``min_part`` (the decision waits
            for them).
    """

    def __init__(self, score: Callable[[np.ndarray], np.ndarray], *, level: float,
                 min_part: int, settle: int = 2, min_before: int | None = None):
        if not math.isfinite(level):
            raise ValueError(f'level must be finite, got {level}')
        self.score = score
        self.level = float(level)
        self.min_part = max(1, int(min_part))
        self.settle = max(1, int(settle))
        self.min_before = self.min_part if min_before is None else max(1, int(min_before))

    def mark(self, vec: np.ndarray) -> float:
        """The value the tracker keeps for one window (its neutral score)."""
        return float(self.score(np.asarray(vec)[None])[0])

    def mark_window(self, win, vec: np.ndarray, score: float | None = None) -> float:
        """:meth:`mark` of a :class:`~mhstp_ros.core.streaming.ShortWindow` with its vector.

        ``score``: the window's neutral score when already computed.
        """
        return self.mark(vec) if score is None else float(score)

    def split_point(self, marks: Sequence[float], kept: Sequence[int]) -> int | None:
        """Index of the window where the open run splits, or ``None``.

        Args:
            marks: :meth:`mark` of every window of the open run, in order.
            kept: indices (ascending) of its non-neutral windows; the last one is the
                window just added.
        """
        s = self.settle
        need = max(s, self.min_part)
        if len(kept) < self.min_before + need:
            return None
        # a dip becomes a cut when the need-th non-neutral window after it arrives: only
        # the windows between the last need + 1 non-neutral ones are new candidates
        def smooth(j: int) -> float:
            near = marks[max(0, j - 1):j + 2]
            return sum(near) / len(near)

        for d in range(max(1, kept[-need - 1]), kept[-need]):
            v = smooth(d)
            if v < self.level or any(smooth(j) > v for j in range(max(0, d - s), d + s + 1)):
                continue
            if sum(1 for k in kept if k < d) >= self.min_before:
                return d
        return None


def window_speed(positions: np.ndarray | None, times: np.ndarray | None) -> float:
    """Mean joint speed (m/s) over a window's frames, ``nan`` without two finite frames.

    Per pair of successive frames, the mean over the joints tracked in both of their
    displacement over the time between them; the median over the pairs (one jittery frame
    does not make a window fast).
    """
    if positions is None or times is None or len(times) < 2:
        return math.nan
    p = np.asarray(positions, dtype=np.float64)
    dt = np.diff(np.asarray(times, dtype=np.float64))
    step = np.linalg.norm(np.diff(p, axis=0), axis=2)          # (F-1, J)
    ok = np.isfinite(step) & (dt[:, None] > 0)
    n = ok.sum(axis=1)
    good = n > 0
    if not good.any():
        return math.nan
    mean = np.where(ok, step, 0.0).sum(axis=1)[good] / n[good] / dt[good]
    return float(np.median(mean))


class MotionSplitter(RunSplitter):
    """Cut an open run at a motion minimum (see the module docstring).

    A window's mark is minus its :func:`window_speed`, so a dip is a local speed minimum;
    ``max_speed`` (m/s) is the fastest a cut window may be (three-window mean). Windows
    must carry their frames (the engine's ``keep_frames``); a window without them is marked
    as fast (never a cut).

    Args:
        max_speed: the fastest (three-window mean) speed of a motion minimum that cuts.
        min_part, settle, min_before: as :class:`RunSplitter`.
    """

    def __init__(self, *, max_speed: float, min_part: int, settle: int = 2,
                 min_before: int | None = None):
        if not math.isfinite(max_speed) or max_speed <= 0:
            raise ValueError(f'max_speed must be a positive speed (m/s), got {max_speed}')
        super().__init__(self._no_score, level=-float(max_speed), min_part=min_part,
                         settle=settle, min_before=min_before)
        self.max_speed = float(max_speed)

    @staticmethod
    def _no_score(vecs: np.ndarray) -> np.ndarray:
        raise TypeError('a MotionSplitter marks windows by their frames (mark_window)')

    def mark_window(self, win, vec: np.ndarray, score: float | None = None) -> float:
        """Minus the window's :func:`window_speed` (``-inf`` without frames)."""
        v = window_speed(getattr(win, 'positions', None), getattr(win, 'times', None))
        return -v if math.isfinite(v) else -math.inf


class EitherSplitter:
    """Cut where either of two splitters would; the earlier cut when both would.

    A window's mark is the pair of the two splitters' marks.
    """

    def __init__(self, first: RunSplitter, second: RunSplitter):
        self.first, self.second = first, second

    def mark_window(self, win, vec: np.ndarray, score: float | None = None
                    ) -> tuple[float, float]:
        """Both splitters' marks of the window."""
        return (self.first.mark_window(win, vec, score),
                self.second.mark_window(win, vec, score))

    def split_point(self, marks: Sequence[tuple[float, float]], kept: Sequence[int]
                    ) -> int | None:
        """The earlier of the two splitters' cuts (:meth:`RunSplitter.split_point`)."""
        cuts = [c for c in (self.first.split_point([m[0] for m in marks], kept),
                            self.second.split_point([m[1] for m in marks], kept))
                if c is not None]
        return min(cuts) if cuts else None
