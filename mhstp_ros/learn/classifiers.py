"""Classifiers on reduced MH-STP features: the thesis' mean-cosine rule and stronger ones.

* :class:`MeanCosineClassifier` is the offline classifier of thesis section 4.2: the
  cosine distance from a test vector to *every* training sample, averaged per class; the
  class with the smallest mean distance wins. Because ``mean_i cos(x, t_i) = x_hat .
  mean_i t_hat_i``, it only has to store one mean unit vector per class (exactly the same
  decision, K dot products per sample instead of n_train).
* :class:`CosineKNNClassifier`: k nearest training samples by cosine similarity.
* :class:`LocalMeanCosineClassifier`: the thesis' mean cosine, but over the ``k`` most
  similar training samples of each class (a local-mean rule between 1-NN and the thesis').
* :class:`LinearSVMClassifier`: a one-vs-rest linear SVM on L2-normalised features.
* :class:`KernelSVMClassifier`: an RBF-kernel SVM (linear SVM on an exact Nystroem map of
  the training rows), still plain arrays.

All are scikit-learn classifiers (``classes_`` from ``np.unique``, ``decision_function``,
``predict_proba``) and serialise to plain arrays: each lists its fitted attributes once in
``FITTED`` (:class:`~mhstp_ros.learn.fitted_state.FittedArrays` gives ``to_arrays`` /
``from_arrays``).

``predict_proba`` is a softmax of the class scores divided by a temperature fitted on the
training data by minimising the negative log-likelihood of the true labels; the training
scores used for that are *leave-one-out* (cosine rules) or 3-fold cross-validated (SVM), so
the temperature is not fitted on scores the classifier has memorised. It is meant as a
confidence for thresholds (e.g. "unknown"), not as an exact probability. Those held-out
training scores are kept as ``cv_scores_`` (not saved with the model) so a model that adds
two classifiers' scores can fit the temperature of the sum the same way
(:class:`mhstp_ros.offline.recognizer.OfflineRecognizer` with its trajectory view).
"""

from __future__ import annotations

import warnings

import numpy as np
from scipy.optimize import minimize_scalar
from scipy.special import log_softmax, softmax
from sklearn.base import BaseEstimator, ClassifierMixin
from sklearn.svm import LinearSVC
from sklearn.utils.multiclass import check_classification_targets
from sklearn.utils.validation import check_is_fitted, validate_data

from mhstp_ros.errors import ConfigError, ModelError
from mhstp_ros.learn.fitted_state import FittedArrays, check_shapes, dims

__all__ = ['MeanCosineClassifier', 'CosineKNNClassifier', 'LocalMeanCosineClassifier',
           'LinearSVMClassifier', 'KernelSVMClassifier',
           'CLASSIFIERS', 'make_classifier', 'classifier_from_arrays', 'fit_temperature',
           'scores_unchecked', 'proba_unchecked']


def _unit_rows(x: np.ndarray) -> np.ndarray:
    """Rows scaled to unit L2 norm; all-zero rows stay zero (cosine 0 to everything)."""
    norms = np.linalg.norm(x, axis=1, keepdims=True)
    return np.divide(x, norms, out=np.zeros_like(x), where=norms > 0)


def fit_temperature(scores: np.ndarray, y_index: np.ndarray) -> float:
    """Temperature ``T`` minimising the NLL of ``softmax(scores / T)`` for labels ``y_index``.

    ``scores`` is (n, K); returns ``T`` in [1e-4, 1e3]. With a single class or no spread
    in the scores the NLL is flat and 1.0 is returned.
    """
    scores = np.asarray(scores, dtype=np.float64)
    if scores.shape[1] < 2 or not np.ptp(scores) > 0:
        return 1.0
    rows = np.arange(scores.shape[0])

    def nll(log_t: float) -> float:
        return -float(np.mean(log_softmax(scores / np.exp(log_t), axis=1)[rows, y_index]))

    res = minimize_scalar(nll, bounds=(np.log(1e-4), np.log(1e3)), method='bounded')
    return float(np.exp(res.x))


class _ScoreClassifier(FittedArrays, ClassifierMixin, BaseEstimator):
    """Shared predict/decision/proba logic over a per-class score matrix ``_scores(X)``.

    Fitted state common to all: ``classes_`` (sorted labels, saved as text) and
    ``temperature_`` (the softmax temperature, one float > 0).
    """

    FITTED = ('classes_', 'temperature_')
    FITTED_DTYPES = {'classes_': np.str_, 'temperature_': float}

    def _validate_fit(self, X, y) -> tuple[np.ndarray, np.ndarray]:
        X, y = validate_data(self, X, y, dtype=np.float64)
        with warnings.catch_warnings():
            # many classes with few samples each (small inner folds, e.g. MSR Action3D's 20
            # actions) trip sklearn's "could be a regression target" heuristic
            warnings.filterwarnings('ignore', message='The number of unique classes',
                                    category=UserWarning)
            check_classification_targets(y)
        self.classes_, yi = np.unique(y, return_inverse=True)
        return X, yi

    def class_scores(self, X) -> np.ndarray:
        """(n_samples, n_classes) score per class; higher means more alike."""
        check_is_fitted(self, 'classes_')
        X = validate_data(self, X, reset=False, dtype=np.float64)
        return self._scores(X)

    def decision_function(self, X) -> np.ndarray:
        """Class scores, (n, K); for two classes the score difference (n,), sklearn-style."""
        s = self.class_scores(X)
        if self.classes_.size == 2:
            return s[:, 1] - s[:, 0]
        return s

    def predict(self, X) -> np.ndarray:
        """Most similar class per sample."""
        s = self.class_scores(X)
        return self.classes_[np.argmax(s, axis=1)]

    def predict_proba(self, X) -> np.ndarray:
        """Softmax of the class scores over the fitted temperature, (n, K)."""
        s = self.class_scores(X)
        return softmax(s / self.temperature_, axis=1)

    def _check_state(self) -> None:
        """Labels one per class, a usable temperature; subclasses set ``n_features_in_``."""
        if np.ndim(self.classes_) != 1 or not np.size(self.classes_):
            raise ModelError(f'{type(self).__name__} arrays: classes_ must be a non-empty '
                             f'list of labels, got shape {np.shape(self.classes_)}')
        if not (np.isfinite(self.temperature_) and self.temperature_ > 0):
            raise ModelError(f'{type(self).__name__} arrays: temperature_ must be a finite '
                             f'float > 0, got {self.temperature_!r}')


class MeanCosineClassifier(_ScoreClassifier):
    """Thesis 4.2: the class whose training samples have the smallest mean cosine distance.

    The score of class ``k`` is the mean cosine *similarity* to its training samples
    (``1 - mean cosine distance``), in [-1, 1].

    Attributes:
        classes_: sorted labels.
        class_directions_: (K, n_features) mean of the unit-normalised training samples of
            each class (the mean-cosine rule needs nothing else).
        class_counts_: (K,) training samples per class.
        temperature_: softmax temperature for :meth:`predict_proba`.
    """

    FITTED = (*_ScoreClassifier.FITTED, 'class_directions_', 'class_counts_')

    def fit(self, X, y) -> MeanCosineClassifier:
        """Store the per-class mean unit vectors of ``X`` (n, D), labels ``y``."""
        X, yi = self._validate_fit(X, y)
        k = self.classes_.size
        u = _unit_rows(X)
        sums = np.zeros((k, X.shape[1]))
        np.add.at(sums, yi, u)
        counts = np.bincount(yi, minlength=k).astype(np.float64)
        self.class_directions_ = sums / counts[:, None]
        self.class_counts_ = counts
        # Leave-one-out training scores: remove each sample from its own class mean.
        s = u @ sums.T
        own = s[np.arange(len(yi)), yi] - np.einsum('ij,ij->i', u, u)
        denom = counts[None, :].repeat(len(yi), axis=0)
        denom[np.arange(len(yi)), yi] -= 1.0
        s[np.arange(len(yi)), yi] = own
        with np.errstate(invalid='ignore', divide='ignore'):
            loo = np.where(denom > 0, s / np.maximum(denom, 1.0), 0.0)
        self.cv_scores_ = loo
        self.temperature_ = fit_temperature(loo, yi)
        return self

    def _scores(self, X: np.ndarray) -> np.ndarray:
        return _unit_rows(X) @ self.class_directions_.T

    def _check_state(self) -> None:
        """One direction and one count per class."""
        super()._check_state()
        k, d = self.classes_.size, dims(self.class_directions_, 2)[1]
        check_shapes(self, 'mean-cosine classifier',
                     {'class_directions_': (k, d), 'class_counts_': (k,)})
        self.n_features_in_ = d


class _TrainingSetClassifier(_ScoreClassifier):
    """A classifier whose fitted state is its unit-normalised training set.

    Subclasses set ``train_unit_`` (n, d) and ``train_index_`` (n,) class indices in ``fit``.
    """

    FITTED = (*_ScoreClassifier.FITTED, 'train_unit_', 'train_index_')
    FITTED_DTYPES = {**_ScoreClassifier.FITTED_DTYPES, 'train_index_': np.int64}

    def _check_state(self) -> None:
        """One class index per training row, each below the number of classes."""
        super()._check_state()
        n, d = dims(self.train_unit_, 2)
        check_shapes(self, 'training-set classifier',
                     {'train_unit_': (n, d), 'train_index_': (n,)})
        if n and not 0 <= self.train_index_.min() <= self.train_index_.max() \
                < self.classes_.size:
            raise ModelError(f'training-set classifier arrays: train_index_ must be class '
                             f'indices below {self.classes_.size}')
        self.n_features_in_ = d

    def fit(self, X, y):
        """Store the unit-normalised training samples; fit the temperature leave-one-out.

        Each training sample is scored against the others (its own similarity set to
        ``_SELF_SIMILARITY``) by the subclass's ``_leave_one_out_scores``.
        """
        X, yi = self._validate_fit(X, y)
        if isinstance(self.n_neighbors, bool) or int(self.n_neighbors) < 1:
            raise ConfigError(f'n_neighbors must be >= 1, got {self.n_neighbors!r}')
        self.train_unit_ = _unit_rows(X)
        self.train_index_ = yi.astype(np.int64)
        sims = self.train_unit_ @ self.train_unit_.T
        np.fill_diagonal(sims, self._SELF_SIMILARITY)
        self.cv_scores_ = self._leave_one_out_scores(sims) if len(yi) > 1 else None
        self.temperature_ = fit_temperature(self.cv_scores_, yi) if len(yi) > 1 else 1.0
        return self


class CosineKNNClassifier(_TrainingSetClassifier):
    """k nearest training samples by cosine similarity (majority, ties to the closest).

    The score of class ``k`` is the mean similarity of its members among the ``k`` nearest
    neighbours plus the vote count, so ``argmax`` is a majority vote broken by closeness;
    classes with no neighbour among them score their best similarity minus ``n_neighbors``.
    """

    def __init__(self, n_neighbors: int = 1):
        self.n_neighbors = n_neighbors

    #: Similarity of a training sample to itself in the leave-one-out scores: never a neighbour.
    _SELF_SIMILARITY = -np.inf

    def _leave_one_out_scores(self, sims: np.ndarray) -> np.ndarray:
        return self._vote(sims, leave_one_out=True)

    def _vote(self, sims: np.ndarray, *, leave_one_out: bool = False) -> np.ndarray:
        k_cls = self.classes_.size
        n, n_train = sims.shape
        # leave-one-out (temperature fit) has one candidate fewer than a real query
        available = max(n_train - 1, 1) if leave_one_out else n_train
        k = min(int(self.n_neighbors), available)
        idx = np.argpartition(-sims, k - 1, axis=1)[:, :k] if k < n_train else \
            np.tile(np.arange(n_train), (n, 1))
        near = np.take_along_axis(sims, idx, axis=1)
        near = np.where(np.isfinite(near), near, -1.0)
        cls = self.train_index_[idx]
        votes = np.zeros((n, k_cls))
        sim_sum = np.zeros((n, k_cls))
        rows = np.repeat(np.arange(n), idx.shape[1])
        np.add.at(votes, (rows, cls.ravel()), 1.0)
        np.add.at(sim_sum, (rows, cls.ravel()), near.ravel())
        # Best similarity per class over all training samples (for classes with no vote).
        best = np.full((n, k_cls), -1.0)
        finite = np.where(np.isfinite(sims), sims, -1.0)
        for c in range(k_cls):
            members = self.train_index_ == c
            if members.any():
                best[:, c] = finite[:, members].max(axis=1)
        with np.errstate(invalid='ignore', divide='ignore'):
            mean_sim = np.where(votes > 0, sim_sum / np.maximum(votes, 1.0), 0.0)
        return np.where(votes > 0, votes + mean_sim, best - k)

    def _scores(self, X: np.ndarray) -> np.ndarray:
        return self._vote(_unit_rows(X) @ self.train_unit_.T)


class LocalMeanCosineClassifier(_TrainingSetClassifier):
    """Mean cosine similarity to the ``n_neighbors`` most similar training samples per class.

    Between the thesis' rule (``n_neighbors`` = class size: mean over *all* samples of the
    class) and 1-NN (``n_neighbors=1``): a class whose samples form several clusters (the
    same action performed differently by different subjects) is judged by the cluster
    nearest to the query instead of by its average over clusters.
    """

    def __init__(self, n_neighbors: int = 3):
        self.n_neighbors = n_neighbors

    #: Similarity of a training sample to itself in the leave-one-out scores: left out.
    _SELF_SIMILARITY = np.nan

    def _leave_one_out_scores(self, sims: np.ndarray) -> np.ndarray:
        return self._local(sims)

    def _local(self, sims: np.ndarray) -> np.ndarray:
        out = np.zeros((sims.shape[0], self.classes_.size))
        for c in range(self.classes_.size):
            s = sims[:, self.train_index_ == c]
            s = np.where(np.isnan(s), -np.inf, s)
            k = min(int(self.n_neighbors), s.shape[1])
            top = -np.partition(-s, k - 1, axis=1)[:, :k] if k < s.shape[1] else s
            top = np.where(np.isfinite(top), top, np.nan)
            with np.errstate(invalid='ignore'):
                m = np.nanmean(top, axis=1) if top.shape[1] else np.zeros(len(s))
            out[:, c] = np.where(np.isfinite(m), m, -1.0)
        return out

    def _scores(self, X: np.ndarray) -> np.ndarray:
        return self._local(_unit_rows(X) @ self.train_unit_.T)


class LinearSVMClassifier(_ScoreClassifier):
    """One-vs-rest linear SVM (liblinear) on L2-normalised features.

    Normalising rows keeps the cosine geometry the reducers are built for. Scores are the
    SVM decision values.
    """

    FITTED = (*_ScoreClassifier.FITTED, 'coef_', 'intercept_')

    def __init__(self, C: float = 1.0, *, normalize: bool = True, max_iter: int = 5000):
        self.C = C
        self.normalize = normalize
        self.max_iter = max_iter

    def _prep(self, X: np.ndarray) -> np.ndarray:
        return _unit_rows(X) if self.normalize else X

    def _fit_svm(self, X: np.ndarray, yi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        k = self.classes_.size
        if k == 1:
            self.n_iter_ = 1
            return np.zeros((1, X.shape[1])), np.zeros(1)
        # a fixed seed for the dual solver's shuffles: the same fit in every run
        svm = LinearSVC(C=float(self.C), max_iter=int(self.max_iter), dual='auto',
                        random_state=0)
        with warnings.catch_warnings():
            # few samples per class (small folds) trip sklearn's "looks like regression"
            # heuristic on the integer class codes; they are class codes by construction
            warnings.filterwarnings('ignore', message='The number of unique classes',
                                    category=UserWarning)
            svm.fit(X, yi)
        self.n_iter_ = int(svm.n_iter_)
        coef, icpt = svm.coef_, svm.intercept_
        if k == 2:                           # liblinear returns one row for binary problems
            coef = np.vstack([-coef[0], coef[0]]) / 2.0
            icpt = np.array([-icpt[0], icpt[0]]) / 2.0
        return coef, icpt

    def fit(self, X, y, *, calibrate: bool = True) -> LinearSVMClassifier:
        """Train the SVM; fit the softmax temperature on 3-fold cross-validated scores.

        ``calibrate=False`` skips the three cross-validation fits (temperature 1, no
        ``cv_scores_``): the decisions are the same, only ``predict_proba`` is uncalibrated
        (what an accuracy evaluation needs).
        """
        X, yi = self._validate_fit(X, y)
        if not float(self.C) > 0:
            raise ConfigError(f'C must be > 0, got {self.C!r}')
        xp = self._prep(X)
        self.coef_, self.intercept_ = self._fit_svm(xp, yi)
        n_iter = self.n_iter_
        if not calibrate:
            self.cv_scores_, self.temperature_ = None, 1.0
            return self
        # Cross-validated scores for the temperature (folds by a fixed interleave).
        folds = np.arange(len(yi)) % 3
        cv = np.zeros((len(yi), self.classes_.size))
        ok = True
        for f in range(3):
            tr = folds != f
            if np.unique(yi[tr]).size != self.classes_.size or not (~tr).any():
                ok = False
                break
            coef, icpt = self._fit_svm(xp[tr], yi[tr])
            cv[~tr] = xp[~tr] @ coef.T + icpt
        self.cv_scores_ = cv if ok else None
        self.temperature_ = fit_temperature(cv, yi) if ok else 1.0
        self.n_iter_ = n_iter
        return self

    def _scores(self, X: np.ndarray) -> np.ndarray:
        return self._prep(X) @ self.coef_.T + self.intercept_

    def _check_state(self) -> None:
        """One weight row and one intercept per class."""
        super()._check_state()
        k, d = self.classes_.size, dims(self.coef_, 2)[1]
        check_shapes(self, 'linear SVM', {'coef_': (k, d), 'intercept_': (k,)})
        self.n_features_in_ = d


class KernelSVMClassifier(LinearSVMClassifier):
    """RBF-kernel SVM as a linear SVM on an exact Nystroem map of the training set.

    Rows are L2-normalised (so ``||x - y||^2 = 2 - 2 cos(x, y)``), mapped to
    ``phi(x) = k(x, L) K_LL^{-1/2}`` with ``k(x, y) = exp(-gamma ||x - y||^2)`` and the
    landmarks ``L`` = the training rows (a seeded random subset of ``max_landmarks`` if
    there are more), and a one-vs-rest linear SVM is trained on ``phi``: with every training
    row as a landmark, ``phi(x) . phi(y)`` is the kernel itself on the span of the training
    set, i.e. a kernel SVM, but the fitted state is plain arrays (landmarks, weights) that
    the model files can hold without pickle. The ``K_LL^{-1/2}`` matrix
    (``normalization_``, (m, m)) is derived from the landmarks, so it is computed again on
    load rather than stored.
    The softmax temperature's 3-fold scores share the landmarks with the held-out rows
    (slightly optimistic confidences; the decision is unaffected).
    """

    FITTED = (*LinearSVMClassifier.FITTED, 'landmarks_')

    def __init__(self, C: float = 10.0, *, gamma: float = 0.5, max_landmarks: int = 1000,
                 max_iter: int = 20000, random_state: int = 0):
        self.C = C
        self.gamma = gamma
        self.max_landmarks = max_landmarks
        self.max_iter = max_iter
        self.random_state = random_state

    def _kernel(self, X: np.ndarray) -> np.ndarray:
        u = _unit_rows(X)
        d2 = np.maximum(2.0 - 2.0 * (u @ self.landmarks_.T), 0.0)
        return np.exp(-float(self.gamma) * d2)

    def _prep(self, X: np.ndarray) -> np.ndarray:
        return self._kernel(X) @ self.normalization_

    def fit(self, X, y, *, calibrate: bool = True) -> KernelSVMClassifier:
        """Choose landmarks, build the map, then train as :class:`LinearSVMClassifier`."""
        X, _ = self._validate_fit(X, y)
        if not float(self.gamma) > 0:
            raise ConfigError(f'gamma must be > 0, got {self.gamma!r}')
        if int(self.max_landmarks) < 1:
            raise ConfigError(f'max_landmarks must be >= 1, got {self.max_landmarks!r}')
        rows = np.arange(len(X))
        if len(rows) > int(self.max_landmarks):
            rng = np.random.default_rng(self.random_state)
            rows = np.sort(rng.choice(len(X), int(self.max_landmarks), replace=False))
        self.landmarks_ = _unit_rows(X[rows])
        self._set_normalization()
        return super().fit(X, y, calibrate=calibrate)

    def _set_normalization(self) -> None:
        """``normalization_ = K_LL^{-1/2}`` of the landmarks (fit and load alike)."""
        w, v = np.linalg.eigh(self._kernel(self.landmarks_))
        self.normalization_ = (v / np.sqrt(np.maximum(w, 1e-12))) @ v.T

    def _check_state(self) -> None:
        """One weight per landmark; inputs are as wide as the landmarks; the map rebuilt."""
        super()._check_state()
        m, d = dims(self.landmarks_, 2)
        check_shapes(self, 'kernel SVM', {'landmarks_': (m, d),
                                          'coef_': (self.classes_.size, m)})
        if not float(self.gamma) > 0:
            raise ModelError(f'kernel SVM: gamma must be > 0, got {self.gamma!r}')
        self._set_normalization()
        self.n_features_in_ = d


def scores_unchecked(classifier: _ScoreClassifier, X: np.ndarray) -> np.ndarray:
    """``classifier.class_scores(X)`` without scikit-learn's per-call validation (hot paths).

    For the online stage 2, which scores one reduced row per decided run: the validation
    (dtype, finiteness, dataframe detection) costs more than the scores. The caller
    guarantees a fitted classifier and finite rows; only the shape is checked.
    """
    X = np.asarray(X, dtype=np.float64)
    if X.ndim != 2 or X.shape[1] != classifier.n_features_in_:
        raise ConfigError(f'{type(classifier).__name__} scores rows of '
                          f'{classifier.n_features_in_} features, got shape {X.shape}')
    return classifier._scores(X)


def proba_unchecked(classifier: _ScoreClassifier, X: np.ndarray) -> np.ndarray:
    """``classifier.predict_proba(X)`` through :func:`scores_unchecked`."""
    return softmax(scores_unchecked(classifier, X) / classifier.temperature_, axis=1)


#: Classifier names accepted on the command line and in model files.
CLASSIFIERS: dict[str, type[_ScoreClassifier]] = {
    'cosine': MeanCosineClassifier,
    'knn': CosineKNNClassifier,
    'local': LocalMeanCosineClassifier,
    'svm': LinearSVMClassifier,
    'rbf': KernelSVMClassifier,
}


def make_classifier(name: str, **params) -> _ScoreClassifier:
    """A fresh classifier by name (a key of :data:`CLASSIFIERS`)."""
    try:
        cls = CLASSIFIERS[name]
    except KeyError:
        raise ConfigError(
            f'unknown classifier {name!r}; choose one of {", ".join(CLASSIFIERS)}') from None
    return cls(**params)


def classifier_from_arrays(name: str, arrays: dict[str, np.ndarray],
                           params: dict | None = None) -> _ScoreClassifier:
    """Rebuild a fitted classifier by name from its ``to_arrays()`` and ``get_params()``."""
    try:
        cls = CLASSIFIERS[name]
    except KeyError:
        raise ModelError(f'model names unknown classifier {name!r}') from None
    return cls.from_arrays(arrays, params)
