"""ROS 2 node ``action_classifier``: labelled windows in, decided actions out.

Subscribes ``labelled_mhstp``, rebuilds each body's runs with the segmenter's neutral
verdicts (:class:`~mhstp_ros.online.feeds.SegmentFeed`, neutral given: the same runs as the
segmenter's) and decides every ended run (:class:`~mhstp_ros.online.feeds.RunDecider`:
action graph, routing, stage 2 on the run's frames, which travel inside the windows,
novelty). Decisions run on a worker thread, so a slow stage 2 never blocks the subscription.
A run whose inputs are final before its end is confirmed (the confirming neutral windows
that are its context after it have arrived, the last one has not) is decided ahead on the
same thread while nothing more urgent waits (:meth:`RunDecider.prepare
<mhstp_ros.online.feeds.RunDecider.prepare>`), so the confirming window only publishes it:
the same decision, without a stage 2 between that window and the action. Each decision is
published on ``actions`` as ``std_msgs/String`` JSON
(:func:`mhstp_ros.online.danger.decision_to_dict` plus ``"schema"``: :data:`ACTIONS_SCHEMA`).
At shutdown the runs still queued are decided and published first.

A model trained with ``detector.enabled`` publishes the action points of its
:class:`~mhstp_ros.online.point_detector.PointTracker` instead (one per repetition, as a
session does; on the subscription thread, each window in order); its runs are tracked
but not decided.

With ``early_warning`` the open run of each body is scored every ``early_every`` windows
while it goes on (:class:`~mhstp_ros.online.early_warning.EarlyWarning`, on the same worker
thread, in order with the decisions); the first time a danger class leads it, a provisional
action (``"provisional": true``) is published, and the run's final decision then carries
``suspected_label``.
"""

from __future__ import annotations

import itertools
import json
import queue
import threading
import time
from typing import Any

from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import String

from mhstp_ros.errors import ConfigError, DataError, MhstpError
from mhstp_ros.msg_adapters.short_mhstp import decode_window_message
from mhstp_ros.online.danger import DangerPolicy, decision_to_dict
from mhstp_ros.online.decision import UNKNOWN, Decision
from mhstp_ros.online.early_warning import SCORERS, EarlySettings, EarlyWarning
from mhstp_ros.online.feeds import RunDecider, SegmentFeed
from mhstp_ros.online.runs import Run
from mhstp_ros.ros.node_support import (
    ACTIONS_QOS,
    MHSTP_QOS,
    WARN,
    ParameterError,
    declare,
    declare_diagnostics,
    given,
    run_nodes,
)
from mhstp_ros.ros.stage_params import (
    declare_model,
    declare_segmentation,
    grid_shapes,
    wait_acked,
)

INPUT_TOPIC = 'labelled_mhstp'
OUTPUT_TOPIC = 'actions'
#: ``"schema"`` of the ``actions`` JSON (2: ``provisional`` and ``suspected_label``).
ACTIONS_SCHEMA = 2
#: Runs waiting for a decision above which diagnostics WARN (decisions fall behind).
BACKLOG_WARN_RUNS = 20
#: How long :meth:`ClassifierNode.shutdown` waits for the queued runs to be decided (s).
SHUTDOWN_TIMEOUT_S = 60.0
#: Worker queue priorities: ended runs and early checks in arrival order, then the stop
#: marker (after what was queued before it), runs decided ahead only when nothing else waits.
_URGENT, _STOP, _AHEAD = 0, 1, 2


def encode_action(decision: Decision, *, danger: bool) -> str:
    """The ``actions`` JSON text of one decision (non-finite numbers as ``null``)."""
    doc = decision_to_dict(decision, danger=danger)
    doc['schema'] = ACTIONS_SCHEMA
    return json.dumps(doc, sort_keys=True, allow_nan=False)


class ClassifierNode(Node):
    """Two-stage action classification of every ended run, on a worker thread."""

    NODE_NAME = 'action_classifier'

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(self.NODE_NAME, **kwargs)
        danger = declare(self, 'danger_labels', [],
                         'Danger classes (model class names), required: a short run decided '
                         'as one of these is published anyway (alert_short_runs), and '
                         'actions carry "danger": true for them; [] keeps no short run.',
                         type=Parameter.Type.STRING_ARRAY)
        alert_unknown = declare(self, 'alert_on_unknown', False,
                                'Treat unknown decisions as danger too (see danger_labels).')
        short_runs = declare(self, 'alert_short_runs', True,
                             "Decide runs shorter than the model's min_run_windows and publish "
                             'those decided as a danger label (else such fragments are '
                             'dropped).')
        novelty = declare(self, 'novelty', 'model',
                          "Novelty rejection of actions unlike every training clip: 'model' "
                          "(as trained), 'on' or 'off'.", choices=('model', 'on', 'off'))
        quantile = declare(self, 'novelty_quantile', -1.0,
                           'Share of known actions by new people that novelty rejection may '
                           "reject, in [0, 1); -1 = the model's.", range=(-1.0, 1.0))
        if not given(self, 'danger_labels'):
            # its short-run rule depends on them: without them a short dangerous motion
            # would be dropped here, so a missing parameter must not start the node
            raise ConfigError('danger_labels is not set: give the danger classes in the '
                              'parameter file or with -p "danger_labels:=[fall, bend]" '
                              '(danger_labels:=[] keeps no short run)')
        if quantile != -1.0 and not 0.0 <= quantile < 1.0:
            raise ParameterError('novelty_quantile', quantile, '-1.0 or a float in [0, 1)')
        early = declare_early(self)
        overrides = declare_segmentation(self)
        self.diag = declare_diagnostics(self)
        self.diag.extra = self._diagnostic_values
        recognizer = declare_model(self)
        if novelty != 'model':
            recognizer.set_novelty(enabled=novelty == 'on')
        if quantile != -1.0:
            recognizer.set_novelty(quantile=quantile)
        self.policy = DangerPolicy.create(list(danger), alert_on_unknown=alert_unknown,
                                          known_labels=list(recognizer.classes_))
        keep = sorted(self.policy.danger_labels) if short_runs else []
        if short_runs and alert_unknown:
            keep.append(UNKNOWN)
        self.shapes = grid_shapes(recognizer)
        self.segments = SegmentFeed(recognizer, **overrides)
        self.decider = RunDecider(recognizer, keep)
        self.points = None if recognizer.detector_ is None else \
            recognizer.detector_.new_tracker(recognizer.windows_)
        self.early = None if early is None else EarlyWarning(
            recognizer, early, self.policy.danger_labels,
            min_run_windows=self.segments.tracker.min_run_windows)
        self.n_actions = 0
        self.last_decision_s = 0.0
        #: ``(priority, sequence, item)``: ended runs to decide (a list), an open run to
        #: score ``(run, t)``, a run to decide ahead (a :class:`Run`), the stop marker ``None``
        self._queue: queue.PriorityQueue[tuple[int, int, Any]] = queue.PriorityQueue()
        self._seq = itertools.count()
        self._closed = False
        self.pub = self.diag.create_publisher(String, OUTPUT_TOPIC, ACTIONS_QOS)
        self.sub = self.diag.create_subscription(PointCloud2, INPUT_TOPIC, self.on_window,
                                                 MHSTP_QOS)
        self._worker = threading.Thread(target=self._work, name='action_classifier.decide',
                                        daemon=True)
        self._worker.start()
        self.get_logger().info(
            f'{self.sub.topic_name} -> {self.pub.topic_name}: {len(recognizer.classes_)} '
            f'actions, novelty {"on" if recognizer.config.novelty.enabled else "off"}, '
            f'short runs kept for {keep or "no label"}, early warning '
            f'{"off" if early is None else early}')

    # -- callbacks ---------------------------------------------------------------------
    def on_window(self, msg: PointCloud2) -> None:
        """Track runs from one labelled window or event; queue the runs it ended."""
        self.diag.received()
        with self.diag.timed():
            try:
                m = decode_window_message(msg, self.shapes)
                runs, _ = self.segments.feed(m, neutral=m.neutral >= 0.5)
            except DataError as exc:
                self.diag.reject('bad_labelled_mhstp', str(exc))
                return
            except MhstpError as exc:  # a window without the frames the model needs
                self.diag.reject('bad_window', str(exc))
                return
            if self.points is not None:
                self._point(m)
                return
            if self.early is not None and m.window is not None and not runs \
                    and not self._closed:
                run = self.segments.tracker.open_run(m.body)
                if run is not None and run.t_end == m.window.t_end and \
                        self.early.due(len(run.vecs)):
                    self._put(_URGENT, (run, float(m.window.t_end)))
            if not runs:
                if m.window is not None and m.neutral >= 0.5 and not self._closed:
                    ending = self.segments.tracker.ending_run(m.body)
                    if ending is not None:
                        self._put(_AHEAD, ending)
                return
            if self._closed:             # after shutdown (composed graph still draining)
                self._decide(runs)
            else:
                self._put(_URGENT, runs)
                backlog = self._queue.qsize()
                if backlog > BACKLOG_WARN_RUNS:
                    self.diag.condition('backlog', WARN, f'{backlog} runs wait for a decision')

    def _point(self, m) -> None:
        """Detector model: the action point of a window, published at once."""
        if m.window is None:                     # a gap or a body that left
            self.points.reset(m.body)
            return
        try:
            decisions = self.points.push(m.body, m.window)
        except MhstpError as exc:                # a window without its frames
            self.diag.reject('bad_window', str(exc))
            return
        except Exception as exc:  # noqa: BLE001 - a core bug must not stop the node
            self.diag.reject('internal_error', f'point detector of body {m.body}: '
                                               f'{type(exc).__name__}: {exc}')
            return
        for d in decisions:
            self._publish(d)

    def shutdown(self) -> None:
        """Decide and publish every queued run, then stop the worker."""
        self._closed = True
        self._put(_STOP, None)
        self._worker.join(SHUTDOWN_TIMEOUT_S)
        if self._worker.is_alive():
            self.get_logger().error(f'decisions still running after {SHUTDOWN_TIMEOUT_S} s')
        wait_acked(self, self.pub)

    # -- worker ------------------------------------------------------------------------
    def _put(self, priority: int, item: Any) -> None:
        self._queue.put((priority, next(self._seq), item))

    def _work(self) -> None:
        while True:
            _, _, item = self._queue.get()
            if item is None:
                return
            if isinstance(item, tuple):
                self._check_open(*item)
            elif isinstance(item, Run):
                self._prepare(item)
            else:
                self._decide(item)

    def _prepare(self, run: Run) -> None:
        """Decide a run ahead of its confirmed end (used if it ends as it is)."""
        try:
            self.decider.prepare(run)
        except Exception as exc:  # noqa: BLE001 - the run is decided again at its end
            self.get_logger().warn(f'deciding body {run.body} ahead failed: '
                                   f'{type(exc).__name__}: {exc}', throttle_duration_sec=5.0)

    def _check_open(self, run: Run, t: float) -> None:
        """Score an open run; publish its provisional action when a danger class leads."""
        try:
            d = self.early.check(run, t)
        except Exception as exc:  # noqa: BLE001 - a core bug must not stop the node
            self.diag.reject('internal_error', f'early warning of body {run.body}: '
                                               f'{type(exc).__name__}: {exc}')
            return
        if d is not None:
            self._publish(d)

    def _decide(self, runs: list[Run]) -> None:
        started = time.perf_counter()
        try:
            decisions = self.decider.decide(runs)
        except Exception as exc:  # noqa: BLE001 - a core bug must not stop the node
            self.diag.reject('internal_error', f'deciding body {runs[0].body}: '
                                               f'{type(exc).__name__}: {exc}')
            return
        self.last_decision_s = time.perf_counter() - started
        if self.early is not None:
            decisions = self.early.settle(decisions)
        for d in decisions:
            self._publish(d)

    def _publish(self, d: Decision) -> None:
        text = encode_action(d, danger=self.policy.is_alert(d.label, d.rejected_label))
        self.pub.publish(String(data=text))
        self.diag.published()
        self.n_actions += 1
        self.get_logger().info(f'action {text}')

    def _diagnostic_values(self) -> dict[str, Any]:
        return {'bodies': len(self.segments.tracker.bodies), 'actions': self.n_actions,
                'runs_queued': self._queue.qsize(),
                'last_decision_ms': round(self.last_decision_s * 1e3, 3),
                'short_runs_dropped': self.decider.n_discarded_runs,
                'short_runs_kept': self.decider.n_kept_short_runs,
                'runs_decided_ahead': self.decider.n_prepared,
                'decisions_from_ahead': self.decider.n_prepared_used,
                'windows_missing': self.segments.n_missing_windows,
                'early_checks': self.early.n_checks if self.early else 0,
                'early_provisional': self.early.n_provisional if self.early else 0}


def declare_early(node: Node) -> EarlySettings | None:
    """The early-warning parameters (``None`` when ``early_warning`` is off)."""
    d = EarlySettings()
    on = declare(node, 'early_warning', False,
                 'Score each open run while it goes on and publish a provisional action '
                 '("provisional": true) once a danger class leads it (docs/online.md, '
                 '"Early warning").')
    scorer = declare(node, 'early_scorer', d.scorer,
                     "What scores an open run: stage1 (the action graph's forward "
                     'posterior), stage2 (stage 2 on its frames so far, about one stage-2 '
                     'decision per check) or both (the two must name the same class; '
                     'stage 2 only asked when stage 1 could raise).',
                     choices=SCORERS)
    threshold = declare(node, 'early_threshold', d.threshold,
                        'Probability the leading danger class must reach.', range=(0.0, 1.0))
    first = declare(node, 'early_min_windows', d.min_windows,
                    "Windows of the run before its first check (at least the model's "
                    'min_run_windows).', range=(1, 1000))
    every = declare(node, 'early_every', d.every, 'Windows between two checks of a run.',
                    range=(1, 1000))
    agree = declare(node, 'early_agree', d.agree,
                    'Consecutive checks that must agree on the danger class.', range=(1, 100))
    if not on:
        return None
    try:
        return EarlySettings(scorer, float(threshold), int(first), int(every),
                             int(agree)).validate()
    except ConfigError as exc:
        raise ParameterError('early_threshold', threshold, str(exc)) from None


def main(args: list[str] | None = None) -> None:
    """Entry point of the ``action_classifier`` executable."""
    run_nodes([ClassifierNode], args, 'action_classifier')


if __name__ == '__main__':
    main()
