"""What the online recogniser reports: one decided action of one body."""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ['UNKNOWN', 'Decision']


UNKNOWN = 'unknown'


@dataclass
class Decision:
    """One decided action of one body.

    Attributes:
        body: body id. label: action name or ``'unknown'``.
        confidence: 0..1, the probability that ``label`` is right: the deciding stage's
            class scores through its confidence map, fitted on held-out runs of the
            training subjects (:mod:`mhstp_ros.online.confidence`; a model without held-out
            runs keeps the training-fit softmax); 0 when unknown.
        stage: 1 or 2 (which stage produced ``label``).
        t_start, t_end: time span of the run's windows (s); t_decided: stream time of the
            frame that triggered the decision (s).
        margin: stage-1 log-likelihood margin best minus second best (``inf`` if only one
            action is possible, ``nan`` if none is).
        n_windows: short MH-STP windows in the run.
        stage1_label: stage-1 outcome (``'unknown'`` if it could not decide).
        reason: why the run ended (``'neutral'``, ``'split'``: cut where the next action
            began without rest, ``'max_run'``, ``'flush'``, ``'forget'``, ``'gap'``) and,
            after a ``+``, why stage 2 ran (``'unknown'``, ``'low_confidence'``,
            or ``'routed'`` when the fitted relative threshold is infinite) or why the label
            is unknown (``'novelty'``); ``'+short'`` marks a run shorter than
            ``min_run_windows`` kept because of its label (``keep_short_labels``).
        familiarity: stage 2 only: cosine similarity (-1..1) of the run's reduced stage-2
            features to the nearest training clip; low = unlike anything trained on
            (``nan`` when stage 1 decided).
        rejected_label: the label stage 2 would have given a run that novelty rejection
            turned into ``'unknown'`` (else ``''``); the recognizer node still alerts when
            it is a danger label.
        provisional: an early warning about a run still going on (reason ``open+early``,
            :mod:`mhstp_ros.online.early_warning`); its run's final decision follows.
        suspected_label: on a final decision, the label of the provisional decision its
            run had (``''``: none): the same label confirms it, another withdraws it.
    """

    body: int
    label: str
    confidence: float
    stage: int
    t_start: float
    t_end: float
    t_decided: float
    margin: float
    n_windows: int
    stage1_label: str = UNKNOWN
    reason: str = ''
    familiarity: float = math.nan
    rejected_label: str = ''
    provisional: bool = False
    suspected_label: str = ''
