"""``mhstp demo``: the whole pipeline on real data, over real DDS, on loopback.

1. Train the online model on the training subjects of a real dataset (KARD by default:
   the daily actions and fall-risk actions a care robot must tell apart).
2. Convert some recordings of the *other* subjects into a rosbag2 bag (with ground truth).
3. Start the recognition graph with ``mhstp bringup --isolated`` (the five stage nodes as
   supervised processes, ``driver:=azure``: the bag is written as the Azure Kinect ROS
   driver publishes skeletons) and the replay node, each with loopback-only discovery and
   this run's private ``ROS_DOMAIN_ID``.
4. Print every action and alert the graph publishes next to the ground truth, then a
   summary (accuracy of the decided actions, danger actions alerted and missed).

Without the dataset on this machine (see docs/datasets.md) the demo says so in one line
and runs on the built-in SYNTHETIC scene instead (``--dataset synthetic:`` forces it): an
articulated skeleton generator, not recorded data; every line the demo prints is then
tagged SYNTHETIC.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from mhstp_ros.core.skeleton import Dataset
from mhstp_ros.errors import ConfigError, DatasetNotFoundError, MhstpError
from mhstp_ros.evaluation.split_runs import core_jobs
from mhstp_ros.evaluation.splits import alternating_subject_split
from mhstp_ros.io.datasets import SYNTHETIC_PREFIX, load_dataset
from mhstp_ros.io.marker_conventions import AZURE
from mhstp_ros.ros import discovery
from mhstp_ros.ros.graph import stages_connected

DEFAULT_DANGER = ('bend', 'sit_down', 'stand_up')


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``demo`` verb."""
    p = subparsers.add_parser(
        'demo', help='train, replay a bag through the ROS pipeline, print actions and alerts',
        description=__doc__.split('\n\n', 1)[1], formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument('--dataset', default='kard:', metavar='SPEC',
                   help='dataset spec (default: %(default)s = KARD under MHSTP_DATASETS; '
                        'the SYNTHETIC scene when it is missing; synthetic: forces it)')
    p.add_argument('--model', metavar='NPZ',
                   help='use this online model instead of training one')
    p.add_argument('--danger', nargs='*', default=list(DEFAULT_DANGER), metavar='LABEL',
                   help='danger classes (those the model knows are used; default: '
                        '%(default)s)')
    p.add_argument('--sequences', type=int, default=12, metavar='N',
                   help='test recordings to replay (default: %(default)s)')
    p.add_argument('--rate', type=float, default=2.0, metavar='F',
                   help='replay speed factor (default: %(default)s)')
    p.add_argument('--gap', type=float, default=1.5, metavar='S',
                   help='neutral gap between recordings in the bag (default: %(default)s s)')
    p.add_argument('--seed', type=int, default=0, help='which test recordings (default: 0)')
    p.add_argument('--out', default='out/demo', metavar='DIR',
                   help='work folder for the model and bag (default: %(default)s)')
    p.add_argument('--quiet', action='store_true',
                   help='no training progress bars (shown on stderr when it is a terminal; '
                        'the line per training phase is printed either way)')
    p.set_defaults(func=run)


def _pick_samples(samples: list, test_idx: np.ndarray, n: int, danger: set[str],
                  seed: int) -> list:
    """``n`` test samples, about a third of them danger actions, in random order."""
    rng = np.random.default_rng(seed)
    test = [samples[i] for i in test_idx]
    dangerous = [s for s in test if s.label in danger]
    other = [s for s in test if s.label not in danger]
    n_danger = min(len(dangerous), max(1, n // 3)) if dangerous else 0
    chosen = list(rng.permutation(len(dangerous))[:n_danger])
    picked = [dangerous[i] for i in chosen]
    picked += [other[i] for i in rng.permutation(len(other))[:max(0, n - n_danger)]]
    return [picked[i] for i in rng.permutation(len(picked))]


def _overlap(a0: float, a1: float, b0: float, b1: float) -> float:
    return max(0.0, min(a1, b1) - max(a0, b0))


#: The SYNTHETIC scene the demo falls back to: 6 people (3 train, 3 replayed), 3 clips of
#: each action, so that training takes under a minute on two cores.
SYNTHETIC_SPEC = 'synthetic:subjects=6,repetitions=3'


class DemoPrinter:
    """Prints demo lines, each tagged ``[demo]`` or, on the synthetic scene, SYNTHETIC."""

    def __init__(self) -> None:
        self.synthetic = False
        self._lock = threading.Lock()

    @property
    def tag(self) -> str:
        return '[demo SYNTHETIC]' if self.synthetic else '[demo]'

    @property
    def kind(self) -> str:
        """What the recordings are: ``'SYNTHETIC'`` or ``'real'``."""
        return 'SYNTHETIC' if self.synthetic else 'real'

    def __call__(self, text: str) -> None:
        with self._lock:
            for line in text.splitlines() or ['']:
                print(f'{self.tag} {line}', flush=True)

    def relay(self, name: str, stream, keep: Callable[[str], bool] | None = None
              ) -> threading.Thread:
        """Echo a child process' output line by line (those ``keep`` accepts), tagged."""
        def pump() -> None:
            for raw in iter(stream.readline, ''):
                if keep is None or keep(raw):
                    self(f'[{name}] {raw.rstrip()}')
            stream.close()
        thread = threading.Thread(target=pump, name=f'demo-relay-{name}', daemon=True)
        thread.start()
        return thread


def load_demo_dataset(spec: str, say: DemoPrinter):
    """The dataset of ``spec``; the SYNTHETIC scene if it is not on this machine."""
    if spec.split(':', 1)[0].lower() == SYNTHETIC_PREFIX:
        say.synthetic = True
        say(f'loading {spec}: the built-in SYNTHETIC scene (generated skeletons, not '
            'recorded data) ...')
        return load_dataset(spec)
    say(f'loading {spec} ...')
    try:
        return load_dataset(spec)
    except DatasetNotFoundError as exc:
        say.synthetic = True
        say(f'{exc} -> running on the built-in SYNTHETIC scene instead ({SYNTHETIC_SPEC})')
        return load_dataset(SYNTHETIC_SPEC)


def run(args: argparse.Namespace) -> int:
    """Run the demo; returns 0 when the pipeline ran end to end."""
    discovery.isolate()  # before rclpy is imported anywhere in this process or its children

    from mhstp_ros.cli.training_progress import training_progress
    from mhstp_ros.io.bags import read_ground_truth, write_skeleton_bag
    from mhstp_ros.online.recognizer import OnlineRecognizer

    if args.sequences < 1:
        raise ConfigError(f'--sequences must be >= 1, got {args.sequences}')
    say = DemoPrinter()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    dataset = load_demo_dataset(args.dataset, say)
    split = alternating_subject_split(dataset.samples)[0]
    train_subjects = sorted({dataset.samples[i].subject for i in split.train})
    test_subjects = sorted({dataset.samples[i].subject for i in split.test})
    say(f'{dataset.name}: {len(dataset.samples)} {say.kind} samples, '
        f'{len(dataset.labels)} actions; train subjects {train_subjects}, '
        f'test subjects {test_subjects}')

    if args.model:
        model_path = Path(args.model)
        recognizer = OnlineRecognizer.load(model_path)
        say(f'using model {model_path}')
    else:
        model_path = out / 'model.npz'
        say(f'training the online model on {len(split.train)} {say.kind} samples '
            '(neutral SVM, action graph, stage-2 classifier) ...')
        t0 = time.perf_counter()
        recognizer = OnlineRecognizer()
        recognizer.fit(
            [dataset.samples[i] for i in split.train],
            progress=training_progress(say=lambda line: say(f'  {line}'),
                                       bars=False if args.quiet else None),
            jobs=core_jobs(int(recognizer.config.inner_folds)))
        recognizer.save(model_path)
        say(f'trained in {time.perf_counter() - t0:.1f} s -> {model_path}')
    classes = set(recognizer.classes_)
    danger = sorted(set(args.danger) & classes)
    if set(args.danger) - classes:
        say(f'note: danger labels {sorted(set(args.danger) - classes)} are not classes of '
            'this model and are ignored')

    picked = _pick_samples(dataset.samples, split.test, args.sequences, set(danger), args.seed)
    ids = [s.sequence_id for s in picked]
    sub = Dataset(name=dataset.name, samples=picked,
                  recordings={i: dataset.recordings[i] for i in ids},
                  nominal_fps=dataset.nominal_fps)
    bag = out / f'bag_seed{args.seed}'
    if bag.exists():
        shutil.rmtree(bag)
    write_skeleton_bag(sub, bag, gap_s=args.gap, convention=AZURE)
    truth = sorted(read_ground_truth(bag), key=lambda g: g.start_s)
    say(f'wrote {bag} (Azure Kinect convention) with {len(truth)} {say.kind} test recordings '
        f'({sum(g.label in danger for g in truth)} of danger classes {danger})')

    code = _run_pipeline(args, model_path, bag, truth, danger, say)
    say(f'finished in {time.perf_counter() - started:.0f} s')
    return code


def _start(cmd: list[str], env: dict[str, str], name: str, say: DemoPrinter,
           keep: Callable[[str], bool] | None = None
           ) -> tuple[subprocess.Popen, threading.Thread]:
    """A child process whose output (the lines ``keep`` accepts) is relayed through ``say``."""
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, bufsize=1)
    return proc, say.relay(name, proc.stdout, keep)


def _bringup_line(line: str) -> bool:
    """Whether a line of bringup's output is shown by the demo.

    Bringup's own lines (started, exited, restarted) and every node's warnings and errors
    are; the nodes' per-action lines and danger_alert's alert lines are not: the demo
    prints each action and alert itself.
    """
    if ']: ALERT {' in line:        # danger_alert's log of an alert the demo prints too
        return False
    return line.startswith('bringup:') or '[WARN]' in line or '[ERROR]' in line \
        or 'error:' in line


def _run_pipeline(args: argparse.Namespace, model_path: Path, bag: Path, truth: list,
                  danger: list[str], say: DemoPrinter) -> int:
    import rclpy
    from rclpy.node import Node
    from std_msgs.msg import String

    from mhstp_ros.ros.node_support import ACTIONS_QOS, ALERTS_QOS

    env = dict(os.environ, PYTHONUNBUFFERED='1')
    py = sys.executable
    say(f'ROS_DOMAIN_ID={env["ROS_DOMAIN_ID"]} '
        f'ROS_AUTOMATIC_DISCOVERY_RANGE={env["ROS_AUTOMATIC_DISCOVERY_RANGE"]}')
    params = Path(args.out) / 'demo_params.yaml'
    journal = Path(args.out) / 'demo_alerts.jsonl'  # the demo's own, fresh each run
    journal.unlink(missing_ok=True)
    params.write_text('/**:\n  ros__parameters:\n    danger_labels: ['  # [] = no alerts
                      + ', '.join(danger) + ']\n'
                      f"    journal_path: '{journal}'\n"
                      '    escalation_period_s: 0.0\n')  # nobody acknowledges in the demo
    relays = []
    pipeline, relay = _start(
        [py, '-m', 'mhstp_ros.cli.main', 'bringup', '--isolated', '--driver', 'azure',
         '--model', str(model_path), '--params-file', str(params)], env, 'bringup', say,
        keep=_bringup_line)
    relays.append(relay)
    rclpy.init()
    node = Node('mhstp_demo_listener')
    decisions: list[dict] = []
    alerts: list[dict] = []
    t0 = truth[0].sequence_start_s - args.gap if truth else 0.0

    def describe(d: dict) -> str:
        best, best_ov = None, 0.0
        for g in truth:
            ov = _overlap(d['t_start'], d['t_end'], g.start_s, g.end_s)
            if ov > best_ov:
                best, best_ov = g, ov
        if best is None:
            return 'truth: (no action at that time)'
        mark = 'OK' if best.label == d['label'] else 'WRONG'
        return f'truth: {best.label} [{mark}]'

    def on_action(msg: String) -> None:
        d = json.loads(msg.data)
        if d.get('provisional'):     # an early warning (early_warning:=true): not a decision
            say(f'  t={d["t_decided"] - t0:7.2f}s body {d["body"]}: suspected {d["label"]} '
                f'(run from {d["t_start"] - t0:.2f} s, still going on)')
            return
        decisions.append(d)
        say(f'  t={d["t_start"] - t0:7.2f}..{d["t_end"] - t0:6.2f}s body {d["body"]}: '
            f'{d["label"]:<20} conf {d["confidence"]:.2f} stage {d["stage"]}'
            f'{"  ** DANGER **" if d["danger"] else ""}   {describe(d)}')

    def on_alert(msg: String) -> None:
        alerts.append(json.loads(msg.data))

    node.create_subscription(String, 'actions', on_action, ACTIONS_QOS)
    node.create_subscription(String, 'alerts', on_alert, ALERTS_QOS)
    replay = None
    try:
        # Every stage must be subscribed (each does so once its model is loaded) and the
        # listener matched before the first frame: the topics are volatile, so a frame or
        # an action published earlier is lost to a late subscriber.
        deadline = time.monotonic() + 120.0
        while not stages_connected(node, action_listeners=2):  # danger_alert, us
            if pipeline.poll() is not None:
                raise MhstpError(f'bringup exited with code {pipeline.returncode}')
            if time.monotonic() > deadline:
                raise MhstpError('the graph did not come up within 120 s')
            rclpy.spin_once(node, timeout_sec=0.1)
        # Then wait until the adapter subscribes to the skeleton topic before replaying.
        replay, relay = _start(
            [py, '-m', 'mhstp_ros.cli.main', 'replay', str(bag), '--rate', str(args.rate),
             '--topics', '/body_tracking_data', '--wait-for-subscribers', '1',
             '--wait-timeout', '120'], env, 'replay', say)
        relays.append(relay)
        say(f'replaying at x{args.rate}; actions as the graph publishes them:')
        while replay.poll() is None:
            rclpy.spin_once(node, timeout_sec=0.1)
            if pipeline.poll() is not None:
                raise MhstpError(f'bringup exited with code {pipeline.returncode}')
        if replay.returncode != 0:
            raise MhstpError(f'the replay node exited with code {replay.returncode}')
        deadline = time.monotonic() + 4.0  # body timeout (2 s) + margin: last decision
        while time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.1)
    finally:
        for proc in (replay, pipeline):
            if proc is not None and proc.poll() is None:
                proc.send_signal(signal.SIGINT)
        for proc in (replay, pipeline):
            if proc is not None:
                try:
                    proc.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait()
        for relay in relays:
            relay.join(timeout=5)
        node.destroy_node()
        rclpy.try_shutdown()
    return _summary(decisions, alerts, truth, danger, say)


def _summary(decisions: list[dict], alerts: list[dict], truth: list, danger: list[str],
             say: DemoPrinter) -> int:
    matched = 0
    correct = 0
    for g in truth:
        best = max(decisions, default=None,
                   key=lambda d: _overlap(d['t_start'], d['t_end'], g.start_s, g.end_s))
        if best is not None and _overlap(best['t_start'], best['t_end'], g.start_s,
                                         g.end_s) > 0:
            matched += 1
            correct += best['label'] == g.label
    danger_truth = [g for g in truth if g.label in danger]

    def alerted_by(g, same_label: bool) -> bool:
        return any(_overlap(a['t_start'], a['t_end'], g.start_s, g.end_s) > 0
                   and (a['label'] == g.label or not same_label) for a in alerts)

    alerted = [g for g in danger_truth if alerted_by(g, True)]
    any_alert = [g for g in danger_truth if alerted_by(g, False)]
    say(f'summary ({say.kind} test-subject recordings, one action each):')
    say(f'  recordings replayed        {len(truth)}')
    say(f'  decisions published        {len(decisions)}')
    say(f'  recordings with a decision {matched}/{len(truth)}, correct label '
        f'{correct}/{len(truth)}')
    say(f'  danger actions alerted     {len(alerted)}/{len(danger_truth)} with their own '
        f'label, {len(any_alert)}/{len(danger_truth)} by some danger alert '
        f'(alerts published: {len(alerts)})')
    return 0 if decisions else 1
