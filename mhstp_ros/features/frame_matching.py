"""Frame-matching view: every pose of an action matched to the nearest pose of each class.

The MH-STP, trajectory and kinematics views each turn a whole action into one vector and
compare vectors. With few training examples per class (thesis Test 1 on MSR Action3D:
about nine) a test action whose timing or style differs from all of them is far from every
vector, although most of its *poses* occur in some training action of its class. This
view compares poses instead, after EigenJoints (Yang & Tian, 2012/2014: per-frame posture,
motion and offset descriptors, PCA, naive-Bayes nearest neighbour):

* a sequence, normalised as the MH-STP (location, yaw, size, gap bridging;
  :func:`mhstp_ros.features.trajectory.normalized_sequences`), is resampled to :data:`STEPS`
  instants from its first to its last frame (:func:`frame_vector`; a fixed count keeps the
  feature row fixed-width and makes the motion lag a fraction of the action rather than a
  number of sensor frames);
* each instant ``t`` gets a descriptor of three blocks: the joints about their mean
  (posture), ``p(t) - p(t - lag)`` (motion over :data:`LAG` instants, clamped at the
  start) and ``p(t) - p(start)`` (offset from the mean of the first three instants), each
  block divided by its RMS over the training instants so the three weigh alike, then a
  PCA fitted on the training instants (:data:`N_COMPONENTS` dimensions);
* :class:`FrameNBNNClassifier` scores a class by the mean over the test instants of the
  squared distance to the *nearest* training instant of that class (naive-Bayes nearest
  neighbour, Boiman et al. 2008: no quantisation, no training-set vector per action), and
  turns the distances into scores that sum with the other views': per sample, minus the
  distances standardised over the classes (mean 0, standard deviation 1).

Not in the thesis. How the descriptor and the fusion weight were chosen, and on which
data: docs/offline.md.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from sklearn.utils.validation import check_is_fitted, validate_data

from mhstp_ros.core.normalization import Normalization
from mhstp_ros.core.skeleton import N_JOINTS
from mhstp_ros.errors import ConfigError, ModelError
from mhstp_ros.features.trajectory import normalized_sequences, resample, view_rows
from mhstp_ros.learn.classifiers import _ScoreClassifier, fit_temperature
from mhstp_ros.learn.fitted_state import check_shapes, dims

__all__ = ['STEPS', 'LAG', 'N_COMPONENTS', 'n_frame_features', 'frame_vector',
           'frame_features', 'frame_descriptors', 'FrameNBNNClassifier']

#: Instants each sequence is resampled to.
STEPS = 48
#: Motion lag of the descriptor, in instants (48 instants: about 1/16 of the action).
LAG = 3
#: PCA dimensions of the per-instant descriptor.
N_COMPONENTS = 64
#: Test instants per distance block (bounds the (rows, bank) distance matrix in memory).
_CHUNK = 1024


def n_frame_features(steps: int = STEPS) -> int:
    """Length of one frame-view feature row for ``steps`` instants."""
    return int(steps) * N_JOINTS * 3


def frame_vector(normalized: np.ndarray, steps: int = STEPS) -> np.ndarray:
    """(steps * 20 * 3,) joints of a normalised, gap-free (F, 20, 3) sequence.

    Taken at ``steps`` instants evenly spaced from its first to its last frame.
    """
    return resample(normalized, int(steps)).ravel()


def frame_features(list_of_positions: Sequence[np.ndarray], steps: int = STEPS, *,
                   normalization: Normalization | None = None,
                   bone_lengths: np.ndarray | None = None) -> np.ndarray:
    """(n, :func:`n_frame_features`) float32 rows of :func:`frame_vector` per sequence.

    Args:
        list_of_positions: (F, 20, 3) joint positions per sequence, internal frame, metres,
            ``NaN`` = missing.
        steps: resampling instants (>= 2).
        normalization: the normalisation to apply (default: the MH-STP default).
        bone_lengths: reference lengths for ``size='learned'`` (as for the MH-STP).
    """
    if int(steps) < 2:
        raise ConfigError(f'frame steps must be >= 2, got {steps}')
    norms = list(normalized_sequences(list_of_positions, normalization, bone_lengths))
    return view_rows(norms, lambda n: frame_vector(n, steps), n_frame_features(steps))


def frame_descriptors(rows: np.ndarray, steps: int, lag: int = LAG) -> np.ndarray:
    """(n, steps, 3, 60) unscaled posture / motion / offset blocks of frame-view rows.

    ``rows`` is (n, steps * 60) (:func:`frame_features`). Block 0: joints minus their mean
    at that instant; block 1: ``p(t) - p(max(t - lag, 0))``; block 2: ``p(t)`` minus the
    mean of the first ``min(3, steps)`` instants.
    """
    x = np.asarray(rows, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] != n_frame_features(steps):
        raise ConfigError(f'frame rows must have shape (n, {n_frame_features(steps)}), '
                          f'got {x.shape}')
    p = x.reshape(len(x), int(steps), N_JOINTS, 3)
    posture = p - p.mean(axis=2, keepdims=True)
    back = np.maximum(np.arange(int(steps)) - int(lag), 0)
    motion = p - p[:, back]
    offset = p - p[:, :min(3, int(steps))].mean(axis=1, keepdims=True)
    flat = (len(x), int(steps), 1, N_JOINTS * 3)
    return np.concatenate([posture.reshape(flat), motion.reshape(flat),
                           offset.reshape(flat)], axis=2)


class FrameNBNNClassifier(_ScoreClassifier):
    """Naive-Bayes nearest neighbour over per-instant pose descriptors (module docstring).

    ``X`` rows are frame-view rows (:func:`frame_features`), ``steps`` instants each.
    ``fit(X, y, groups=None)``: ``groups`` marks rows that come from one recording (a
    sample and its augmented copies); the held-out training scores ``cv_scores_`` (for the
    softmax temperature) leave out every instant of the row's group, so a sample is never
    matched to its own copies.

    Args:
        steps: instants per row.
        lag: motion lag of the descriptor, in instants.
        n_components: PCA dimensions (at most the descriptor length, 180, and the number of
            training instants).

    Attributes:
        classes_: class labels.
        block_scale_: (3,) RMS of the posture, motion and offset blocks over the training
            instants.
        mean_, components_: PCA of the scaled descriptors, (180,) and (180, k).
        bank_: (n_train * steps, k) float32 projected training instants, sorted by class.
        bank_class_: (n_train * steps,) class index of each bank row.
        temperature_: softmax temperature for ``predict_proba``.
        cv_scores_: held-out training scores (not saved with the model).
    """

    FITTED = (*_ScoreClassifier.FITTED, 'block_scale_', 'mean_', 'components_', 'bank_',
              'bank_class_')
    FITTED_DTYPES = {**_ScoreClassifier.FITTED_DTYPES, 'bank_': np.float32,
                     'bank_class_': np.intp}

    def __init__(self, steps: int = STEPS, *, lag: int = LAG,
                 n_components: int = N_COMPONENTS):
        self.steps = steps
        self.lag = lag
        self.n_components = n_components

    def _check_params(self) -> None:
        if int(self.steps) < 2:
            raise ConfigError(f'steps must be >= 2, got {self.steps!r}')
        if not 0 < int(self.lag) < int(self.steps):
            raise ConfigError(f'lag must be in [1, steps), got {self.lag!r}')
        if int(self.n_components) < 1:
            raise ConfigError(f'n_components must be >= 1, got {self.n_components!r}')

    def _project(self, X: np.ndarray) -> np.ndarray:
        """(n, steps, k) float32 projected descriptors of rows ``X``."""
        d = frame_descriptors(X, int(self.steps), int(self.lag)) / self.block_scale_[:, None]
        d = d.reshape(len(X), int(self.steps), -1)
        return ((d - self.mean_) @ self.components_).astype(np.float32)

    def fit(self, X, y, groups=None, *, calibrate: bool = True) -> FrameNBNNClassifier:
        """Learn block scales, PCA and the bank of training instants.

        ``calibrate=False`` skips the held-out training scores (temperature 1, no
        ``cv_scores_``): the decisions are the same, only ``predict_proba`` is uncalibrated.
        """
        self._check_params()
        X, yi = self._validate_fit(X, y)
        groups = np.arange(len(yi)) if groups is None else np.asarray(groups)
        if groups.shape != (len(yi),):
            raise ConfigError(f'groups must have one entry per row ({len(yi)}), '
                              f'got shape {groups.shape}')
        d = frame_descriptors(X, int(self.steps), int(self.lag))
        rms = np.sqrt(np.mean(d ** 2, axis=(0, 1, 3)))
        self.block_scale_ = np.where(rms > 0, rms, 1.0)
        flat = (d / self.block_scale_[:, None]).reshape(-1, d.shape[2] * d.shape[3])
        self.mean_ = flat.mean(axis=0)
        k = min(int(self.n_components), *flat.shape)
        _, _, vt = np.linalg.svd(flat - self.mean_, full_matrices=False)
        self.components_ = vt[:k].T.copy()
        # the training instants projected as _project would, from the descriptors above
        z = ((flat - self.mean_) @ self.components_).astype(np.float32).reshape(
            len(X), int(self.steps), k)
        order = np.argsort(yi, kind='stable')
        self.bank_ = z[order].reshape(-1, k)
        self.bank_class_ = np.repeat(yi[order], int(self.steps)).astype(np.intp)
        if not calibrate:
            self.cv_scores_, self.temperature_ = None, 1.0
            return self
        bank_group = np.repeat(groups[order], int(self.steps))
        cv = self._distances(z, exclude=(groups, bank_group))
        self.cv_scores_ = _standardized(cv)
        self.temperature_ = fit_temperature(self.cv_scores_, yi)
        return self

    def _distances(self, z: np.ndarray, exclude=None) -> np.ndarray:
        """(n, K) mean over a row's instants of the squared distance to each class's nearest.

        ``exclude = (row groups, bank groups)`` leaves out the bank instants of the row's
        own group (``inf`` where a class has no other instant).
        """
        n, steps, k = z.shape
        q = z.reshape(-1, k)
        starts = np.searchsorted(self.bank_class_, np.arange(self.classes_.size))
        present = np.bincount(self.bank_class_, minlength=self.classes_.size) > 0
        bank_sq = np.einsum('ij,ij->i', self.bank_, self.bank_)
        out = np.full((len(q), self.classes_.size), np.inf, dtype=np.float64)
        row_group = None if exclude is None else np.repeat(exclude[0], steps)
        for a in range(0, len(q), _CHUNK):
            b = min(a + _CHUNK, len(q))
            d2 = (np.einsum('ij,ij->i', q[a:b], q[a:b])[:, None] + bank_sq[None, :]
                  - 2.0 * (q[a:b] @ self.bank_.T))
            if exclude is not None:
                d2[row_group[a:b, None] == exclude[1][None, :]] = np.inf
            mins = np.minimum.reduceat(d2, starts[present], axis=1)
            out[a:b, present] = np.maximum(mins, 0.0)
        return out.reshape(n, steps, -1).mean(axis=1)

    def _scores(self, X: np.ndarray) -> np.ndarray:
        return _standardized(self._distances(self._project(X)))

    def class_scores(self, X) -> np.ndarray:
        """(n_samples, n_classes) minus the standardised mean nearest-instant distances."""
        check_is_fitted(self, 'bank_')
        X = validate_data(self, X, reset=False, dtype=np.float64)
        return self._scores(X)

    def _check_state(self) -> None:
        """Parameters in range; arrays of one descriptor width, PCA size and bank length."""
        super()._check_state()
        self._check_params()
        width = 3 * N_JOINTS * 3
        k = dims(self.components_, 2)[1]
        check_shapes(self, 'frame-matching', {
            'block_scale_': (3,), 'mean_': (width,), 'components_': (width, k),
            'bank_': (dims(self.bank_, 2)[0], k), 'bank_class_': (dims(self.bank_, 2)[0],)})
        if len(self.bank_class_) and (np.any(np.diff(self.bank_class_) < 0)
                                      or self.bank_class_.min() < 0
                                      or self.bank_class_.max() >= self.classes_.size):
            raise ModelError('frame-matching arrays: bank_class_ must be sorted class indices '
                             f'below {self.classes_.size}')
        self.n_features_in_ = n_frame_features(self.steps)


def _standardized(distances: np.ndarray) -> np.ndarray:
    """Per row, minus the distances standardised over the classes.

    ``inf`` (a class with no other instant, leave-one-out only) counts as the row's largest
    finite distance.
    """
    d = np.array(distances, dtype=np.float64)
    finite = np.isfinite(d)
    worst = np.where(finite, d, -np.inf).max(axis=1, keepdims=True)
    worst = np.where(np.isfinite(worst), worst, 0.0)
    d = np.where(finite, d, worst)
    sd = d.std(axis=1, keepdims=True)
    return -(d - d.mean(axis=1, keepdims=True)) / np.where(sd > 0, sd, 1.0)
