"""Training work that runs in a thread beside the calling one, when a second core is free.

Training is single-threaded in its numerics (one BLAS thread, see
:meth:`OnlineRecognizer.fit <mhstp_ros.online.recognizer.OnlineRecognizer.fit>`), and
between the parallel inner folds the main process works alone on one core. Some of that
work is independent of the rest and spends most of its time in native code that releases
the GIL: the neutral SVM in libsvm and its PCA in LAPACK, the batch stage 2's
decompositions in BLAS / LAPACK and its linear classifiers in liblinear. With ``jobs`` > 1
(:func:`mhstp_ros.online.calibration.calibrate_segmentation`,
:func:`mhstp_ros.online.fitting.fit_stages`) such a piece runs in a :class:`Pending`
thread while the main thread goes on.

Each piece writes only its own stage objects and reads inputs nothing else writes while it
runs (the shared ``cache`` dict sees single-key lookups and stores, atomic under the GIL,
and no key is written by both), so the result is the one computed inline, bit for bit.
scikit-learn's libsvm and liblinear share one process-wide random state: liblinear draws
its shuffles from it and every libsvm fit reseeds it. So no liblinear fit runs beside
another liblinear or libsvm fit: the neutral SVM's thread runs beside featurisation only,
and the stage-2 thread (liblinear) beside the action graph (Gaussian mixtures with their
own numpy generators). A thread is always joined before the process forks (a forked child
holds no copy of it, and a lock it held would stay held).
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Generic, TypeVar

__all__ = ['Pending']

T = TypeVar('T')


class Pending(Generic[T]):
    """The result of ``fn()``, computed in a thread (``thread=True``) or right away.

    :meth:`result` waits for the thread and returns what ``fn`` returned or raises what it
    raised, in the calling thread.
    """

    def __init__(self, fn: Callable[[], T], *, thread: bool, name: str = 'mhstp-train'):
        self._fn = fn
        self._value: T | None = None
        self._error: BaseException | None = None
        self._thread: threading.Thread | None = None
        if thread:
            self._thread = threading.Thread(target=self._run, name=name, daemon=True)
            self._thread.start()
        else:
            self._run()

    def _run(self) -> None:
        try:
            self._value = self._fn()
        except BaseException as exc:                          # noqa: BLE001 - re-raised
            self._error = exc

    def result(self) -> T:
        """``fn()``'s value (after its thread ended), or its exception raised here."""
        if self._thread is not None:
            self._thread.join()
            self._thread = None
        if self._error is not None:
            raise self._error
        return self._value
