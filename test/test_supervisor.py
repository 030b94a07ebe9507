"""The bringup supervisor (mhstp_ros.ros.supervisor) and the graph's command lines.

The children are small stand-in ``python -c`` programs (not the nodes): each prints
``ready``, records the signal it gets and when it exits in a log file, and can be told to
crash or to fail like a node with a bad parameter. So the tests check the supervision
itself: restart on a crash, no restart on exit 2, the upstream-first stop order, the
forwarded signal, SIGKILL after the stop timeout.
"""

from __future__ import annotations

import ast
import io
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import pytest

from mhstp_ros.cli.main import main as cli_main
from mhstp_ros.errors import ConfigError
from mhstp_ros.ros.graph import (
    COMPOSED,
    STAGE_TOPICS,
    STAGES,
    VISUALIZER,
    child_specs,
    stages_connected,
)
from mhstp_ros.ros.supervisor import ChildSpec, Supervisor

ROOT = Path(__file__).resolve().parents[1]

STAND_IN = textwrap.dedent("""
    import os, signal, sys, time
    name, log, mode = sys.argv[1], sys.argv[2], sys.argv[3]
    runs = log + '.' + name + '.runs'
    n = int(open(runs).read()) + 1 if os.path.exists(runs) else 1
    open(runs, 'w').write(str(n))
    def note(text):
        with open(log, 'a') as f:
            f.write(f'{time.monotonic():.6f} {name} {text}\\n')
    def on_signal(signum, frame):
        note('got ' + signal.Signals(signum).name)
        time.sleep(0.3)   # "decide pending actions"
        note('exit')
        print('bye', flush=True)
        sys.exit(0)
    if mode != 'stubborn':
        signal.signal(signal.SIGINT, on_signal)
        signal.signal(signal.SIGTERM, on_signal)
    else:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
    print('ready', name, 'run', n, flush=True)
    if mode == 'crash_once' and n == 1:
        print('something broke', flush=True)
        sys.exit(3)
    if mode == 'crash':
        sys.exit(5)
    if mode == 'bad_param':
        print(f'{name}: error: parameter window_frames: 0 is outside 2..50', file=sys.stderr,
              flush=True)
        sys.exit(2)
    while True:
        time.sleep(0.05)
""")


def stand_in(name: str, log: Path, mode: str = 'run') -> ChildSpec:
    return ChildSpec(name, (sys.executable, '-c', STAND_IN, name, str(log), mode))


def read_log(log: Path) -> list[tuple[float, str, str]]:
    if not log.exists():
        return []
    out = []
    for line in log.read_text().splitlines():
        t, name, text = line.split(' ', 2)
        out.append((float(t), name, text))
    return out


def wait_until(cond, timeout: float = 15.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():
            return
        time.sleep(0.05)
    raise TimeoutError('condition not met in time')


def start_in_thread(sup: Supervisor) -> tuple[threading.Thread, list[int]]:
    result: list[int] = []
    thread = threading.Thread(target=lambda: result.append(sup.run()), daemon=True)
    thread.start()
    return thread, result


def make(children, **kw) -> tuple[Supervisor, io.StringIO, io.StringIO]:
    out, err = io.StringIO(), io.StringIO()
    kw.setdefault('backoff_s', 0.05)
    kw.setdefault('stop_timeout_s', 5.0)
    return Supervisor(children, out=out, err=err, **kw), out, err


def test_crashed_child_is_reported_and_restarted(tmp_path):
    log = tmp_path / 'log'
    sup, out, err = make([stand_in('a', log), stand_in('b', log, 'crash_once'),
                          stand_in('c', log)])
    thread, result = start_in_thread(sup)
    wait_until(lambda: sup.starts()['b'] == 2 and '[b] ready b run 2' in out.getvalue())
    assert sup.starts() == {'a': 1, 'b': 2, 'c': 1}     # only the crashed one restarted
    sup.request_stop()
    thread.join(20)
    assert result == [0]
    report = err.getvalue()
    assert 'b exited unexpectedly (exit code 3); last lines: ready b run 1 | something broke' \
        in report
    assert 'restarting b in 0.05 s (restart 1 of at most 5 per 60 s)' in report
    # every output line carries its child's name
    assert '[a] ready a run 1' in out.getvalue() and '[b] something broke' in out.getvalue()


def test_too_many_restarts_stop_everything_with_code_1(tmp_path):
    log = tmp_path / 'log'
    sup, _, err = make([stand_in('a', log), stand_in('b', log, 'crash')], max_restarts=2)
    assert sup.run() == 1
    assert sup.starts() == {'a': 1, 'b': 3}              # first start + 2 restarts
    assert 'b needed more than 2 restarts within 60 s' in err.getvalue()
    assert [e[1:] for e in read_log(log)] == [('a', 'got SIGINT'), ('a', 'exit')]


def test_parameter_error_is_not_restarted_and_exits_2(tmp_path):
    log = tmp_path / 'log'
    sup, _, err = make([stand_in('a', log), stand_in('b', log, 'bad_param'),
                        stand_in('c', log)])
    assert sup.run() == 2
    assert sup.starts()['b'] == 1
    assert ('b exited with code 2 (parameter or configuration error), not restarted: '
            'b: error: parameter window_frames: 0 is outside 2..50') in err.getvalue()
    assert sorted(sup.stop_order) == ['a', 'c']          # the others were stopped


def test_stop_is_upstream_first_each_after_the_previous_exited(tmp_path):
    log = tmp_path / 'log'
    names = ['adapter', 'features', 'segmenter', 'classifier', 'alert']
    sup, out, _ = make([stand_in(n, log) for n in names])
    thread, result = start_in_thread(sup)
    wait_until(lambda: out.getvalue().count('ready') == 5)
    sup.request_stop()
    thread.join(30)
    assert result == [0] and sup.stop_order == names
    events = read_log(log)
    assert [(n, t) for _, n, t in events] == [x for n in names
                                              for x in ((n, 'got SIGINT'), (n, 'exit'))]
    times = [t for t, _, _ in events]
    assert times == sorted(times)   # the next one is signalled only after the previous exit
    assert sup.pids() == dict.fromkeys(names)


def test_stubborn_child_is_killed_after_the_timeout(tmp_path):
    log = tmp_path / 'log'
    sup, out, err = make([stand_in('a', log, 'stubborn'), stand_in('b', log)],
                         stop_timeout_s=0.5)
    thread, result = start_in_thread(sup)
    wait_until(lambda: out.getvalue().count('ready') == 2)
    t0 = time.monotonic()
    sup.request_stop()
    thread.join(20)
    assert result == [0] and time.monotonic() - t0 < 5
    assert 'a did not stop within 0.5 s: SIGKILL' in err.getvalue()
    assert [e[1:] for e in read_log(log)] == [('b', 'got SIGINT'),
                                              ('b', 'exit')]


SUPERVISOR_MAIN = textwrap.dedent("""
    import sys
    sys.path.insert(0, sys.argv[1])
    from test_supervisor import stand_in
    from pathlib import Path
    from mhstp_ros.ros.supervisor import Supervisor
    log = Path(sys.argv[2])
    sup = Supervisor([stand_in('a', log), stand_in('b', log)], stop_timeout_s=5)
    sup.install_signal_handlers()
    sys.exit(sup.run())
""")


@pytest.mark.parametrize('sig', [signal.SIGTERM, signal.SIGINT])
def test_signal_to_the_supervisor_is_forwarded_in_order(tmp_path, sig):
    log = tmp_path / 'log'
    proc = subprocess.Popen([sys.executable, '-c', SUPERVISOR_MAIN, str(ROOT / 'test'),
                             str(log)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    try:
        wait_until(lambda: len(list(tmp_path.glob('log.*.runs'))) == 2)
        time.sleep(0.3)  # both have installed their handlers (they print ready after)
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    name = signal.Signals(sig).name
    assert [e[1:] for e in read_log(log)] == [('a', f'got {name}'), ('a', 'exit'),
                                              ('b', f'got {name}'), ('b', 'exit')]
    assert '[a] bye' in out and '[b] bye' in out


# -- the graph's command lines --------------------------------------------------------------
def test_child_specs_of_the_graph(tmp_path):
    model = tmp_path / 'model.npz'
    model.write_bytes(b'')
    params = tmp_path / 'p.yaml'
    params.write_text('/**:\n  ros__parameters: {}\n')
    specs = child_specs(model=model, driver='nite', params_file=params, namespace='robot1',
                        python='py')
    assert [s.name for s in specs] == [s.executable for s in STAGES]
    adapter, features = specs[0].argv, specs[1].argv
    ros = list(adapter[adapter.index('--ros-args'):])
    assert ros == ['--ros-args', '-r', '__ns:=/robot1', '--params-file', str(params),
                   '-p', 'driver:=nite']
    assert f'model_path:={model.resolve()}' in features and 'driver:=nite' not in features
    assert features[:2] == ('py', '-c')
    ast.parse(features[2])   # the -c program is valid Python
    assert 'from mhstp_ros.ros.features_node import main' in features[2]
    composed = child_specs(model=model, composed=True, python='py')
    assert [s.name for s in composed] == [COMPOSED.executable]
    assert 'driver:=azure' in composed[0].argv and '--params-file' not in composed[0].argv
    shown = child_specs(model=model, composed=True, python='py', visualize=True)
    assert [s.name for s in shown] == [COMPOSED.executable, VISUALIZER.executable]
    assert not any(a.startswith(('model_path:=', 'driver:=')) for a in shown[1].argv)
    for kw, match in [({'model': tmp_path / 'nope'}, 'does not exist'),
                      ({'model': model, 'driver': 'kinect'}, 'driver must be one of'),
                      ({'model': model, 'params_file': tmp_path / 'x'}, 'parameter file'),
                      ({'model': model, 'namespace': '/1robot'}, 'not a valid ROS namespace')]:
        with pytest.raises(ConfigError, match=match):
            child_specs(python='py', **kw)


def test_entry_points_match_setup_py():
    tree = ast.parse((ROOT / 'setup.py').read_text())
    scripts = next(ast.literal_eval(kw.value)['console_scripts'] for node in ast.walk(tree)
                   if isinstance(node, ast.Call) for kw in node.keywords
                   if kw.arg == 'entry_points')
    declared = dict(s.replace(' ', '').split('=') for s in scripts)
    for stage in (*STAGES, COMPOSED, VISUALIZER):
        assert declared[stage.executable] == stage.entry_point


def test_bringup_cli_errors_are_one_line(tmp_path, capsys):
    assert cli_main(['bringup', '--model', str(tmp_path / 'missing.npz')]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith('mhstp: error: model file') and '\n' not in err


@pytest.mark.skipif(not sys.platform.startswith('linux'), reason='PR_SET_PDEATHSIG is Linux')
def test_children_get_sigterm_when_the_supervisor_is_killed(tmp_path):
    log = tmp_path / 'log'
    proc = subprocess.Popen([sys.executable, '-c', SUPERVISOR_MAIN, str(ROOT / 'test'),
                             str(log)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        wait_until(lambda: len(list(tmp_path.glob('log.*.runs'))) == 2)
        time.sleep(0.3)
        proc.kill()   # no chance to stop its children itself
        proc.wait(10)
        wait_until(lambda: {(n, t) for _, n, t in read_log(log)} >= {
            ('a', 'got SIGTERM'), ('b', 'got SIGTERM'), ('a', 'exit'), ('b', 'exit')})
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


class _GraphView:
    """Discovered endpoint counts per relative topic, as an rclpy node reports them."""

    def __init__(self, subs: dict[str, int], pubs: dict[str, int]):
        self.subs, self.pubs = subs, pubs

    def count_subscribers(self, topic: str) -> int:
        return self.subs.get(topic, 0)

    def count_publishers(self, topic: str) -> int:
        return self.pubs.get(topic, 0)


def test_graph_is_connected_only_when_every_stage_link_is_seen():
    subs = {t: 1 for t in STAGE_TOPICS} | {'actions': 2}
    pubs = {t: 1 for t in STAGE_TOPICS} | {'actions': 1, 'alerts': 1}
    assert stages_connected(_GraphView(subs, pubs), action_listeners=2)
    assert not stages_connected(_GraphView(subs, pubs), action_listeners=3)
    for topic in STAGE_TOPICS:   # one stage not yet subscribed: frames would be lost to it
        assert not stages_connected(_GraphView(subs | {topic: 0}, pubs), action_listeners=2)
    assert not stages_connected(_GraphView(subs, pubs | {'alerts': 0}), action_listeners=2)
