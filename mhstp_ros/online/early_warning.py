"""Early warning: a provisional decision while a body's run is still going on (pure).

The run classifier decides a run once a neutral pose ends it, i.e. after the action. For a
danger class that is late, so :class:`EarlyWarning` scores each body's *open* run every
``every`` non-neutral windows from ``min_windows`` on and, the first time the leading class
is a watched one with a probability of at least ``threshold``, reports a *provisional*
:class:`~mhstp_ros.online.decision.Decision` (``provisional=True``, reason ``open+early``,
``t_end`` the run's last window so far, ``t_decided`` the time of the check). At most one
per run. When the run ends, :meth:`EarlyWarning.settle` writes the provisional label into
the final decision (``suspected_label``): the final decision *confirms* it when its label is
the same and *withdraws* it otherwise; the ``danger_alert`` node turns the two into a
``suspected`` alert and then ``raised`` (same id) or ``withdrawn``.

Two scorers (:data:`SCORERS`):

* ``stage1``: the action graph's running posterior, a softmax of the
  forward-algorithm log likelihood of the windows so far per window
  (:meth:`ActionGraph.forward_scores
  <mhstp_ros.learn.action_graph.ActionGraph.forward_scores>`), with stage 1's fitted
  temperature: about a millisecond per check.
* ``stage2``: stage 2 (the run classifier's second stage) on the frames of the run so far,
  with its context windows before: its ``predict_proba``. The stage that decides every run
  on the shipped datasets, but trained on whole clips; one check costs about one stage-2
  decision.
* ``both`` (default): the two must name the same class, with the smaller of their probabilities;
  stage 2 is only asked when stage 1's leader could raise on its own, so most checks cost
  what a ``stage1`` check costs.

The class set is the caller's: ``labels`` (the node passes its danger labels; ``None`` =
every class). The settings are not part of the model file: :class:`EarlySettings` holds the
defaults (chosen on training subjects, docs/results.md, "Early warning") and the nodes take
them as parameters. A run is only checked once it has at least the session's
``min_run_windows`` windows, so a run with a provisional decision is never dropped as a
fragment: it always gets a final decision.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np
from scipy.special import softmax

from mhstp_ros.errors import ConfigError
from mhstp_ros.online.decision import Decision
from mhstp_ros.online.runs import Run

if TYPE_CHECKING:  # annotations only: the recognizer imports the session, which imports this
    from mhstp_ros.online.recognizer import OnlineRecognizer

__all__ = ['EARLY_REASON', 'SCORERS', 'EarlySettings', 'EarlyWarning', 'both_leader']

#: What scores an open run (``both``: stage 1 and stage 2 must name the same class).
SCORERS: tuple[str, ...] = ('stage2', 'stage1', 'both')


def both_leader(s1: tuple[str, float], s2: tuple[str, float]) -> tuple[str, float]:
    """The ``both`` scorer's leader from the two stages' ``(label, probability)``."""
    return (s1[0], min(s1[1], s2[1])) if s1[0] == s2[0] else ('', 0.0)
#: ``reason`` of a provisional decision.
EARLY_REASON = 'open+early'


@dataclass(frozen=True)
class EarlySettings:
    """When an open run raises a provisional decision.

    Attributes:
        scorer: one of :data:`SCORERS`.
        threshold: probability (0..1] the leading watched class must reach.
        min_windows: non-neutral windows of the run before its first check (at least the
            session's ``min_run_windows`` is used).
        every: windows between two checks of the same run (1 = every window).
        agree: consecutive checks of the run whose leader must be the same watched class
            at ``threshold`` or above (1 = the first such check raises).
    """

    scorer: str = 'both'
    threshold: float = 0.5
    min_windows: int = 4
    every: int = 1
    agree: int = 1

    def validate(self) -> EarlySettings:
        """Return ``self``; :class:`ConfigError` naming the setting that is wrong."""
        if self.scorer not in SCORERS:
            raise ConfigError(f'early warning scorer must be one of {SCORERS}, '
                              f'got {self.scorer!r}')
        if isinstance(self.threshold, bool) or not 0.0 < float(self.threshold) <= 1.0:
            raise ConfigError(f'early warning threshold must be in (0, 1], '
                              f'got {self.threshold!r}')
        for name in ('min_windows', 'every', 'agree'):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ConfigError(f'early warning {name} must be an integer >= 1, got {v!r}')
        return self


class EarlyWarning:
    """Provisional decisions of open runs and their settlement (not thread-safe).

    Args:
        recognizer: a trained :class:`~mhstp_ros.online.recognizer.OnlineRecognizer`.
        settings: :class:`EarlySettings` (validated here).
        labels: the classes that may raise a provisional decision (``None``: every class).
        min_run_windows: the session's shortest decided run (checks start no earlier).
    """

    def __init__(self, recognizer: OnlineRecognizer, settings: EarlySettings | None = None,
                 labels: Iterable[str] | None = None, *, min_run_windows: int = 1):
        self.recognizer = recognizer
        self.settings = (settings or EarlySettings()).validate()
        classes = list(recognizer.classes_)
        self.labels = frozenset(classes if labels is None else (str(x) for x in labels))
        self.first = max(int(self.settings.min_windows), int(min_run_windows))
        #: body -> (run start, provisional label) of its open run's provisional decision
        self._pending: dict[int, tuple[float, str]] = {}
        self.n_checks = 0
        self.n_provisional = 0

    def due(self, n_windows: int) -> bool:
        """Whether an open run that just reached ``n_windows`` windows is checked."""
        s = self.settings
        return n_windows >= self.first and (n_windows - self.first) % s.every == 0

    def scores(self, run: Run, scorer: str) -> tuple[np.ndarray, list[str]]:
        """``(proba, classes)`` of an open run by ``stage1`` or ``stage2``."""
        cl = self.recognizer.classifier_
        if scorer == 'stage1':
            s1 = cl.stage1
            log_l = s1.graph_.forward_scores(s1.reduce(run.vecs)) / len(run.vecs)
            if not np.any(np.isfinite(log_l)):
                return np.zeros(len(log_l)), s1.classes_
            return softmax(log_l / s1.temperature_), s1.classes_
        _, proba, classes = cl.stage2.run_proba(raws=run.raws, n_frames=run.n_frames,
                                                extras=run.extras, positions=run.positions())
        return np.asarray(proba, dtype=np.float64), list(classes)

    def _best(self, run: Run, scorer: str) -> tuple[str, float]:
        proba, classes = self.scores(run, scorer)
        k = int(np.argmax(proba))
        return str(classes[k]), float(proba[k])

    def leader(self, run: Run) -> tuple[str, float, int]:
        """``(label, probability, stage)`` of the leading class of an open run.

        ``both``: stage 2 is only asked when stage 1's leader could raise; the leader is
        their common label with the smaller probability, or ``''`` when they differ.
        """
        scorer = self.settings.scorer
        if scorer != 'both':
            return (*self._best(run, scorer), 1 if scorer == 'stage1' else 2)
        label, conf = self._best(run, 'stage1')
        if not self.raises(label, conf):
            return label, conf, 1
        return (*both_leader((label, conf), self._best(run, 'stage2')), 2)

    def raises(self, label: str, confidence: float) -> bool:
        """Whether a leading ``label`` with this probability makes a provisional decision."""
        return label in self.labels and confidence >= self.settings.threshold

    def check(self, run: Run | None, t: float) -> Decision | None:
        """The provisional decision of an open run at stream time ``t``, or ``None``.

        ``run``: the snapshot of the open run (:meth:`RunTracker.open_run
        <mhstp_ros.online.runs.RunTracker.open_run>`) after the window that just joined
        it. Runs that are not due, or already have a provisional decision, give ``None``.
        """
        if run is None or not self.due(len(run.vecs)):
            return None
        done = self._pending.get(run.body)
        if done is not None and done[0] == run.t_start:
            return None
        self.n_checks += 1
        label, conf, stage = self.leader(run)
        if not self.raises(label, conf):
            return None
        self._pending[run.body] = (run.t_start, label)
        self.n_provisional += 1
        return Decision(body=run.body, label=label, confidence=conf, stage=stage,
                        t_start=float(run.t_start), t_end=float(run.t_end),
                        t_decided=float(t), margin=math.nan, n_windows=len(run.vecs),
                        reason=EARLY_REASON, provisional=True)

    def settle(self, decisions: Iterable[Decision]) -> list[Decision]:
        """Final decisions with ``suspected_label`` set where their run had a provisional one."""
        out = []
        for d in decisions:
            done = self._pending.get(d.body)
            if done is not None and not d.provisional and done[0] == d.t_start:
                del self._pending[d.body]
                d = replace(d, suspected_label=done[1])
            out.append(d)
        return out

    def forget(self, body: int) -> None:
        """Drop what is kept of ``body`` (it left and its run was decided)."""
        self._pending.pop(body, None)
