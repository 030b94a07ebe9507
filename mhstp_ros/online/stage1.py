"""Stage 1 of a run's classification: the action graph over its window vectors.

The run's non-neutral window vectors are reduced by PCA (fitted on the training runs'
windows) and decoded by the :class:`~mhstp_ros.learn.action_graph.ActionGraph` (thesis 4.3.2,
hmmlearn-style log space). :attr:`Stage1Result.confidence` is a softmax of the per-window
action scores with a temperature fitted on the training runs themselves (NLL): the graph has
seen those runs, so it is over-confident on new people; the published confidence maps the
same scores through a calibration fitted on held-out runs (:mod:`mhstp_ros.online.confidence`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.special import softmax

from mhstp_ros.errors import ModelError
from mhstp_ros.learn.action_graph import ActionGraph
from mhstp_ros.learn.classifiers import fit_temperature
from mhstp_ros.learn.neutral import fast_pca
from mhstp_ros.learn.reduction import PCAReducer, linear_map
from mhstp_ros.online.config import GraphConfig
from mhstp_ros.online.decision import UNKNOWN
from mhstp_ros.online.state import FittedState

__all__ = ['EM_ITERATIONS', 'SMOOTHING', 'Stage1', 'Stage1Result']

#: Mode 2: probability that replaces zero transitions before the per-action EM (thesis 6.3.3).
SMOOTHING = 1e-3
#: Mode 2: EM iterations per action.
EM_ITERATIONS = 10
#: Salient-pose covariance (docs/online.md, "Differences from the thesis").
COVARIANCE = 'diag'


@dataclass
class Stage1Result:
    """Stage-1 outcome of one run.

    Attributes:
        label: best action, or ``'unknown'`` (every action ``-inf``, or a tie).
        decided: whether ``label`` is an action.
        margin: log-likelihood margin best minus second best (``inf`` if only one action
            is possible, ``nan`` if none is).
        per_window: (n_classes,) action log scores divided by the run's windows.
        confidence: softmax probability of ``label`` with the training-fit temperature
            (0 if unknown); uncalibrated.
    """

    label: str
    decided: bool
    margin: float
    per_window: np.ndarray
    confidence: float


class Stage1(FittedState):
    """PCA + action graph on a run's window vectors.

    Args:
        config: graph settings.
        mode: the thesis mode; ``'2'`` smooths the transitions and refines them by EM.
        random_state: seed of the salient-pose GMM.

    Fitted state: ``reducer_`` (PCA), ``graph_``, ``temperature_`` and
    ``novelty_threshold_`` (the training runs' best per-window score at the novelty
    quantile: a run stage 1 decides below it is unlike the training runs).
    """

    FITTED = ('temperature_', 'novelty_threshold_')
    FITTED_ESTIMATORS = ('reducer_', 'graph_')

    def __init__(self, config: GraphConfig | None = None, *, mode: str = '3b',
                 random_state: int = 0):
        self.config = config or GraphConfig()
        self.mode = mode
        self.random_state = random_state

    def new_graph(self, n_windows: int, transitions: str | None = None) -> ActionGraph:
        """An unfitted graph for ``n_windows`` training windows (poses capped by them)."""
        c = self.config
        if transitions is None:
            transitions = 'em' if self.mode == '2' else 'counts'
        return ActionGraph(min(int(c.n_poses), int(n_windows)), covariance_type=COVARIANCE,
                           transitions=transitions, decoder=c.decoder, smoothing=SMOOTHING,
                           n_iter=EM_ITERATIONS, random_state=self.random_state)

    def fit(self, vecs: np.ndarray, lengths: np.ndarray, labels: Sequence[str], *,
            novelty_quantile: float) -> Stage1:
        """Fit on the training runs' windows ``vecs`` (sum(lengths), D), runs in order."""
        mean, comps = fast_pca(vecs, int(self.config.dim))
        self.reducer_ = PCAReducer.from_map(mean, comps, params={'n_components': len(comps)})
        z = self.reduce(vecs)
        self.graph_ = self.new_graph(len(vecs)).fit(z, lengths, labels)
        scores = self.graph_.score(z, lengths) / lengths[:, None]
        y_idx = np.searchsorted(self.graph_.classes_, labels)
        ok = np.isfinite(scores[np.arange(len(y_idx)), y_idx])
        finite = np.where(np.isfinite(scores), scores, -1e6)
        self.temperature_ = fit_temperature(finite[ok], y_idx[ok]) if ok.sum() > 1 else 1.0
        best = np.max(scores, axis=1)
        best = best[np.isfinite(best)]
        self.novelty_threshold_ = float(np.quantile(best, novelty_quantile)) \
            if best.size else -np.inf
        return self

    @property
    def classes_(self) -> list[str]:
        """Action labels, sorted."""
        return [str(x) for x in self.graph_.classes_]

    def check_fitted(self) -> None:
        """Raise :class:`ModelError` unless fitted or loaded."""
        if not hasattr(self, 'graph_'):
            raise ModelError('stage 1 is not fitted (fit or load it first)')

    def reduce(self, vecs: np.ndarray) -> np.ndarray:
        """(n, dim) graph features of window vectors (n, D)."""
        return linear_map(self.reducer_, vecs)

    def classify(self, vecs: np.ndarray) -> Stage1Result:
        """Stage-1 decision of one run's non-neutral window vectors (T, D)."""
        vecs = np.atleast_2d(np.asarray(vecs, dtype=np.float64))
        res = self.graph_.classify_run(self.reduce(vecs))
        per_win = res.scores / len(vecs)
        conf = 0.0
        if res.label is not None:
            p = softmax(np.where(np.isfinite(per_win), per_win, -np.inf) / self.temperature_)
            conf = float(p[list(self.graph_.classes_).index(res.label)])
        return Stage1Result(UNKNOWN if res.label is None else res.label, res.label is not None,
                            float(res.margin), per_win, conf)
