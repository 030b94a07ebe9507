"""Calibrated confidence of a decided label: temperature scaling, or Platt on top of it.

A classifier's decision is ``argmax`` of its class scores ``s`` (log scores of the action
graph, summed SVM decision values of stage 2). The published confidence is meant to be a
probability that the decision is right, so it is fitted on decisions whose truth is known
and that the scores were not fitted on: held-out runs of inner folds of the training
subjects. Two maps are fitted (:func:`fit_confidence_map`):

* ``temperature``: ``softmax(s / T)`` of the decided label, ``T`` minimising the
  multi-class negative log-likelihood of the true labels (Guo et al. 2017);
* ``platt``: ``sigmoid(a * l + b)`` with ``l`` the log-odds of that temperature-scaled
  probability and ``a``, ``b`` fitted by the binary log-likelihood of "the decision is
  right" (Platt 1999); ``a = 1, b = 0`` is the temperature map, so Platt can also move the
  confidence of every decision down or up when the best class is often wrong whatever its
  margin.

Both fits use Platt's smoothed targets: with ``n`` runs the true class (or a right
decision) has target ``(n + 1) / (n + 2)`` and the rest ``1 / (n + 2)``, shared by the other
possible classes. Held-out runs that are all decided right (common: a few dozen runs of an
easy dataset) would otherwise drive ``T`` to 0 and every confidence to 1.0, the
over-confidence this is meant to remove.

Which one is used is chosen by the binary negative log-likelihood of "the decision is right"
on folds the map was not fitted on (each inner fold's runs scored by the map fitted on
the other folds; ties and fewer than :data:`MIN_RUNS` runs go to the simpler temperature
map). The ``identity`` map keeps a given temperature (a model without held-out runs).

Non-finite scores (an action the graph cannot produce) are ``-inf``: probability 0.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize, minimize_scalar
from scipy.special import expit, log_softmax, logsumexp

from mhstp_ros.errors import ModelError

__all__ = ['MAP_METHODS', 'MIN_RUNS', 'ConfidenceMap', 'binary_nll', 'fit_confidence_map',
           'fit_smoothed_temperature', 'smoothed_target', 'top_log_odds']

#: Methods a :class:`ConfidenceMap` may name.
MAP_METHODS: tuple[str, ...] = ('identity', 'temperature', 'platt')
#: Fewest held-out decisions a map is fitted on (fewer: the given temperature is kept).
MIN_RUNS = 10
#: Range of the fitted temperature.
TEMPERATURE_BOUNDS = (1e-4, 1e4)
#: Log-odds are clipped to this magnitude before the Platt map (a single possible class
#: has infinite log-odds).
MAX_LOG_ODDS = 30.0
#: Bounds of the Platt slope (>= 0: a larger margin never lowers the confidence) and offset.
PLATT_BOUNDS = ((0.0, 10.0), (-15.0, 15.0))
def top_log_odds(scores: np.ndarray, k: np.ndarray, temperature: float) -> np.ndarray:
    """Log-odds ``log p / (1 - p)`` of class ``k[i]`` under ``softmax(scores[i] / T)``.

    ``scores`` (n, K) with ``-inf`` for impossible classes; ``+inf`` when no other class is
    possible. Computed without forming ``p`` (which rounds to 1.0 for large margins).
    """
    s = np.asarray(scores, dtype=np.float64) / float(temperature)
    rows = np.arange(len(s))
    own = s[rows, k]
    others = s.copy()
    others[rows, k] = -np.inf
    with np.errstate(invalid='ignore'):
        rest = logsumexp(others, axis=1) if s.shape[1] > 1 else np.full(len(s), -np.inf)
    return own - rest


def binary_nll(p: np.ndarray, correct: np.ndarray) -> float:
    """Mean negative log-likelihood of outcomes ``correct`` under probabilities ``p``."""
    p = np.clip(np.asarray(p, dtype=np.float64), 1e-12, 1 - 1e-12)
    c = np.asarray(correct, dtype=bool)
    return float(-np.mean(np.where(c, np.log(p), np.log1p(-p))))


@dataclass(frozen=True)
class ConfidenceMap:
    """Class scores and the decided class -> a calibrated confidence (see the module).

    Attributes:
        method: one of :data:`MAP_METHODS`.
        temperature: softmax temperature (every method).
        slope, offset: the Platt map's ``a`` and ``b`` (``1, 0`` otherwise).
    """

    method: str = 'identity'
    temperature: float = 1.0
    slope: float = 1.0
    offset: float = 0.0

    def confidences(self, scores: np.ndarray, k: np.ndarray) -> np.ndarray:
        """(n,) confidence of class ``k[i]`` given class scores ``scores`` (n, K)."""
        scores = np.atleast_2d(np.asarray(scores, dtype=np.float64))
        k = np.asarray(k, dtype=np.intp).reshape(-1)
        if self.method != 'platt':
            p = np.exp(log_softmax(scores / self.temperature, axis=1))
            return p[np.arange(len(k)), k]
        odds = np.clip(top_log_odds(scores, k, self.temperature), -MAX_LOG_ODDS, MAX_LOG_ODDS)
        return expit(self.slope * odds + self.offset)

    def confidence(self, scores: np.ndarray, k: int) -> float:
        """Confidence of class ``k`` given one run's class scores ``scores`` (K,)."""
        return float(self.confidences(np.asarray(scores)[None], np.array([k]))[0])

    def to_dict(self) -> dict:
        """Plain JSON form (model metadata)."""
        return {'method': self.method, 'temperature': float(self.temperature),
                'slope': float(self.slope), 'offset': float(self.offset)}

    @classmethod
    def from_dict(cls, d: object, where: str = 'confidence map') -> ConfidenceMap:
        """Inverse of :meth:`to_dict`; a :class:`ModelError` names what is wrong."""
        if not isinstance(d, dict) or set(d) != {'method', 'temperature', 'slope', 'offset'}:
            raise ModelError(f'{where}: expected keys method, temperature, slope, offset, '
                             f'got {d!r}')
        if d['method'] not in MAP_METHODS:
            raise ModelError(f'{where}: method must be one of {MAP_METHODS}, '
                             f'got {d["method"]!r}')
        values = {}
        for name in ('temperature', 'slope', 'offset'):
            v = d[name]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ModelError(f'{where}: {name} must be a finite number, got {v!r}')
            values[name] = float(v)
        if not values['temperature'] > 0:
            raise ModelError(f'{where}: temperature must be > 0, got {values["temperature"]}')
        return cls(d['method'], **values)


def smoothed_target(n: int) -> float:
    """Platt's target of a positive outcome among ``n`` (``(n + 1) / (n + 2)``)."""
    return (n + 1.0) / (n + 2.0)


def fit_smoothed_temperature(scores: np.ndarray, y: np.ndarray) -> float:
    """Temperature of ``softmax(scores / T)`` minimising the smoothed multi-class NLL.

    ``scores`` (n, K) with ``-inf`` for impossible classes, ``y`` (n,) true class indices
    (``-1``: a class the scores do not cover; such rows, and rows whose true class is
    impossible, are left out). The true class's target is :func:`smoothed_target` of the
    rows used, the rest is shared by the other possible classes. Returns 1.0 with fewer
    than two usable rows or no spread in the scores.
    """
    scores = np.atleast_2d(np.asarray(scores, dtype=np.float64))
    y = np.asarray(y, dtype=np.intp)
    rows = np.flatnonzero(y >= 0)
    rows = rows[np.isfinite(scores[rows, y[rows]])]
    if len(rows) < 2:
        return 1.0
    s, yi = scores[rows], y[rows]
    possible = np.isfinite(s)
    spread = np.where(possible, s, np.nan)
    if not np.nanmax(np.nanmax(spread, axis=1) - np.nanmin(spread, axis=1)) > 0:
        return 1.0
    t = smoothed_target(len(rows))
    others = possible.sum(axis=1) - 1
    weights = np.where(possible, ((1.0 - t) / np.maximum(others, 1))[:, None], 0.0)
    weights[np.arange(len(yi)), yi] = np.where(others > 0, t, 1.0)
    filled = np.where(possible, s, 0.0)

    def nll(log_t: float) -> float:
        z = np.where(possible, filled / np.exp(log_t), -np.inf)
        ls = np.where(possible, log_softmax(z, axis=1), 0.0)
        return -float(np.mean(np.sum(weights * ls, axis=1)))

    lo, hi = np.log(TEMPERATURE_BOUNDS)
    return float(np.exp(minimize_scalar(nll, bounds=(lo, hi), method='bounded').x))


def _fit_platt(odds: np.ndarray, correct: np.ndarray) -> tuple[float, float]:
    """``(a, b)`` maximising the likelihood of ``correct`` under ``sigmoid(a * odds + b)``."""
    x = np.clip(odds, -MAX_LOG_ODDS, MAX_LOG_ODDS)
    n_right = int(np.sum(correct))
    c = np.where(correct, smoothed_target(n_right), 1.0 / (len(correct) - n_right + 2.0))

    def nll(ab: np.ndarray) -> tuple[float, np.ndarray]:
        z = ab[0] * x + ab[1]
        # log(1 + e^z) - c z, and its gradient
        loss = np.logaddexp(0.0, z) - c * z
        r = expit(z) - c
        return float(np.mean(loss)), np.array([np.mean(r * x), np.mean(r)])

    res = minimize(nll, np.array([1.0, 0.0]), jac=True, method='L-BFGS-B',
                   bounds=PLATT_BOUNDS)
    return float(res.x[0]), float(res.x[1])


def _fit(scores: np.ndarray, y: np.ndarray, method: str) -> ConfidenceMap:
    t = fit_smoothed_temperature(scores, y)
    if method == 'temperature':
        return ConfidenceMap('temperature', t)
    k = np.argmax(scores, axis=1)
    a, b = _fit_platt(top_log_odds(scores, k, t), k == y)
    return ConfidenceMap('platt', t, a, b)


def fit_confidence_map(scores: np.ndarray, y: np.ndarray, folds: Sequence[int] | np.ndarray,
                       *, fallback: float = 1.0) -> tuple[ConfidenceMap, dict]:
    """Fit the confidence map of decisions ``argmax(scores)`` with true classes ``y``.

    Args:
        scores: (n, K) held-out class scores (``-inf``: impossible class).
        y: (n,) true class index, ``-1`` for a class the scores do not cover (the decision
            is wrong).
        folds: (n,) the inner fold of each run (the choice of method is scored across them).
        fallback: temperature of the ``identity`` map returned with fewer than
            :data:`MIN_RUNS` runs.

    Returns:
        ``(map, report)``: the report has the runs, their accuracy, the cross-fold binary
        NLL of each method and of the fallback, and the method chosen.
    """
    scores = np.atleast_2d(np.asarray(scores, dtype=np.float64))
    y = np.asarray(y, dtype=np.intp)
    folds = np.asarray(folds)
    n = len(y)
    if n < MIN_RUNS:
        return ConfidenceMap('identity', float(fallback)), {
            'runs': int(n), 'chosen': 'identity',
            'note': f'fewer than {MIN_RUNS} held-out runs: the training-fit temperature kept'}
    k = np.argmax(scores, axis=1)
    correct = k == y
    held = {m: np.full(n, np.nan) for m in ('temperature', 'platt')}
    for f in np.unique(folds):
        test = folds == f
        if test.all():
            continue
        for m in held:
            held[m][test] = _fit(scores[~test], y[~test], m).confidences(scores[test], k[test])
    ok = np.isfinite(held['temperature'])
    nll = {m: binary_nll(p[ok], correct[ok]) for m, p in held.items()} if ok.any() else {}
    chosen = 'platt' if nll and nll['platt'] < nll['temperature'] - 1e-9 else 'temperature'
    fitted = _fit(scores, y, chosen)
    nll['identity'] = binary_nll(ConfidenceMap('identity', float(fallback)).confidences(
        scores, k), correct)
    return fitted, {'runs': int(n), 'accuracy': round(float(np.mean(correct)), 4),
                    'held_out_nll': {m: round(v, 4) for m, v in nll.items()},
                    'chosen': chosen, **fitted.to_dict()}
