"""Online evaluation on continuous streams: detections, latency and per-frame cost.

The test samples of each test subject are concatenated into one continuous stream with
``gap_s`` of neutral hold between them (a fixed time, 0, or drawn from a range per gap),
or, for a skeleton-csv dataset with ``start_s``/``end_s``, the test subjects' whole
recordings; they are fed frame by frame through a
:class:`~mhstp_ros.online.session.RecognitionSession`. A decision *detects* a true action
instance when the labels agree, their time spans overlap and the instance is not detected
yet (:func:`~mhstp_ros.online.streams.match_decisions`); latency is the decision time minus
the instance's true end. Recordings annotated with action points (``start_s = end_s``, e.g.
MSRC-12) are matched by decision time instead: within :data:`POINT_WINDOW_S` of the point,
closest first (:func:`~mhstp_ros.online.streams.match_action_points`), latency = decision
time minus the point, and repetition counting (decisions / points) is reported. Per-class
precision/recall/F1, F1 as a function of the latency tolerance (Action Points, Nowozin &
Shotton 2012) and the latency distribution are reported. ``unknown`` decisions are counted,
never matched. Each published decision's confidence is kept with whether it detected an
instance (:class:`~mhstp_ros.evaluation.calibration.ConfidenceRecords`, group
``published``): on a stream a wrong decision is also one that detects nothing, e.g. a
spurious action between two clips.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from mhstp_ros.core.skeleton import Dataset, Sample
from mhstp_ros.evaluation.calibration import ConfidenceRecords
from mhstp_ros.evaluation.protocols import split_jobs
from mhstp_ros.evaluation.segmented import split_model
from mhstp_ros.online.config import OnlineConfig
from mhstp_ros.online.decision import UNKNOWN, Decision
from mhstp_ros.online.recognizer import OnlineRecognizer
from mhstp_ros.online.streams import (
    POINT_WINDOW_S,
    Stream,
    concatenate_samples,
    is_point,
    match_action_points,
    match_decisions,
)

__all__ = ['POINT_WINDOW_S', 'TOLERANCES_S', 'StreamResult', 'build_test_streams',
           'evaluate_streams', 'run_stream']

#: Latency tolerances (s) at which the stream F1 is reported (``inf``: any latency).
TOLERANCES_S = (0.25, 0.5, 1.0, 2.0, math.inf)


def run_stream(rec: OnlineRecognizer, stream: Stream, body: int = 0
               ) -> tuple[list[Decision], np.ndarray, int]:
    """Feed a stream frame by frame; returns decisions, per-push seconds and rejections."""
    session = rec.new_session()
    out: list[Decision] = []
    cost = np.empty(len(stream.sequence))
    rejected = 0
    for i, (t, p) in enumerate(zip(stream.sequence.times, stream.sequence.positions,
                                   strict=True)):
        t0 = time.perf_counter()
        try:
            out += session.push(body, float(t), p)
        except ValueError:
            rejected += 1
        cost[i] = time.perf_counter() - t0
    out += session.flush(float(stream.sequence.times[-1]))
    return out, cost, rejected


@dataclass
class StreamResult:
    """Detection counts over every stream of one test (all folds and repeats)."""

    test: str
    mode: str
    labels: list[str] = field(default_factory=list)
    tp: dict = field(default_factory=dict)
    fp: dict = field(default_factory=dict)
    fn: dict = field(default_factory=dict)
    latencies: list[float] = field(default_factory=list)
    latency_by_label: list[str] = field(default_factory=list)
    latency_of_point: list[bool] = field(default_factory=list)
    #: per stream of action points: (decisions naming its labels, true points)
    counts: list[tuple[int, int]] = field(default_factory=list)
    #: per label, over the action-point streams: [decisions naming it, true points]
    class_counts: dict = field(default_factory=dict)
    decision_delays: list[float] = field(default_factory=list)
    n_unknown: int = 0
    n_decisions: int = 0
    n_truth: int = 0
    n_frames: int = 0
    push_seconds: list[np.ndarray] = field(default_factory=list)
    fold_f1: list[float] = field(default_factory=list)
    confidences: ConfidenceRecords = field(default_factory=ConfidenceRecords)
    #: per model: its fitted ``split_level`` (``nan``: runs are not split)
    split_levels: list[float] = field(default_factory=list)
    #: decisions of runs cut by the split (reason ``split``)
    n_split: int = 0
    #: per model with ``detector.enabled``: its chosen history, threshold and refractory
    detector_settings: list[str] = field(default_factory=list)
    #: the first stream scored: ``(name, truth, decisions)`` (for a timeline picture)
    example: tuple | None = None

    def add(self, decisions, truth, cost, runs=None) -> None:
        """Count one stream (intervals, or action points within :data:`POINT_WINDOW_S`).

        ``runs``: the run classifier's trace of ``decisions`` (confidence before
        calibration), or ``None``.
        """
        points = bool(truth) and all(is_point(t) for t in truth)
        if points:
            matches, false_pos, missed = match_action_points(decisions, truth, POINT_WINDOW_S)
            labels = {t[0] for t in truth}
            self.counts.append((sum(d.label in labels for d in decisions), len(truth)))
            for lab in labels:
                got = self.class_counts.setdefault(lab, [0, 0])
                got[0] += sum(d.label == lab for d in decisions)
                got[1] += sum(t[0] == lab for t in truth)
        else:
            matches, false_pos, missed = match_decisions(decisions, truth)
        for lab in {t[0] for t in truth} | {d.label for d in decisions if d.label != UNKNOWN}:
            if lab not in self.labels:
                self.labels.append(lab)
        for _i, j, lat in matches:
            lab = truth[j][0]
            self.tp[lab] = self.tp.get(lab, 0) + 1
            self.latencies.append(lat)
            self.latency_by_label.append(lab)
            self.latency_of_point.append(points)
        for i in false_pos:
            lab = decisions[i].label
            if lab == UNKNOWN:
                self.n_unknown += 1
            else:
                self.fp[lab] = self.fp.get(lab, 0) + 1
        for j in missed:
            self.fn[truth[j][0]] = self.fn.get(truth[j][0], 0) + 1
        detected = {i for i, _, _ in matches}
        self.confidences.add_published(decisions, [i in detected for i in range(len(decisions))],
                                       runs)
        self.decision_delays += [d.t_decided - d.t_end for d in decisions
                                 if d.reason.startswith('neutral')]
        self.n_decisions += len(decisions)
        self.n_split += sum(d.reason.startswith('split') for d in decisions)
        self.n_truth += len(truth)
        self.n_frames += len(cost)
        self.push_seconds.append(cost)

    def per_class(self, tolerance: float = math.inf) -> dict[str, dict[str, float]]:
        """Precision/recall/F1 per class; detections later than ``tolerance`` s are misses.

        For action points, decisions more than ``tolerance`` s before the point miss too.
        """
        late = {}
        for lat, lab, point in zip(self.latencies, self.latency_by_label,
                                   self.latency_of_point, strict=True):
            if lat > tolerance or (point and lat < -tolerance):
                late[lab] = late.get(lab, 0) + 1
        out = {}
        for lab in sorted(self.labels):
            tp = self.tp.get(lab, 0) - late.get(lab, 0)
            fp = self.fp.get(lab, 0) + late.get(lab, 0)
            fn = self.fn.get(lab, 0) + late.get(lab, 0)
            p = tp / (tp + fp) if tp + fp else 0.0
            r = tp / (tp + fn) if tp + fn else 0.0
            f = 2 * p * r / (p + r) if p + r else 0.0
            out[lab] = {'precision': p, 'recall': r, 'f1': f, 'support': tp + fn}
        return out

    def macro(self, tolerance: float = math.inf) -> dict[str, float]:
        """Macro-averaged precision/recall/F1 over the classes with true instances."""
        pc = [v for v in self.per_class(tolerance).values() if v['support'] > 0]
        if not pc:
            return {'precision': float('nan'), 'recall': float('nan'), 'f1': float('nan')}
        return {k: float(np.mean([v[k] for v in pc])) for k in ('precision', 'recall', 'f1')}

    def counting(self) -> dict[str, float]:
        """Repetition counting on action-point streams: detected / true repetitions.

        A stream's detected repetitions are its decisions that name one of its labels.
        ``ratio``: over all streams; ``within_10pct``: share of streams counted within 10 %;
        ``by_class``: the ratio per label. Empty without action-point streams.
        """
        if not self.counts:
            return {}
        got, true = np.array(self.counts, dtype=float).T
        ok = np.abs(got - true) <= 0.1 * true
        return {'ratio': float(got.sum() / max(true.sum(), 1.0)),
                'within_10pct': float(ok.mean()), 'streams': float(len(true)),
                'by_class': {lab: g / max(t, 1) for lab, (g, t)
                             in sorted(self.class_counts.items())}}

    def latency_quantiles(self) -> dict[str, float]:
        """Latency percentiles (s) of the detected instances."""
        if not self.latencies:
            return {'p05': float('nan'), 'p50': float('nan'), 'p95': float('nan')}
        q = np.percentile(self.latencies, [5, 50, 95])
        return {'p05': float(q[0]), 'p50': float(q[1]), 'p95': float(q[2])}

    def delay_quantiles(self) -> dict[str, float]:
        """System delay (s): decision time minus the end of the decided run's last window.

        For runs ended by the neutral pose this is the neutral confirmation (one window plus
        ``confirm_windows - 1``); it does not depend on any ground truth.
        """
        if not self.decision_delays:
            return {'p50': float('nan'), 'p95': float('nan'), 'max': float('nan')}
        q = np.percentile(self.decision_delays, [50, 95, 100])
        return {'p50': float(q[0]), 'p95': float(q[1]), 'max': float(q[2])}

    def push_cost_us(self) -> dict[str, float]:
        """Per-frame cost of ``session.push`` in microseconds (median, mean, p99)."""
        if not self.push_seconds:
            return {}
        c = np.concatenate(self.push_seconds) * 1e6
        return {'median': float(np.median(c)), 'mean': float(np.mean(c)),
                'p99': float(np.percentile(c, 99))}


def build_test_streams(dataset: Dataset, test_idx: Sequence[int], *,
                       gap_s: float | tuple[float, float], seed: int) -> list[Stream]:
    """The continuous test streams of a split (see the module docstring)."""
    samples = [dataset.samples[i] for i in test_idx]
    if any(s.start_s is not None or s.end_s is not None for s in samples):
        # skeleton-csv streams: the recordings of the test samples, with their intervals
        by_seq: dict[str, list[Sample]] = {}
        for s in samples:
            by_seq.setdefault(s.sequence_id, []).append(s)
        out = []
        for seq_id, group in by_seq.items():
            bodies = dataset.recordings.get(seq_id) or {0: group[0].skeleton}
            body_seq = bodies.get(group[0].skeleton.body) or next(iter(bodies.values()))
            truth = [(s.label, float(s.start_s if s.start_s is not None else body_seq.times[0]),
                      float(s.end_s if s.end_s is not None else body_seq.times[-1]))
                     for s in group]
            out.append(Stream(seq_id, body_seq, sorted(truth, key=lambda x: x[1])))
        return out
    rng = np.random.default_rng(seed)
    by_subject: dict[str, list[Sample]] = {}
    for s in samples:
        by_subject.setdefault(s.subject, []).append(s)
    out = []
    for subj in sorted(by_subject):
        group = by_subject[subj]
        order = rng.permutation(len(group))
        out.append(concatenate_samples([group[i] for i in order], gap_s=gap_s,
                                       fps=dataset.nominal_fps, name=f'subject {subj}',
                                       rng=rng))
    return out


def evaluate_streams(dataset: Dataset, protocol: str, config: OnlineConfig, *,
                     repeats: int = 1, seed: int = 0,
                     gap_s: float | tuple[float, float] = 1.0, mhstp_config=None,
                     progress=None, fit_progress=None,
                     models: dict | None = None) -> list[StreamResult]:
    """Continuous-stream detection under ``protocol`` (cross-subject splits only).

    ``fit_progress``: passed to every split's :meth:`OnlineRecognizer.fit` (its phases).
    ``models``: shared with :func:`~mhstp_ros.evaluation.segmented.evaluate_segmented`
    (:func:`~mhstp_ros.evaluation.segmented.split_model`).
    """
    out = []
    for subset, test, samples, jobs in split_jobs(dataset, protocol, repeats, seed):
        if protocol == 'thesis' and test != 'Test 3':
            continue   # cross-instance splits put the same subjects in train and test
        res = StreamResult(f'{subset} {test}', config.mode)
        sub_ds = Dataset(dataset.name, samples, dataset.recordings, dataset.nominal_fps)
        for sp, rs in jobs:
            cfg = dataclasses.replace(config, random_state=rs)
            rec = split_model(models, (subset, test), sp, cfg, mhstp_config, samples,
                              fit_progress)
            res.split_levels.append(float(rec.segmenter_.split_level_))
            det = getattr(rec, 'detector_', None)
            if det is not None:
                res.detector_settings.append(
                    f'history {det.history_s_:g} s, threshold {det.threshold_:g}, refractory '
                    f'{det.selection_["refractory"]:g} of the point spacing')
            before = (sum(res.tp.values()), sum(res.fp.values()), sum(res.fn.values()))
            for stream in build_test_streams(sub_ds, sp.test, gap_s=gap_s, seed=rs):
                rec.classifier_.trace = []
                decisions, cost, _ = run_stream(rec, stream)
                res.add(decisions, stream.truth, cost, rec.classifier_.trace)
                rec.classifier_.trace = None
                if res.example is None:
                    res.example = (f'{sp.name} seed {rs}: {stream.name}', stream.truth,
                                   decisions)
            tp = sum(res.tp.values()) - before[0]
            fp = sum(res.fp.values()) - before[1]
            fn = sum(res.fn.values()) - before[2]
            res.fold_f1.append(2 * tp / max(2 * tp + fp + fn, 1))
            if progress:
                progress(f'{subset} {test} {sp.name} seed {rs}: stream micro-F1 '
                         f'{res.fold_f1[-1]:.3f}')
        out.append(res)
    return out
