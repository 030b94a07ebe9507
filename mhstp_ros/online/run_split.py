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

The splitter needs only each window's vector, so every holder of the same windows (the
segmenter and the classifier node, or one session) cuts the same runs.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

__all__ = ['RunSplitter']


class RunSplitter:
    """Cut an open run at a dip of the neutral score (see the module docstring).

    Args:
        score: ``score(vecs)`` (n,) neutral scores of window vectors (n, D), > 0 neutral.
        level: the least (three-window mean) neutral score of a dip; ``0``: the dip is
            about as neutral as not.
        min_part: non-neutral windows each part needs: the cut is made when the part
            after the dip has them.
        settle: windows either side a dip must top.
    """

    def __init__(self, score: Callable[[np.ndarray], np.ndarray], *, level: float,
                 min_part: int, settle: int = 2):
        if not math.isfinite(level):
            raise ValueError(f'level must be finite, got {level}')
        self.score = score
        self.level = float(level)
        self.min_part = max(1, int(min_part))
        self.settle = max(1, int(settle))

    def mark(self, vec: np.ndarray) -> float:
        """The value the tracker keeps for one window (its neutral score)."""
        return float(self.score(np.asarray(vec)[None])[0])

    def split_point(self, marks: Sequence[float], kept: Sequence[int]) -> int | None:
        """Index of the window where the open run splits, or ``None``.

        Args:
            marks: :meth:`mark` of every window of the open run, in order.
            kept: indices (ascending) of its non-neutral windows; the last one is the
                window just added.
        """
        s = self.settle
        need = max(s, self.min_part)
        if len(kept) < self.min_part + need:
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
            if sum(1 for k in kept if k < d) >= self.min_part:
                return d
        return None
