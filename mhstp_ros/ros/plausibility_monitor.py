"""Per-body plausibility over the last second of mapped skeletons (no rclpy).

:func:`mhstp_ros.msg_adapters.plausibility.check_plausibility` judges the frames of one body
and names the likely cause of a skeleton that is not human (wrong units, joint order, axes).
One frame can mislead (a person bending down), so the adapter node keeps each body's frames
of the last :data:`WINDOW_S` seconds (source stamps) and judges them together once per
:data:`WINDOW_S`; the verdict stands until the next judgement. Bodies not seen for
:data:`FORGET_S` seconds on the receive clock are dropped.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np

from mhstp_ros.msg_adapters.plausibility import Plausibility, check_plausibility

#: Frames judged together and the interval between judgements (s of source time).
WINDOW_S = 1.0
#: A body's history is dropped after this long without a frame (s, receive clock).
FORGET_S = 5.0


@dataclass
class _BodyHistory:
    frames: deque[tuple[float, np.ndarray]] = field(default_factory=deque)
    last_judged: float = -np.inf
    verdict: Plausibility | None = None
    received: float = 0.0


class PlausibilityMonitor:
    """The latest plausibility verdict of every body, judged once per second of frames."""

    def __init__(self, window_s: float = WINDOW_S, forget_s: float = FORGET_S) -> None:
        self.window_s = window_s
        self.forget_s = forget_s
        self._bodies: dict[int, _BodyHistory] = {}

    def add(self, body: int, stamp_s: float, positions: np.ndarray, now: float
            ) -> Plausibility | None:
        """Add one (20, 3) frame of ``body``; the body's current verdict (``None``: not yet).

        Args:
            body: body id.
            stamp_s: the frame's source stamp (s).
            positions: (20, 3) canonical positions (m), ``NaN`` for a missing joint.
            now: receive time on a monotonic clock (s).
        """
        for other in [b for b, h in self._bodies.items() if now - h.received > self.forget_s]:
            del self._bodies[other]
        h = self._bodies.setdefault(body, _BodyHistory())
        if h.frames and stamp_s < h.frames[-1][0]:  # stamps went back: a new stream
            h.frames.clear()
            h.last_judged = -np.inf
        h.received = now
        h.frames.append((stamp_s, positions))
        while h.frames and stamp_s - h.frames[0][0] > self.window_s:
            h.frames.popleft()
        first = h.frames[0][0]
        span_full = stamp_s - first >= 0.5 * self.window_s
        if span_full and stamp_s - h.last_judged >= self.window_s:
            h.verdict = check_plausibility(np.stack([p for _, p in h.frames]))
            h.last_judged = stamp_s
        return h.verdict

    def implausible(self) -> dict[int, Plausibility]:
        """Bodies whose current verdict names a likely cause."""
        return {b: h.verdict for b, h in self._bodies.items()
                if h.verdict is not None and not h.verdict.ok}
