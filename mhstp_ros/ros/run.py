"""The ``main`` of every node executable: start, spin, shut down in graph order, report errors.

:func:`run_nodes` runs one node (a stage executable) or several in one process (the composed
pipeline, one ``SingleThreadedExecutor``). Ctrl-C / SIGTERM only set a flag: the ROS context
stays valid, so each node's ``shutdown()`` still publishes what it holds (pending actions
decided), upstream first, before the nodes are destroyed; rclpy's own signal handlers would
shut the context down first and lose them. A parameter or configuration error at start is one
line ``PROG: error: ...`` on stderr and exit code 2; ``--help`` prints the parameters.

Node factories are called with no arguments after ``rclpy.init``; a node declares all its
parameters (:func:`mhstp_ros.ros.parameters.declare`) before anything that can fail, so
``--help`` can list them by building the node with discovery off.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

import rclpy
from rclpy.context import Context
from rclpy.exceptions import ParameterException
from rclpy.executors import (
    Executor,
    ExternalShutdownException,
    SingleThreadedExecutor,
)
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import remove_ros_args

from mhstp_ros.errors import MhstpError
from mhstp_ros.ros.parameters import collect_specs

#: How long the composed graph spins after one node's ``shutdown()`` so that the next node
#: downstream receives what it published before its own ``shutdown()`` (s).
DRAIN_S = 0.5
#: Spin granularity: the stop flag is checked at least this often (s).
SPIN_STEP_S = 0.1
#: Environment variable choosing the executor (:func:`make_executor`): events | single.
EXECUTOR_ENV = 'MHSTP_ROS_EXECUTOR'

NodeFactory = Callable[[], Node]


class _Stop:
    """Set by SIGINT / SIGTERM (a flag, not an exception raised inside arbitrary code)."""

    event = threading.Event()

    @classmethod
    def request(cls, signum: int, frame: Any) -> None:
        cls.event.set()


def request_stop() -> None:
    """Ask a running :func:`run_nodes` to shut down (what SIGINT / SIGTERM do)."""
    _Stop.event.set()


def _fail(prog: str, message: str) -> None:
    print(f'{prog}: error: {message}', file=sys.stderr)
    raise SystemExit(2)


def _rcl_message(exc: Exception) -> str:
    """The error text of rcl without the C source locations (``, at /path/file.c:123``)."""
    text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    return text.split(', at /')[0]


def run_nodes(factories: Sequence[NodeFactory], argv: Sequence[str] | None = None,
              prog: str | None = None) -> None:
    """Run the nodes ``factories`` build, in graph order (upstream first), until stopped.

    Args:
        factories: one callable per node (usually the node classes), upstream first.
        argv: command-line arguments without the program name (default ``sys.argv[1:]``);
            ROS arguments follow ``--ros-args``.
        prog: the executable's name for messages (default: from ``sys.argv[0]``).

    Raises:
        SystemExit: code 2 after printing ``PROG: error: ...`` for a bad argument,
            parameter or configuration; code 0 after ``--help``.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    prog = prog or os.path.basename(sys.argv[0]) or 'mhstp_node'
    try:
        rest = remove_ros_args([prog, *argv])[1:]
    except Exception as exc:  # noqa: BLE001 - rcl's argument errors have no public type
        _fail(prog, _rcl_message(exc))
    if any(a in ('-h', '--help') for a in rest):
        print(help_text(factories, prog))
        return
    if rest:
        _fail(prog, f'unrecognised arguments: {" ".join(rest)} (ROS arguments follow '
                    '--ros-args; see --help)')
    try:
        rclpy.init(args=[prog, *argv], signal_handler_options=SignalHandlerOptions.NO)
    except Exception as exc:  # noqa: BLE001 - rcl's argument errors have no public type
        _fail(prog, _rcl_message(exc))
    _Stop.event.clear()
    signal.signal(signal.SIGINT, _Stop.request)
    signal.signal(signal.SIGTERM, _Stop.request)
    nodes: list[Node] = []
    executor: Executor | None = None
    try:
        try:
            for factory in factories:
                where = f'{getattr(factory, "__name__", "node")}: ' if len(factories) > 1 else ''
                nodes.append(factory())
            where = ''
            executor = make_executor()
        except (MhstpError, ParameterException) as exc:
            _fail(prog, f'{where}{exc}')
        # One thread for every node, composed or not: stage 2 runs on the classifier's own
        # worker thread, so no callback is slow. rclpy's MultiThreadedExecutor re-polls a
        # ready subscription whose callback group is busy without blocking, and that loop
        # holding the GIL starves the composed graph's callbacks (decisions seconds late).
        for node in nodes:
            executor.add_node(node)
        while rclpy.ok() and not _Stop.event.is_set():
            executor.spin_once(timeout_sec=SPIN_STEP_S)
        _shutdown_in_order(nodes, executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if executor is not None:  # first: no callback may run on a destroyed node
            executor.shutdown(timeout_sec=5.0)
        for node in reversed(nodes):
            node.destroy_node()
        rclpy.try_shutdown()


def make_executor(context: Context | None = None) -> Executor:
    """The executor of a node process (``context``: rclpy's default one when ``None``).

    rclpy's events executor where it exists:
    ``rclpy.experimental.EventsExecutor`` (rclpy 7.1.4 and later in Jazzy) dispatches from
    C++ on DDS events instead of rebuilding a wait set in Python for every callback, so
    each message costs less interpreter time: the composed graph's single process keeps
    up with more bodies and every hop is shorter. The environment variable
    :data:`EXECUTOR_ENV` set to ``single`` chooses ``SingleThreadedExecutor`` instead (also
    used where the events executor is missing).
    """
    choice = os.environ.get(EXECUTOR_ENV, 'events')
    if choice not in ('events', 'single'):
        raise MhstpError(f'{EXECUTOR_ENV}={choice!r}: use events or single')
    if choice == 'events':
        try:
            from rclpy.experimental import EventsExecutor
        except ImportError:
            pass
        else:
            return EventsExecutor(context=context)
    return SingleThreadedExecutor(context=context)


def _shutdown_in_order(nodes: Sequence[Node], executor: Executor) -> None:
    """Each node's ``shutdown()`` upstream first, letting downstream nodes receive the output."""
    for i, node in enumerate(nodes):
        if not rclpy.ok():
            return
        stop = getattr(node, 'shutdown', None)
        if stop is not None:
            try:
                stop()
            except Exception as exc:  # noqa: BLE001 - the other nodes still shut down
                node.get_logger().error(f'shutdown failed: {type(exc).__name__}: {exc}')
        if i + 1 < len(nodes):
            spin_for(executor, DRAIN_S)


def spin_for(executor: Executor, seconds: float) -> None:
    """Spin ``executor`` for about ``seconds`` (deliver what is in flight)."""
    deadline = time.monotonic() + seconds
    while rclpy.ok() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=min(0.05, max(0.0, deadline - time.monotonic())))


def help_text(factories: Sequence[NodeFactory], prog: str) -> str:
    """Usage and every node's parameters, from building each node with discovery off."""
    saved = {k: os.environ.get(k) for k in ('ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_STATIC_PEERS')}
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'OFF'  # --help never talks to the network
    os.environ.pop('ROS_STATIC_PEERS', None)
    lines = [f'usage: {prog} [-h] [--ros-args [-p NAME:=VALUE ...] [--params-file FILE] '
             '[-r __ns:=/NAMESPACE] ...]', '']
    rclpy.init(args=[prog, '--ros-args', '--log-level', 'fatal'],  # no start-up log lines
               signal_handler_options=SignalHandlerOptions.NO)
    try:
        for factory in factories:
            collect_specs(True)
            name = getattr(factory, 'NODE_NAME', None) or getattr(factory, '__name__', 'node')
            node = None
            try:
                node = factory()
                name = node.get_name()
            except Exception:  # noqa: BLE001 - defaults may not start (no model); specs suffice
                pass
            finally:
                specs = collect_specs(False)
                if node is not None:
                    node.destroy_node()
            doc = (getattr(factory, '__doc__', None) or '').replace('``', '').strip().splitlines()
            lines.append(f'{name}: {doc[0]}' if doc else f'{name}:')
            lines.append('  parameters (-p NAME:=VALUE, or a params file under '
                         '"/**: ros__parameters:"):')
            for spec in specs:
                lines += ['  ' + line for line in spec.help_lines()]
            lines.append('')
    finally:
        rclpy.try_shutdown()
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value
    return '\n'.join(lines).rstrip()
