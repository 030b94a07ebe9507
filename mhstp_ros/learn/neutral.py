"""Neutral-pose classifier and the three ways of labelling its training windows.

Thesis 4.3.1 / 6.2: an action starts from and ends at a neutral pose (standing, sitting);
every short MH-STP window is classified neutral / non-neutral by an RBF support vector
machine on PCA-reduced short MH-STPs (20 dimensions, Figure 47). ``C`` and ``gamma`` are
chosen by a grid search with cross-validation on the training windows only.

Training labels (one bool per window, ``True`` = neutral), selectable:

* :func:`auto_labels` (thesis 6.2.1): the first and last ``n_edge`` windows of every sample
  and all windows of designated neutral classes are neutral, the rest non-neutral (a
  sample cut from an annotated stream: also its windows outside the interval);
* :func:`motion_labels` (beyond the thesis, which found motion cues too noisy): a window is
  neutral when its joint speed is low, see the function for the exact rule;
* :func:`ground_truth_labels`: windows whose midpoint lies outside every annotated action
  interval (skeleton-csv ``start_s``/``end_s``) are neutral.

:func:`neutral_profile` gives the thesis' time-normalised neutral fraction (Figures 45-48).
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence

import numpy as np
from sklearn.base import BaseEstimator, ClassifierMixin
from sklearn.model_selection import GridSearchCV, StratifiedKFold
from sklearn.svm import SVC
from sklearn.utils.validation import check_array, check_is_fitted, check_X_y

from mhstp_ros.errors import ConfigError, ModelError
from mhstp_ros.learn.fitted_state import FittedArrays, check_shapes, dims
from mhstp_ros.learn.reduction import varying_columns

LABEL_METHODS: tuple[str, ...] = ('auto', 'motion', 'ground-truth')


# ---------------------------------------------------------------------------- labelling
def auto_labels(n_windows: Sequence[int], labels: Sequence[str], *, n_edge: int = 3,
                neutral_classes: Sequence[str] = (),
                outside: Sequence[np.ndarray | None] | None = None) -> np.ndarray:
    """Thesis automatic labels: first/last ``n_edge`` windows of each sample are neutral.

    Args:
        n_windows: windows per sample.
        labels: action label per sample.
        n_edge: windows at each end of a sample labelled neutral.
        neutral_classes: classes whose every window is neutral (e.g. stand still).
        outside: per sample, ``None`` or a (n_windows,) bool mask of windows known to lie
            outside the action, which are neutral too. A sample cut from a continuous
            stream (skeleton-csv ``start_s``/``end_s``) is trained with up to 1 s of the
            stream around its interval; the contract says that time is neutral, and with
            the edge rule alone most of it would be trained as action.

    Returns:
        (sum(n_windows),) bool, concatenated in sample order.
    """
    if n_edge < 0:
        raise ConfigError(f'n_edge must be >= 0, got {n_edge}')
    neutral_set = set(neutral_classes)
    if outside is None:
        outside = [None] * len(n_windows)
    out = []
    for n, lab, known in zip(n_windows, labels, outside, strict=True):
        idx = np.arange(int(n))
        m = (idx < n_edge) | (idx >= n - n_edge) | (lab in neutral_set)
        if known is not None:
            known = np.asarray(known, dtype=bool)
            if known.shape != m.shape:
                raise ConfigError(f'outside mask has {known.size} windows, sample has {n}')
            m |= known
        out.append(m)
    return np.concatenate(out) if out else np.zeros(0, dtype=bool)


def window_speeds(times: np.ndarray, positions: np.ndarray,
                  bounds: np.ndarray) -> np.ndarray:
    """Mean over a window's frame steps of the 90th-percentile joint speed (m/s).

    The 90th percentile over the joints follows the two fastest joints, so a one-arm
    gesture counts while a single noisy joint does not (a median would stay at the jitter
    level of the 16 still joints).

    Args:
        times: (F,) seconds.
        positions: (F, 20, 3) metres (NaN = missing joint).
        bounds: (n_windows, 2) frame index ``[start, stop)`` of every window.

    Returns:
        (n_windows,) speeds; 0 for a window without two valid frames.
    """
    pos = np.asarray(positions, dtype=np.float64)
    if len(pos) < 2:
        return np.zeros(len(bounds))
    dt = np.maximum(np.diff(np.asarray(times, dtype=np.float64)), 1e-6)
    step = np.linalg.norm(np.diff(pos, axis=0), axis=2) / dt[:, None]   # (F-1, 20)
    step = np.where(np.isfinite(step), step, np.nan)
    with np.errstate(invalid='ignore'), warnings.catch_warnings():
        warnings.simplefilter('ignore', RuntimeWarning)
        per_frame = np.nanpercentile(step, 90, axis=1)                   # (F-1,)
    per_frame = np.where(np.isfinite(per_frame), per_frame, 0.0)
    csum = np.concatenate([[0.0], np.cumsum(per_frame)])
    start = np.clip(bounds[:, 0], 0, len(per_frame))
    stop = np.clip(bounds[:, 1] - 1, 0, len(per_frame))                  # steps inside
    n = np.maximum(stop - start, 1)
    return np.where(stop > start, (csum[stop] - csum[start]) / n, 0.0)


def motion_labels(speeds: Sequence[np.ndarray], labels: Sequence[str], *,
                  fraction: float = 0.25, floor_mps: float = 0.05,
                  neutral_classes: Sequence[str] = ()) -> np.ndarray:
    """Motion-based labels (documented rule, not in the thesis).

    Per sample with window speeds ``v`` (:func:`window_speeds`, 90th percentile over the
    joints): threshold
    ``tau = max(floor_mps, min(v) + fraction * (p90(v) - min(v)))``. The *leading* and
    *trailing* runs of windows with ``v < tau`` are neutral; everything between the first and
    the last fast window is non-neutral (an action is one contiguous movement, pauses inside
    it stay part of it). A sample that never exceeds ``tau`` is entirely neutral; samples of
    ``neutral_classes`` are entirely neutral.

    Returns:
        (sum of windows,) bool, concatenated in sample order.
    """
    neutral_set = set(neutral_classes)
    out = []
    for v, lab in zip(speeds, labels, strict=True):
        v = np.asarray(v, dtype=np.float64)
        if lab in neutral_set or v.size == 0:
            out.append(np.ones(v.size, dtype=bool))
            continue
        lo, hi = float(v.min()), float(np.percentile(v, 90))
        tau = max(floor_mps, lo + fraction * (hi - lo))
        fast = np.flatnonzero(v >= tau)
        m = np.ones(v.size, dtype=bool)
        if fast.size:
            m[fast[0]:fast[-1] + 1] = False
        out.append(m)
    return np.concatenate(out) if out else np.zeros(0, dtype=bool)


def ground_truth_labels(t_start: np.ndarray, t_end: np.ndarray,
                        intervals: Sequence[tuple[float, float]]) -> np.ndarray:
    """Neutral where a window's midpoint lies outside every ``(start_s, end_s)`` interval."""
    mid = 0.5 * (np.asarray(t_start, dtype=np.float64) + np.asarray(t_end, dtype=np.float64))
    inside = np.zeros(mid.shape, dtype=bool)
    for a, b in intervals:
        inside |= (mid >= a) & (mid <= b)
    return ~inside


def neutral_profile(neutral: Sequence[np.ndarray], n_bins: int = 10) -> np.ndarray:
    """Thesis Figures 45-48: fraction neutral at ``n_bins`` linearly time-normalised points.

    Every sample's (n_windows,) bool sequence is resampled by nearest index to ``n_bins``
    points (start ... stop) and the fractions are averaged over samples. Returns (n_bins,).
    """
    rows = []
    for m in neutral:
        m = np.asarray(m, dtype=bool)
        if m.size == 0:
            continue
        idx = np.rint(np.linspace(0, m.size - 1, n_bins)).astype(int)
        rows.append(m[idx])
    if not rows:
        return np.full(n_bins, np.nan)
    return np.mean(np.stack(rows), axis=0)


# ---------------------------------------------------------------------------- classifier
def fast_pca(X: np.ndarray, n_components: int) -> tuple[np.ndarray, np.ndarray]:
    """Mean (D,) and top principal directions (d, D) of ``X`` (n, D).

    Uses the eigenvectors of the smaller Gram/covariance matrix (``min(n, D)`` squared)
    instead of a full SVD: for thousands of 1000-D windows this is about 10x faster and the
    leading directions are the same up to sign (made deterministic: largest loading > 0).
    Only the columns that vary over the rows enter the decomposition (a short MH-STP
    window touches a third of its cells at most): a constant column is zero once centred
    and has a zero loading in every direction. When fewer columns vary than ``d``, the
    directions past them are zero rows.
    """
    X = np.asarray(X)
    n, width = X.shape
    d = int(min(n_components, n, width))
    support = varying_columns(X)
    mean = X.mean(axis=0, dtype=np.float64)
    xc = np.asarray(X[:, support], dtype=np.float64) - mean[support]
    k = int(min(d, support.size))
    if xc.shape[0] >= xc.shape[1]:
        w, v = np.linalg.eigh(xc.T @ xc)
        comps = v[:, ::-1][:, :k].T
    else:
        w, u = np.linalg.eigh(xc @ xc.T)
        u = u[:, ::-1][:, :k]
        sv = np.sqrt(np.maximum(w[::-1][:k], 0.0))
        comps = (xc.T @ u / np.where(sv > 0, sv, 1.0)).T
    out = np.zeros((d, width))
    if k:
        signs = np.sign(comps[np.arange(k), np.argmax(np.abs(comps), axis=1)])
        signs[signs == 0] = 1.0
        out[:k, support] = comps * signs[:, None]
    return mean, out


class NeutralPoseClassifier(FittedArrays, ClassifierMixin, BaseEstimator):
    """PCA + RBF SVC deciding neutral (``True``) vs non-neutral short MH-STP windows.

    Args:
        n_components: PCA dimension before the SVM (thesis: 20).
        C_grid: candidate box constraints for the grid search.
        gamma_grid: candidate RBF ``gamma`` as multiples of sklearn's ``'scale'`` value
            ``1 / (n_components * var)`` of the reduced training data.
        cv: cross-validation folds of the grid search.
        max_samples: the grid search (and final fit) uses at most this many windows,
            stratified random subsample (an SVC fit is quadratic in the sample count).
        random_state: seed of the subsample and folds.

    Attributes:
        mean_, components_: the PCA, (D,) and (n_components, D).
        support_vectors_, dual_coef_, intercept_: the RBF SVM on the reduced windows,
            (n_sv, n_components), (n_sv,) and one float; positive decision = neutral.
        C_, gamma_: the chosen box constraint and RBF ``gamma`` (``best_params_`` gives both
            as a dict); ``cv_accuracy_`` their cross-validated accuracy in [0, 1].
    """

    FITTED = ('mean_', 'components_', 'support_vectors_', 'dual_coef_', 'intercept_',
              'gamma_', 'C_', 'cv_accuracy_')
    FITTED_DTYPES = {'intercept_': float, 'gamma_': float, 'C_': float, 'cv_accuracy_': float}

    def __init__(self, n_components: int = 20, *, C_grid: Sequence[float] = (1.0, 10.0, 100.0),
                 gamma_grid: Sequence[float] = (0.3, 1.0, 3.0), cv: int = 3,
                 max_samples: int = 3000, random_state: int | None = 0):
        self.n_components = n_components
        self.C_grid = C_grid
        self.gamma_grid = gamma_grid
        self.cv = cv
        self.max_samples = max_samples
        self.random_state = random_state

    def fit(self, X: np.ndarray, y: np.ndarray) -> NeutralPoseClassifier:
        """Fit on flattened short MH-STPs ``X`` (n, D) and bool neutral labels ``y`` (n,)."""
        X, y = check_X_y(X, np.asarray(y).astype(bool), dtype=np.float64)
        self.classes_ = np.array([False, True])
        if y.all() or not y.any():
            raise ConfigError('neutral classifier needs both neutral and non-neutral windows; '
                              f'got {int(y.sum())} neutral of {y.size}')
        rng = np.random.default_rng(self.random_state)
        if X.shape[0] > self.max_samples:
            keep = _stratified_subsample(y, self.max_samples, rng)
            X, y = X[keep], y[keep]
        self.mean_, self.components_ = fast_pca(X, int(self.n_components))
        z = self._reduce(X)
        scale = 1.0 / (z.shape[1] * max(float(z.var()), 1e-12))
        grid = {'C': [float(c) for c in self.C_grid],
                'gamma': [float(g) * scale for g in self.gamma_grid]}
        n_folds = int(max(2, min(self.cv, np.bincount(y.astype(int)).min())))
        search = GridSearchCV(SVC(kernel='rbf'), grid, cv=StratifiedKFold(
            n_folds, shuffle=True, random_state=self.random_state), n_jobs=1)
        search.fit(z, y.astype(int))
        svc = search.best_estimator_
        self.C_ = float(search.best_params_['C'])
        self.gamma_ = float(search.best_params_['gamma'])
        self.cv_accuracy_ = float(search.best_score_)
        self.support_vectors_ = svc.support_vectors_
        self.dual_coef_ = svc.dual_coef_[0].copy()
        self.intercept_ = float(svc.intercept_[0])
        self.n_features_in_ = X.shape[1]
        return self

    @property
    def best_params_(self) -> dict[str, float]:
        """The chosen ``{'C': ..., 'gamma': ...}`` of the grid search."""
        return {'C': self.C_, 'gamma': self.gamma_}

    def _reduce(self, X: np.ndarray) -> np.ndarray:
        return (X - self.mean_) @ self.components_.T

    def decision_function(self, X: np.ndarray) -> np.ndarray:
        """(n,) signed SVM margin, positive = neutral (same value as sklearn's SVC).

        Runs for every window of every body, so a well-formed float array skips sklearn's
        (comparatively slow) validation; anything else goes through ``check_array``.
        """
        if not hasattr(self, 'support_vectors_'):
            check_is_fitted(self, 'support_vectors_')        # raises NotFittedError
        if not (isinstance(X, np.ndarray) and X.ndim == 2 and X.dtype == np.float64
                and np.isfinite(X).all()):
            X = check_array(X, dtype=np.float64)
        return self.decision_reduced(self._reduce(X))

    def decision_reduced(self, z: np.ndarray) -> np.ndarray:
        """Decision values of already PCA-reduced windows ``z`` (n, n_components)."""
        sv = self.support_vectors_
        d2 = ((z * z).sum(axis=1)[:, None] + (sv * sv).sum(axis=1)[None, :]
              - 2.0 * z @ sv.T)
        return np.exp(-self.gamma_ * np.maximum(d2, 0.0)) @ self.dual_coef_ + self.intercept_

    def predict(self, X: np.ndarray) -> np.ndarray:
        """(n,) bool, ``True`` = neutral pose."""
        return self.decision_function(X) > 0

    def _check_state(self) -> None:
        """PCA, support vectors and weights of matching sizes; the fixed class list."""
        d, n_in = dims(self.components_, 2)
        n_sv = dims(self.support_vectors_, 2)[0]
        check_shapes(self, 'neutral classifier', {
            'mean_': (n_in,), 'components_': (d, n_in), 'support_vectors_': (n_sv, d),
            'dual_coef_': (n_sv,)})
        if not self.gamma_ > 0:
            raise ModelError(f'neutral classifier arrays: gamma_ must be > 0, got {self.gamma_}')
        self.classes_ = np.array([False, True])
        self.n_features_in_ = n_in


def _stratified_subsample(y: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """Indices of a class-proportional random subsample of size about ``n``."""
    keep = []
    for value in (False, True):
        idx = np.flatnonzero(y == value)
        k = max(1, int(round(n * idx.size / y.size)))
        keep.append(rng.choice(idx, size=min(k, idx.size), replace=False))
    return np.sort(np.concatenate(keep))
