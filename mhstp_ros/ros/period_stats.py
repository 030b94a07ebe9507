"""What a node did over the last diagnostics period, and the level that follows (no rclpy).

:class:`PeriodStats` counts inputs, outputs, rejections (by reason), dropped input frames and
processing times, and :meth:`PeriodStats.close` turns one period into a :class:`PeriodReport`
and starts the next. Rejections and dropped frames raise WARN only in the period they
happen, so the level clears once the cause is gone; ``no_input_warn_s`` raises WARN while
no input has arrived for that long. Times are seconds on a monotonic clock passed in by the
caller (tests use a fake one).
"""

from __future__ import annotations

import threading
from collections import Counter
from dataclasses import dataclass, field

import numpy as np

OK, WARN, ERROR = 0, 1, 2
#: Processing-time percentiles reported each period.
PERCENTILES = (50, 95, 99)


@dataclass(frozen=True)
class PeriodReport:
    """One diagnostics period: the level, a one-line message and key/value details."""

    level: int
    message: str
    values: dict[str, str] = field(default_factory=dict)


class PeriodStats:
    """Thread-safe counters of one node, reset at every :meth:`close`.

    Args:
        start: monotonic time the node started (s).
        no_input_warn_s: WARN when no input arrived for this long (s); 0 disables it.
    """

    def __init__(self, start: float, no_input_warn_s: float = 0.0) -> None:
        self.no_input_warn_s = float(no_input_warn_s)
        self._lock = threading.Lock()
        self._period_start = start
        self._last_input = start
        self._had_input = False
        self.totals: Counter[str] = Counter()
        self._reset()

    def _reset(self) -> None:
        self._inputs = 0
        self._outputs = 0
        self._dropped = 0
        self._times: list[float] = []
        self._rejected: Counter[str] = Counter()
        self._errors: Counter[str] = Counter()
        self._conditions: dict[str, tuple[int, str]] = {}

    # -- recording (any thread) ------------------------------------------------------------
    def received(self, now: float, n: int = 1) -> None:
        """``n`` input messages arrived at ``now``."""
        with self._lock:
            self._inputs += n
            self.totals['inputs'] += n
            self._last_input = now
            self._had_input = True

    def published(self, n: int = 1) -> None:
        """``n`` output messages were published."""
        with self._lock:
            self._outputs += n
            self.totals['outputs'] += n

    def processed(self, seconds: float) -> None:
        """One input took ``seconds`` to process."""
        with self._lock:
            self._times.append(seconds)

    def reject(self, reason: str, *, error: bool = False) -> None:
        """Count one rejected input under ``reason`` (``error``: the level is ERROR)."""
        with self._lock:
            (self._errors if error else self._rejected)[reason] += 1
            self.totals['rejected'] += 1

    def dropped(self, n: int) -> None:
        """``n`` input frames were lost before the node could process them."""
        with self._lock:
            self._dropped += n
            self.totals['dropped'] += n

    def condition(self, key: str, level: int, message: str) -> None:
        """Report a condition (e.g. an implausible skeleton) for the current period only."""
        with self._lock:
            old = self._conditions.get(key)
            if old is None or level >= old[0]:
                self._conditions[key] = (level, message)

    # -- one period ------------------------------------------------------------------------
    def close(self, now: float, persistent: dict[str, tuple[int, str]] | None = None
              ) -> PeriodReport:
        """Summarise the period ending at ``now`` and start the next one.

        Args:
            now: monotonic time (s).
            persistent: conditions that hold until their cause is gone (e.g. an
                incompatible-QoS peer), key -> (level, message).
        """
        with self._lock:
            elapsed = max(now - self._period_start, 1e-9)
            level, causes = OK, []
            silent = now - self._last_input
            if self.no_input_warn_s > 0 and silent >= self.no_input_warn_s:
                level = WARN
                causes.append(f'no input for {silent:.1f} s' if self._had_input
                              else f'no input since start ({silent:.1f} s)')
            if self._errors:
                level = ERROR
                causes.append(_reasons('rejected', self._errors))
            if self._rejected:
                level = max(level, WARN)
                causes.append(_reasons('rejected', self._rejected))
            if self._dropped:
                level = max(level, WARN)
                causes.append(f'{self._dropped} input frames dropped')
            for cond_level, message in [*self._conditions.values(),
                                        *(persistent or {}).values()]:
                level = max(level, cond_level)
                causes.append(message)
            values = {
                'input_rate_hz': f'{self._inputs / elapsed:.2f}',
                'output_rate_hz': f'{self._outputs / elapsed:.2f}',
                'seconds_since_input': f'{silent:.2f}' if self._had_input else 'never',
                'dropped_frames': str(self._dropped),
            }
            for q, v in zip(PERCENTILES, _percentiles_ms(self._times), strict=True):
                values[f'processing_p{q}_ms'] = v
            for reason, count in sorted((self._errors + self._rejected).items()):
                values[f'rejected: {reason}'] = str(count)
            for key, total in sorted(self.totals.items()):
                values[f'total_{key}'] = str(total)
            self._period_start = now
            self._reset()
        return PeriodReport(level, '; '.join(causes) or 'ok', values)


def _reasons(what: str, counts: Counter[str]) -> str:
    detail = ', '.join(f'{r} x{n}' for r, n in counts.most_common(5))
    return f'{sum(counts.values())} {what} ({detail})'


def _percentiles_ms(times: list[float]) -> list[str]:
    if not times:
        return ['n/a'] * len(PERCENTILES)
    return [f'{v * 1e3:.3f}' for v in np.percentile(np.asarray(times), PERCENTILES)]
