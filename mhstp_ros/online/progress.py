"""Training phases of the online model: their names, timers and the progress callback.

:meth:`OnlineRecognizer.fit <mhstp_ros.online.recognizer.OnlineRecognizer.fit>` runs the
phases of :data:`PHASES` in order and times each one (``train_info_['phase_seconds']``).
A caller that wants to show progress passes a callback (scikit-learn style: the library
prints nothing by default; the command line turns a display on)::

    progress(phase, done, total, seconds)

called with ``done == 0`` when a phase starts, after each of its ``total`` steps, and once
with ``done == total`` when it ends (``seconds``: time since the phase started). A phase
that has nothing to do (e.g. no calibration when every rule is fixed) is still reported,
by its one end call with ``total == 0``, so a display always shows the same phases.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager

__all__ = ['PHASES', 'PhaseTimer', 'ProgressCallback']

#: The training phases in the order they run: the short windows of every clip, the
#: segmentation calibration on inner subject folds, the final neutral SVM, action graph
#: and stage 2 (with novelty), and the routing calibration of the 3b threshold. A model
#: with ``detector.enabled`` has one more phase, ``detector``, last.
PHASES: tuple[str, ...] = ('features', 'calibration', 'neutral SVM', 'action graph',
                           'stage 2', 'routing')

#: ``progress(phase, done, total, seconds)``, see the module docstring.
ProgressCallback = Callable[[str, int, int, float], None]


class PhaseTimer:
    """Times the training phases and forwards their progress to an optional callback.

    Args:
        callback: :data:`ProgressCallback` or ``None`` (time only).

    Attributes:
        seconds: wall time of each finished phase (s), by name, in the order they ran.
    """

    def __init__(self, callback: ProgressCallback | None = None):
        self.callback = callback
        self.seconds: dict[str, float] = {}

    @contextmanager
    def phase(self, name: str, total: int = 1) -> Iterator[Callable[[], None]]:
        """Run one phase of ``total`` steps; yields the function that counts a step.

        Steps counted beyond ``total`` are not reported (the end call says ``total``).
        """
        t0 = time.perf_counter()
        total = max(int(total), 0)
        done = 0
        cb = self.callback

        def step() -> None:
            nonlocal done
            if done < total:
                done += 1
                if cb is not None and done < total:
                    cb(name, done, total, time.perf_counter() - t0)

        if cb is not None and total:
            cb(name, 0, total, 0.0)
        yield step
        took = time.perf_counter() - t0
        self.seconds[name] = round(took, 3)
        if cb is not None:
            cb(name, total, total, took)

    def skip(self, name: str) -> None:
        """Report a phase with nothing to do (``total == 0``, no time)."""
        with self.phase(name, 0):
            pass
