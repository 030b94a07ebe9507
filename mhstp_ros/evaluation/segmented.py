"""Online evaluation on segmented samples: the thesis 6.3 breakdown (Tables 9-17).

Every figure is computed from the real data each time: per split (and seeded repeat) the
whole online model is trained on the training samples only. Every test sample is fed frame
by frame through the stream engine; its non-neutral windows (by the trained SVM) are one
run, decided by :meth:`~mhstp_ros.online.recognizer.OnlineRecognizer.decide`. Reported per
test, as the thesis does: stage-1 misclassifications (share of all samples), unknown / low
confidence (share sent to stage 2 or reported unknown), stage-2 misclassifications (share
of the samples stage 2 decided) and the total error; ``accuracy = 1 - total``. Each
run's confidences, before and after calibration, are kept with their outcome
(:class:`~mhstp_ros.evaluation.calibration.ConfidenceRecords`) for the calibration report.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from mhstp_ros.core.skeleton import Dataset, Sample, SkeletonSequence
from mhstp_ros.evaluation.calibration import ConfidenceRecords
from mhstp_ros.evaluation.protocols import split_jobs
from mhstp_ros.online.action_points import repetition_samples
from mhstp_ros.online.confidence import describe_maps
from mhstp_ros.online.config import OnlineConfig
from mhstp_ros.online.decision import UNKNOWN, Decision
from mhstp_ros.online.recognizer import OnlineRecognizer
from mhstp_ros.online.training import training_sequences

__all__ = ['THESIS_LOSO_3B_ACCURACY', 'THESIS_ONLINE', 'SegmentedResult', 'evaluate_segmented',
           'sample_context', 'segment_decisions', 'split_model']

#: Thesis Tables 9, 12, 14, 17 (averages; its own 10-action Kinect dataset, 10x10x10 grid,
#: 15-D, 45 poses): {mode: {test: (stage-1 miscls %, unknown %, stage-2 miscls %, total %)}}.
#: Test 1 = 33 % cross-instance, Test 2 = 66 % cross-instance, Test 3 = 50 % cross-subject.
THESIS_ONLINE = {
    '1': {'Test 1': (9, 23, None, 32), 'Test 2': (8, 11, None, 19),
          'Test 3': (10, 18, None, 28)},
    '2': {'Test 1': (14, 0, None, 14), 'Test 2': (12, 0, None, 12),
          'Test 3': (16, 0, None, 16)},
    '3a': {'Test 1': (9, 22, 15, 10), 'Test 2': (9, 11, 11, 9), 'Test 3': (10, 18, 20, 12)},
    '3b': {'Test 1': (9, 22, 14, 9), 'Test 2': (8, 10, 10, 6), 'Test 3': (10, 18, 18, 10)},
}
#: Thesis Table 19: 3b leave-one-subject-out ("10 fold cross subject", 9 subjects): 96 %.
THESIS_LOSO_3B_ACCURACY = 96.0


@dataclass
class SegmentedResult:
    """Outcome counts of one (subset, test) over its splits and repeats."""

    subset: str
    test: str
    mode: str
    accuracies: list[float] = field(default_factory=list)
    n_test: list[int] = field(default_factory=list)
    stage1_wrong: int = 0
    stage1_decided: int = 0
    unknown_or_low: int = 0
    reported_unknown: int = 0
    stage2_wrong: int = 0
    stage2_decided: int = 0
    n_total: int = 0
    train_seconds: list[float] = field(default_factory=list)
    decide_seconds: list[float] = field(default_factory=list)
    thresholds: list[float] = field(default_factory=list)   # fitted 3b relative thresholds
    segmentation: list[str] = field(default_factory=list)   # fitted 'n_edge/confirm/min_run'
    confidences: ConfidenceRecords = field(default_factory=ConfidenceRecords)
    confidence_maps: list[str] = field(default_factory=list)  # fitted maps, per split

    def add(self, decisions: Sequence[Decision], truth: Sequence[str]) -> None:
        """Count one split's decisions against its true labels."""
        correct = 0
        for d, y in zip(decisions, truth, strict=True):
            self.n_total += 1
            if d.stage == 1 and d.label != UNKNOWN:
                self.stage1_decided += 1
                self.stage1_wrong += d.label != y
            else:
                self.unknown_or_low += 1
            if d.stage == 2:
                self.stage2_decided += 1
                self.stage2_wrong += d.label != y
            if d.label == UNKNOWN:
                self.reported_unknown += 1
            correct += d.label == y
        self.accuracies.append(correct / max(len(truth), 1))
        self.n_test.append(len(truth))

    def rates(self) -> dict[str, float]:
        """Thesis-style percentages (see the module docstring)."""
        n = max(self.n_total, 1)
        return {
            'stage1_misclassified': 100.0 * self.stage1_wrong / n,
            'unknown_or_low_confidence': 100.0 * self.unknown_or_low / n,
            'stage2_misclassified': (100.0 * self.stage2_wrong / self.stage2_decided
                                     if self.stage2_decided else float('nan')),
            'reported_unknown': 100.0 * self.reported_unknown / n,
            'total_error': 100.0 * (self.stage1_wrong + self.stage2_wrong
                                    + self.reported_unknown) / n,
            'stage2_rate': 100.0 * self.stage2_decided / n,
        }

    @property
    def mean(self) -> float:
        """Mean accuracy over splits, percent."""
        return 100.0 * float(np.mean(self.accuracies)) if self.accuracies else float('nan')

    @property
    def std(self) -> float:
        """Standard deviation of the accuracy over splits, percent."""
        return 100.0 * float(np.std(self.accuracies)) if self.accuracies else float('nan')


def sample_context(s: Sample, context_s: float = 1.0) -> SkeletonSequence:
    """The frames of a sample: the whole clip, or its interval plus ``context_s`` each side."""
    if s.start_s is None and s.end_s is None:
        return s.skeleton
    a = -np.inf if s.start_s is None else s.start_s - context_s
    b = np.inf if s.end_s is None else s.end_s + context_s
    return s.skeleton.crop(a, b)


def split_model(models: dict | None, where: tuple, split, config: OnlineConfig,
                mhstp_config, samples: Sequence[Sample], fit_progress=None
                ) -> OnlineRecognizer:
    """The model of one split trained on its training samples, once per ``models`` dict.

    The key is the subset and test, the training indices and the configuration, so the
    segmented and the stream evaluation of one command share each split's model (the dict
    holds every model until it is dropped).
    """
    key = (*where, tuple(int(i) for i in split.train), repr(config), repr(mhstp_config))
    if models is not None and key in models:
        return models[key]
    rec = OnlineRecognizer(config, mhstp_config).fit([samples[i] for i in split.train],
                                                     progress=fit_progress)
    if models is not None:
        models[key] = rec
    return rec


def segment_decisions(rec: OnlineRecognizer, samples: Sequence[Sample]) -> list[Decision]:
    """One decision per sample (:meth:`OnlineRecognizer.classify_sequence`).

    The frames are those the model is trained with: the clip, or for a stream sample its
    interval with up to 1 s of context each side, an action point its estimated repetition
    (``rec.config.points``; :func:`mhstp_ros.online.training.training_sequences`).
    """
    pts = rec.config.points
    reps = repetition_samples(samples, pts.lead_s, pts.tail_s)
    return [rec.classify_sequence(seq.times, seq.positions)
            for seq, _ in training_sequences(reps)]


def evaluate_segmented(dataset: Dataset, protocol: str, config: OnlineConfig, *,
                       repeats: int = 1, seed: int = 0, mhstp_config=None,
                       progress=None, split_by: str = 'class',
                       fit_progress=None, models: dict | None = None) -> list[SegmentedResult]:
    """Thesis 6.3 breakdown of ``config.mode`` under ``protocol`` (see the module docstring).

    ``fit_progress``: passed to every split's :meth:`OnlineRecognizer.fit` (its phases).
    ``models``: a dict shared with :func:`~mhstp_ros.evaluation.stream_detection.
    evaluate_streams`, so a split's model is trained once for both (:func:`split_model`).

    ``split_by``: how the thesis protocol's Tests 1-2 are drawn
    (:func:`mhstp_ros.evaluation.protocols.splits_for`; ``'instance'`` is the thesis' 6.3 design).
    """
    out = []
    for subset, test, samples, jobs in split_jobs(dataset, protocol, repeats, seed, split_by):
        res = SegmentedResult(subset, test, config.mode)
        for sp, rs in jobs:
            cfg = dataclasses.replace(config, random_state=rs)
            t0 = time.perf_counter()
            rec = split_model(models, (subset, test), sp, cfg, mhstp_config, samples,
                              fit_progress)
            res.train_seconds.append(time.perf_counter() - t0)
            seg = rec.segmenter_
            res.thresholds.append(rec.classifier_.relative_threshold_)
            res.segmentation.append(
                f'{seg.n_edge_}/{seg.confirm_windows_}/{seg.min_run_windows_}')
            res.confidence_maps.append(describe_maps(rec.classifier_.confidence_))
            test_samples = [samples[i] for i in sp.test]
            t1 = time.perf_counter()
            rec.classifier_.trace = []
            decisions = segment_decisions(rec, test_samples)
            res.decide_seconds.append((time.perf_counter() - t1) / max(len(test_samples), 1))
            truth = [s.label for s in test_samples]
            res.add(decisions, truth)
            # one trace per decided run; a sample without windows has none
            traced = [y for d, y in zip(decisions, truth, strict=True)
                      if d.reason != 'no_window']
            res.confidences.add(rec.classifier_.trace, traced)
            rec.classifier_.trace = None
            if progress:
                progress(f'{subset} {test} {sp.name} seed {rs}: {100 * res.accuracies[-1]:.1f}%')
        out.append(res)
    return out
