"""Classification of one run: stage 1, routing to stage 2, and novelty rejection.

:class:`RunClassifier` decides a run the segmentation ended: the action graph first
(:class:`~mhstp_ros.online.stage1.Stage1`); in modes ``3a``/``3b`` the run goes to stage 2
(:mod:`mhstp_ros.online.stage2`) when stage 1 is unknown, and in ``3b`` also when the best
action is less than ``relative_threshold_`` times as likely as the second best (fitted on
inner folds by default, :func:`mhstp_ros.online.calibration.calibrate_routing`). With
novelty rejection on, a run unlike every training clip is reported ``'unknown'``
(:class:`~mhstp_ros.online.novelty.Novelty`). The published ``confidence`` is the deciding
stage's class scores through its calibrated map (:mod:`mhstp_ros.online.confidence`).

The training-time calibration replays the same held-out streams under several run rules,
so most runs it decides recur; :attr:`RunClassifier.memo` (a dict, off by default) keeps
each run's outcome by the content of its inputs so a recurring run is decided once.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.special import softmax

from mhstp_ros.errors import ModelError
from mhstp_ros.learn.confidence import ConfidenceMap
from mhstp_ros.online.confidence import RunConfidence, confidence_maps
from mhstp_ros.online.config import NoveltyConfig, OnlineConfig
from mhstp_ros.online.decision import UNKNOWN, Decision
from mhstp_ros.online.novelty import Novelty
from mhstp_ros.online.stage1 import Stage1
from mhstp_ros.online.stage2 import make_stage2
from mhstp_ros.online.state import FittedState
from mhstp_ros.online.training import array_digest

__all__ = ['PreparedOutcome', 'RunClassifier']


@dataclass(frozen=True)
class PreparedOutcome:
    """A run's outcome computed ahead (:meth:`RunClassifier.prepare`) and its inputs' key."""

    key: tuple
    outcome: tuple


class RunClassifier(FittedState):
    """Stage 1, routing, stage 2 and novelty of one run.

    Args:
        config: the online config (its ``mode``, ``graph``, ``routing``, ``stage2`` and
            ``novelty`` sections are read).

    Collaborators: ``stage1``, ``stage2`` and ``novelty``, each with its own fitted state.
    Fitted state of its own: ``relative_threshold_``, ``routing_cv_`` (the routing
    calibration report, ``None`` when the threshold was given) and ``confidence_`` (each
    stage's confidence map and the report of their fit, :mod:`mhstp_ros.online.confidence`).

    ``memo``: ``None`` (default), or a dict in which :meth:`decide` keeps each run's outcome
    by the content of its window vectors and stage-2 inputs (a run decided again gives the
    same outcome, read back). For a model that is not modified while the memo is set: the
    calibrations' throw-away inner models.

    ``trace``: ``None`` (default), or a list to which :meth:`decide` appends each run's
    :class:`~mhstp_ros.online.confidence.RunConfidence` (both stages' confidences before
    and after calibration; the evaluation's calibration report reads it).
    """

    FITTED = ('relative_threshold_',)
    FITTED_META = ('routing_cv_', 'confidence_')

    def __init__(self, config: OnlineConfig | None = None):
        config = config or OnlineConfig()
        self.mode = config.mode
        self.routing = config.routing
        self.stage1 = Stage1(config.graph, mode=config.mode, random_state=config.random_state)
        self.stage2 = make_stage2(config.stage2)
        self.novelty = Novelty(config.novelty)
        self.memo: dict | None = None
        self.trace: list[RunConfidence] | None = None
        #: decisions that used a prepared outcome (:meth:`prepare`)
        self.n_prepared_used = 0

    @property
    def classes_(self) -> list[str]:
        """Action labels, sorted."""
        return self.stage1.classes_

    def set_routing(self, threshold: float, report: dict | None) -> RunClassifier:
        """Fix the 3b relative threshold (``inf``: every run to stage 2)."""
        if not threshold >= 1.0:
            raise ModelError(f'relative_threshold {threshold} < 1')
        self.relative_threshold_ = float(threshold)
        self.routing_cv_ = report
        return self

    def set_confidence(self, state: dict, where: str = 'confidence calibration'
                       ) -> RunClassifier:
        """Set ``confidence_`` (see :func:`mhstp_ros.online.confidence.calibrate_confidence`)."""
        self._maps = confidence_maps(state, where)
        self.confidence_ = state
        return self

    def confidence_map(self, stage: int) -> ConfidenceMap:
        """The calibrated confidence map of stage ``1`` or ``2``."""
        return self._maps[f'stage{stage}']

    def set_novelty(self, enabled: bool | None = None, quantile: float | None = None) -> None:
        """Switch novelty rejection on or off and / or change its quantile."""
        c = self.novelty.config
        self.novelty.config = NoveltyConfig(
            enabled=c.enabled if enabled is None else bool(enabled),
            quantile=c.quantile if quantile is None else float(quantile))

    def check_fitted(self) -> None:
        """Raise :class:`ModelError` unless fitted or loaded."""
        if not hasattr(self, 'relative_threshold_'):
            raise ModelError('the run classifier is not fitted (fit or load it first)')

    def route(self, s1_decided: bool, margin: float) -> str:
        """Why stage 2 decides a run (``''``: stage 1 does)."""
        if self.mode in ('3a', '3b') and not s1_decided:
            return 'unknown'
        if self.mode == '3b':
            thr = self.relative_threshold_
            if math.isinf(thr):
                return 'routed'          # calibration found stage 2 better for every run
            if not margin >= math.log(thr):
                return 'low_confidence'
        return ''

    def decide(self, vecs: np.ndarray, raws: Sequence[np.ndarray], n_frames: Sequence[int],
               *, body: int = 0, t_start: float = math.nan, t_end: float = math.nan,
               t_decided: float = math.nan, reason: str = '',
               extras: Sequence[tuple] = (), positions: np.ndarray | None = None,
               prepared: PreparedOutcome | None = None) -> Decision:
        """Classify one run (see :meth:`mhstp_ros.online.recognizer.OnlineRecognizer.decide`).

        ``prepared``: the outcome :meth:`prepare` computed ahead for a run; it is used when
        its inputs equal this run's (by content), else ignored.
        """
        vecs = np.atleast_2d(np.asarray(vecs, dtype=np.float64))
        out = None
        if prepared is not None or self.memo is not None:
            key = self._memo_key(vecs, raws, n_frames, extras, positions)
            if prepared is not None and prepared.key == key:
                out = prepared.outcome
                self.n_prepared_used += 1
            elif self.memo is not None:
                out = self.memo.get(key)
                if out is None:
                    out = self.memo[key] = self._outcome(vecs, raws, n_frames, extras,
                                                         positions)
        if out is None:
            out = self._outcome(vecs, raws, n_frames, extras, positions)
        fields, suffix, trace = out
        if self.trace is not None:
            self.trace.append(trace)
        return Decision(body=body, t_start=float(t_start), t_end=float(t_end),
                        t_decided=float(t_decided), reason=f'{reason}{suffix}',
                        n_windows=len(vecs), **fields)

    def prepare(self, vecs: np.ndarray, raws: Sequence[np.ndarray], n_frames: Sequence[int],
                *, extras: Sequence[tuple] = (),
                positions: np.ndarray | None = None) -> PreparedOutcome:
        """The outcome of a run decided ahead, for :meth:`decide` (``prepared=``).

        What a run is decided as depends only on these inputs (not on its times or why it
        ended), so a run whose inputs are final before its end is confirmed can be decided
        while the confirmation is awaited; :meth:`decide` then only checks the inputs.
        """
        vecs = np.atleast_2d(np.asarray(vecs, dtype=np.float64))
        return PreparedOutcome(self._memo_key(vecs, raws, n_frames, extras, positions),
                               self._outcome(vecs, raws, n_frames, extras, positions))

    def _memo_key(self, vecs: np.ndarray, raws: Sequence[np.ndarray],
                  n_frames: Sequence[int], extras: Sequence[tuple],
                  positions: np.ndarray | None) -> tuple:
        """What a run's outcome depends on, by content (batch stage 2: the frames)."""
        if self.stage2.config.features == 'batch':
            return 'batch', array_digest(vecs), array_digest(positions)
        return ('superposed', array_digest(vecs), array_digest(*raws),
                tuple(int(n) for n in n_frames),
                array_digest(*(g for e in extras for g in e)))

    def _outcome(self, vecs: np.ndarray, raws: Sequence[np.ndarray], n_frames: Sequence[int],
                 extras: Sequence[tuple], positions: np.ndarray | None
                 ) -> tuple[dict, str, RunConfidence]:
        """``(Decision fields, reason suffix, confidences)`` of one run, whatever its times."""
        s1 = self.stage1.classify(vecs)
        novelty = self.novelty.config.enabled
        common = dict(margin=s1.margin, stage1_label=s1.label)
        trace = RunConfidence(stage1_label=s1.label)
        if s1.decided:
            trace.stage1_before = s1.confidence
            trace.stage1_after = self.confidence_map(1).confidence(
                s1.per_window, self.classes_.index(s1.label))
        why = self.route(s1.decided, s1.margin)
        if why:
            z2, scores, classes = self.stage2.run_scores(raws=raws, n_frames=n_frames,
                                                         extras=extras, positions=positions)
            k = int(np.argmax(scores))
            trace.stage2_label = str(classes[k])
            trace.stage2_before = float(softmax(scores / self.stage2.temperature)[k])
            trace.stage2_after = self.confidence_map(2).confidence(scores, k)
            fam = self.novelty.familiarity(z2[0])
            if novelty and fam < self.novelty.threshold():
                return dict(label=UNKNOWN, confidence=0.0, stage=2, familiarity=fam,
                            rejected_label=str(classes[k]), **common), f'+{why}+novelty', trace
            trace.stage, trace.label = 2, str(classes[k])
            return dict(label=str(classes[k]), confidence=trace.stage2_after, stage=2,
                        familiarity=fam, **common), f'+{why}', trace
        if novelty and np.max(s1.per_window) < self.stage1.novelty_threshold_:
            return dict(label=UNKNOWN, confidence=0.0, stage=1, rejected_label=s1.label,
                        **common), '+novelty', trace
        trace.stage, trace.label = 1, s1.label
        conf = trace.stage1_after if s1.decided else 0.0
        return dict(label=s1.label, confidence=conf, stage=1, **common), '', trace
