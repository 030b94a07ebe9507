"""Per-fold work of the inner calibrations, each fold in its own forked process.

The segmentation calibration refits and replays one model per inner fold and candidate; the
folds are independent until their counts are pooled, and each fold's state (its held-out
streams and inner models) is large while what a fold reports is a few counts. A
:class:`FoldPool` keeps one task object per fold, built in its own process after a ``fork``
(the parent's training windows and caches are shared copy-on-write, nothing large is
pickled), and calls the same method on every task in phases: only arguments and results,
a few small dicts, cross the pipes. With ``jobs=1`` (or where ``fork`` is not available) the
tasks run one after the other in the calling process: the same calls, the same results.
"""

from __future__ import annotations

import multiprocessing
import sys
import traceback
from collections.abc import Callable, Sequence
from multiprocessing.connection import Connection, wait
from typing import Any

from threadpoolctl import threadpool_limits

from mhstp_ros.errors import ConfigError

__all__ = ['FoldPool', 'can_fork']

Step = Callable[[], None] | None


def can_fork() -> bool:
    """Whether worker processes can be forked here (POSIX ``fork`` start method)."""
    return 'fork' in multiprocessing.get_all_start_methods()


def _serve(make: Callable[[int], Any], index: int, conn: Connection) -> None:
    """Worker loop on one BLAS / OpenMP thread (see :class:`FoldPool`)."""
    with threadpool_limits(1):
        _answer(make, index, conn)


def _answer(make: Callable[[int], Any], index: int, conn: Connection) -> None:
    """Build task ``index``, answer ``(method, args)`` requests until closed.

    A task that cannot be built answers every request with that error.
    """
    task, failed = None, None
    try:
        task = make(index)
    except BaseException as exc:                                # noqa: BLE001 - reported
        failed = ('error', _portable(exc), traceback.format_exc())
    while True:
        request = conn.recv()
        if request is None:
            return
        if failed is not None:
            conn.send(failed)
            continue
        method, args = request
        try:
            result = getattr(task, method)(*args, step=lambda: conn.send(('step',)))
        except BaseException as exc:                            # noqa: BLE001 - reported
            conn.send(('error', _portable(exc), traceback.format_exc()))
            continue
        conn.send(('done', result))


def _portable(exc: BaseException) -> BaseException:
    """``exc`` as an exception that crosses the pipe: its type with its message only.

    Builtin and package exceptions keep their type (a ``ConfigError`` in a fold is a
    ``ConfigError`` for the caller); any other, or one that cannot be built from one
    message, becomes a ``RuntimeError`` naming its type.
    """
    cls = type(exc)
    if cls.__module__ == 'builtins' or cls.__module__.startswith('mhstp_ros.'):
        try:
            return cls(str(exc))
        except Exception:                                       # noqa: BLE001
            pass
    return RuntimeError(f'{cls.__name__}: {exc}')


class FoldPool:
    """``n`` task objects ``make(i)``, each answering method calls (:meth:`call`).

    Args:
        make: builds task ``i`` (in its worker process when ``jobs`` > 1).
        n: number of tasks.
        jobs: processes computing at once (1: in this process, one task after the other).
            With more tasks than jobs every task still has its own process, but at most
            ``jobs`` of them compute at a time; the others wait idle for their turn
            (:meth:`map` deals work to them in smaller units).

    The workers compute on one BLAS / OpenMP thread each (a pool of several threads does
    not survive a fork). Use as a context manager; the workers are ended on exit.
    """

    def __init__(self, make: Callable[[int], Any], n: int, jobs: int = 1):
        if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
            raise ConfigError(f'jobs must be an integer >= 1, got {jobs!r}')
        self.n = int(n)
        self.jobs = max(1, min(int(jobs), self.n))
        self._tasks: list[Any] = []
        self._conns: list[Connection] = []
        self._procs: list = []
        if self.jobs == 1 or not can_fork():
            self.jobs = 1
            self._tasks = [make(i) for i in range(self.n)]
            return
        ctx = multiprocessing.get_context('fork')
        sys.stdout.flush()
        sys.stderr.flush()
        # a child forked while an OpenMP / BLAS thread pool of more than one thread is
        # live waits forever on that pool's threads, which do not exist in the child
        with threadpool_limits(1):
            for i in range(self.n):
                parent, child = ctx.Pipe()
                proc = ctx.Process(target=_serve, args=(make, i, child), daemon=True)
                proc.start()
                child.close()
                self._conns.append(parent)
                self._procs.append(proc)

    @property
    def parallel(self) -> bool:
        """Whether the tasks run in worker processes."""
        return bool(self._procs)

    def call(self, method: str, *args, step: Step = None) -> list:
        """``[task.method(*args, step=...) for task in tasks]``, results in task order.

        ``step`` is called for every step a task reports (progress display). A task's
        exception is raised here (the first in task order), after every task has answered.
        """
        return self.map(method, [(i, args) for i in range(self.n)], step=step)

    def map(self, method: str, units: Sequence[tuple[int, tuple]], *,
            step: Step = None) -> list:
        """``task[i].method(*args)`` for each unit ``(i, args)``, results in unit order.

        A task works on one unit at a time, in the order given; with workers, a unit starts
        as soon as its task is free and fewer than ``jobs`` units are running, so units
        dealt round-robin over the tasks keep every process busy. A unit's exception is
        raised here (the first in unit order), after every unit has answered.
        """
        units = [(int(i), tuple(args)) for i, args in units]
        if not self.parallel:
            return [getattr(self._tasks[i], method)(*args, step=step) for i, args in units]
        results: list = [None] * len(units)
        errors: dict[int, tuple] = {}
        pending = list(range(len(units)))
        running: dict[Connection, int] = {}           # connection -> unit running on it

        def start_next() -> None:
            busy = {units[u][0] for u in running.values()}
            for u in list(pending):
                if len(running) >= self.jobs:
                    return
                i, args = units[u]
                if i in busy:
                    continue
                pending.remove(u)
                self._conns[i].send((method, args))
                running[self._conns[i]] = u
                busy.add(i)

        start_next()
        while running:
            for conn in wait(list(running)):
                u = running[conn]
                try:
                    msg = conn.recv()
                except EOFError:
                    msg = ('error', RuntimeError(f'fold worker {units[u][0]} ended '
                                                 'unexpectedly'), '')
                if msg[0] == 'step':
                    if step is not None:
                        step()
                    continue
                del running[conn]
                if msg[0] == 'done':
                    results[u] = msg[1]
                else:
                    errors[u] = msg[1:]
            start_next()
        if errors:
            exc, text = errors[min(errors)]
            raise exc from RuntimeError(f'in fold worker {units[min(errors)][0]}:\n{text}')
        return results

    def close(self) -> None:
        """End the workers (idempotent)."""
        for conn in self._conns:
            try:
                conn.send(None)
            except (BrokenPipeError, OSError):
                pass
        for proc in self._procs:
            proc.join(timeout=5)
            if proc.is_alive():
                proc.terminate()
                proc.join()
        for conn in self._conns:
            conn.close()
        self._conns, self._procs, self._tasks = [], [], []

    def __enter__(self) -> FoldPool:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
