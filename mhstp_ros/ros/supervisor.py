"""Run the nodes of a graph as child processes and keep them running (``mhstp bringup``).

Plain ``subprocess`` and ``signal``, no rclpy: the supervisor neither joins the ROS graph nor
depends on what the children are, so tests drive it with small stand-in commands.

What it guarantees:

* every child's stdout and stderr lines are printed with its name in front (``[name] ...``),
  and its last lines are kept for the report when it dies;
* a child that exits while nothing asked it to is reported (name, exit code or signal, last
  lines) and restarted after a backoff (``backoff_s``, doubled with every restart still in
  the window, at most ``backoff_max_s``); more than ``max_restarts`` restarts of one child
  within ``window_s`` stops everything and :meth:`Supervisor.run` returns 1;
* a child that exits with code 2 (the nodes' parameter / configuration error) is not
  restarted, since it would fail the same way again: its error line is reported, everything
  stops and :meth:`Supervisor.run` returns 2;
* :meth:`Supervisor.request_stop` (the CLI calls it from its SIGINT / SIGTERM handler) stops
  the children one at a time in the order given, upstream first, each with the signal the
  supervisor received (``stop_signal`` otherwise) and ``stop_timeout_s`` to finish (decide
  and publish pending actions while the nodes downstream of it still run), then ``SIGKILL``.

Children run in their own process group, so a Ctrl-C in the terminal reaches only the
supervisor, which forwards it in graph order; on Linux a child also gets ``SIGTERM`` if the
supervisor itself dies (``PR_SET_PDEATHSIG``), so no node outlives it unnoticed.
"""

from __future__ import annotations

import collections
import ctypes
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TextIO

#: Exit code of a node that refused its parameters or configuration (not restarted).
PARAMETER_ERROR = 2
#: Lines of a child's output kept for the report when it exits.
TAIL_LINES = 10


@dataclass(frozen=True)
class ChildSpec:
    """One child process: a name (output prefix, reports) and its command line."""

    name: str
    argv: tuple[str, ...]

    def __post_init__(self) -> None:
        if not self.name or not self.argv:
            raise ValueError('a child needs a name and a command line')


@dataclass
class _Child:
    spec: ChildSpec
    proc: subprocess.Popen | None = None
    reader: threading.Thread | None = None
    tail: collections.deque = field(default_factory=lambda: collections.deque(maxlen=TAIL_LINES))
    restarts: collections.deque = field(default_factory=collections.deque)  # monotonic times
    restart_at: float | None = None   # scheduled restart (monotonic), None: none pending
    n_starts: int = 0


def _load_prctl() -> object | None:
    """The C library's ``prctl``, resolved in the parent (``None`` off Linux).

    The child only calls it: no dlopen after fork, which could deadlock in a multi-threaded
    parent such as an rclpy process.
    """
    if not sys.platform.startswith('linux'):
        return None
    try:
        return ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):
        return None


_PRCTL = _load_prctl()
_PR_SET_PDEATHSIG = 1


def _die_with_parent() -> None:  # pragma: no cover - runs in the child before exec
    """``PR_SET_PDEATHSIG``: the child gets SIGTERM when the supervisor's thread dies."""
    _PRCTL(_PR_SET_PDEATHSIG, int(signal.SIGTERM))


def describe_exit(code: int) -> str:
    """``'exit code 3'`` or ``'killed by SIGKILL'`` for a ``Popen.returncode``."""
    if code < 0:
        try:
            return f'killed by {signal.Signals(-code).name}'
        except ValueError:
            return f'killed by signal {-code}'
    return f'exit code {code}'


class Supervisor:
    """Starts, watches, restarts and stops the children of one graph.

    Args:
        children: the processes, upstream first (the stop order).
        env: environment of every child (default: this process's).
        max_restarts: restarts of one child allowed within ``window_s``.
        window_s: the window of ``max_restarts`` (s).
        backoff_s: delay before the first restart (s); doubled per restart in the window.
        backoff_max_s: longest delay before a restart (s).
        stop_signal: what a child is asked to stop with.
        stop_timeout_s: time each child gets to exit after ``stop_signal`` before SIGKILL (s).
        out: where the children's prefixed lines go.
        err: where the supervisor's own reports go.
        prog: prefix of the supervisor's reports.
    """

    def __init__(self, children: Sequence[ChildSpec], *, env: Mapping[str, str] | None = None,
                 max_restarts: int = 5, window_s: float = 60.0, backoff_s: float = 0.5,
                 backoff_max_s: float = 10.0, stop_signal: int = signal.SIGINT,
                 stop_timeout_s: float = 10.0, out: TextIO | None = None,
                 err: TextIO | None = None, prog: str = 'bringup') -> None:
        names = [c.name for c in children]
        if not names or len(set(names)) != len(names):
            raise ValueError(f'children need distinct names, got {names}')
        if max_restarts < 0 or window_s <= 0 or backoff_s < 0 or stop_timeout_s <= 0:
            raise ValueError('max_restarts >= 0, window_s > 0, backoff_s >= 0 and '
                             'stop_timeout_s > 0 are required')
        self._children = [_Child(c) for c in children]
        self.env = dict(os.environ if env is None else env)
        self.max_restarts = max_restarts
        self.window_s = window_s
        self.backoff_s = backoff_s
        self.backoff_max_s = backoff_max_s
        self.stop_signal = stop_signal
        self.stop_timeout_s = stop_timeout_s
        self.out = sys.stdout if out is None else out
        self.err = sys.stderr if err is None else err
        self.prog = prog
        self._lock = threading.Lock()
        self._stop_requested = False
        self._kill_now = False
        self._forward: int | None = None
        #: names in the order they were stopped (for callers and tests)
        self.stop_order: list[str] = []

    # -- signals ---------------------------------------------------------------------
    def request_stop(self, signum: int | None = None) -> None:
        """Ask :meth:`run` to stop everything (safe to call from a signal handler).

        Args:
            signum: the signal that asked (SIGINT or SIGTERM); the children are stopped with
                the same signal (default: ``stop_signal``).

        A second request while stopping kills the children that are still running.
        """
        if self._stop_requested:
            self._kill_now = True
        elif signum is not None:
            self._forward = signum
        self._stop_requested = True

    def install_signal_handlers(self) -> None:
        """SIGINT and SIGTERM call :meth:`request_stop` (main thread only)."""
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda signum, frame: self.request_stop(signum))

    # -- output ----------------------------------------------------------------------
    def _say(self, text: str) -> None:
        with self._lock:
            print(f'{self.prog}: {text}', file=self.err, flush=True)

    def _pump(self, child: _Child, proc: subprocess.Popen) -> None:
        """Copy one child's output lines, prefixed, and keep its last lines."""
        assert proc.stdout is not None
        for line in proc.stdout:
            line = line.rstrip('\n')
            with self._lock:
                child.tail.append(line)
                print(f'[{child.spec.name}] {line}', file=self.out, flush=True)
        proc.stdout.close()

    # -- lifecycle -------------------------------------------------------------------
    def _start(self, child: _Child) -> None:
        child.restart_at = None
        child.tail.clear()
        try:
            proc = subprocess.Popen(
                list(child.spec.argv), env=self.env, stdin=subprocess.DEVNULL,
                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                errors='replace', bufsize=1, start_new_session=True,
                preexec_fn=_die_with_parent if _PRCTL is not None else None)
        except OSError as exc:
            raise RuntimeError(f'cannot start {child.spec.name}: {exc}') from None
        child.proc = proc
        child.n_starts += 1
        child.reader = threading.Thread(target=self._pump, args=(child, proc),
                                        name=f'pump-{child.spec.name}', daemon=True)
        child.reader.start()
        self._say(f'started {child.spec.name} (pid {proc.pid})')

    def _drain(self, child: _Child, timeout: float = 2.0) -> None:
        """Wait for the output of an exited child to be printed."""
        if child.reader is not None:
            child.reader.join(timeout)

    def pids(self) -> dict[str, int | None]:
        """The pid of every running child (``None`` when it is not running)."""
        return {c.spec.name: (c.proc.pid if c.proc and c.proc.poll() is None else None)
                for c in self._children}

    def starts(self) -> dict[str, int]:
        """How many times each child was started."""
        return {c.spec.name: c.n_starts for c in self._children}

    def _error_line(self, child: _Child) -> str:
        for line in reversed(child.tail):
            if 'error' in line.lower():
                return line.strip()
        return child.tail[-1].strip() if child.tail else '(no output)'

    def _on_exit(self, child: _Child, code: int, now: float) -> int | None:
        """React to an unexpected exit; an exit code for :meth:`run` ends the graph."""
        self._drain(child)
        name = child.spec.name
        if code == PARAMETER_ERROR:
            self._say(f'{name} exited with code 2 (parameter or configuration error), not '
                      f'restarted: {self._error_line(child)}')
            return PARAMETER_ERROR
        last = ' | '.join(line.strip() for line in child.tail) or '(no output)'
        self._say(f'{name} exited unexpectedly ({describe_exit(code)}); last lines: {last}')
        while child.restarts and now - child.restarts[0] > self.window_s:
            child.restarts.popleft()
        if len(child.restarts) >= self.max_restarts:
            self._say(f'{name} needed more than {self.max_restarts} restarts within '
                      f'{self.window_s:g} s; stopping everything')
            return 1
        delay = min(self.backoff_max_s, self.backoff_s * 2 ** len(child.restarts))
        child.restarts.append(now)
        child.restart_at = now + delay
        self._say(f'restarting {name} in {delay:.2f} s '
                  f'(restart {len(child.restarts)} of at most {self.max_restarts} '
                  f'per {self.window_s:g} s)')
        return None

    def run(self, *, poll_s: float = 0.05) -> int:
        """Start every child, supervise until a stop request or a fatal exit, stop all.

        Returns:
            0 after a requested stop, 1 when a child crashed too often (or could not be
            started), 2 when a child reported a parameter error.
        """
        code = 0
        try:
            for child in self._children:
                if self._stop_requested:
                    break
                self._start(child)
            while not self._stop_requested:
                now = time.monotonic()
                for child in self._children:
                    if child.restart_at is not None:
                        if now >= child.restart_at:
                            self._start(child)
                        continue
                    rc = child.proc.poll() if child.proc is not None else None
                    if rc is None:
                        continue
                    child.proc = None
                    fatal = self._on_exit(child, rc, now)
                    if fatal is not None:
                        code = fatal
                        break
                if code:
                    break
                time.sleep(poll_s)
        except RuntimeError as exc:
            self._say(str(exc))
            code = 1
        finally:
            self.stop_all()
        return code

    def stop_all(self) -> None:
        """Stop the running children one at a time, upstream first (SIGKILL on timeout)."""
        for child in self._children:
            child.restart_at = None
            proc = child.proc
            if proc is None or proc.poll() is not None:
                continue
            name = child.spec.name
            self.stop_order.append(name)
            sig = self.stop_signal if self._forward is None else self._forward
            try:
                proc.send_signal(sig)
            except ProcessLookupError:
                pass
            deadline = time.monotonic() + self.stop_timeout_s
            while proc.poll() is None and time.monotonic() < deadline and not self._kill_now:
                time.sleep(0.02)
            if proc.poll() is None:
                self._say(f'{name} did not stop within {self.stop_timeout_s:g} s: SIGKILL')
                proc.kill()
                proc.wait()
            self._drain(child)
            rc = proc.returncode
            if rc not in (0, -sig):
                self._say(f'{name} stopped with {describe_exit(rc)}')
            child.proc = None
