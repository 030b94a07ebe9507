"""Offline (pre-segmented) action recognition: MH-STP features -> reducer -> classifier.

:class:`OfflineRecognizer` is the thesis' offline evaluation pipeline (section 4.2) as one
object: :class:`~mhstp_ros.features.featurizer.MHSTPFeaturizer` (bone lengths learned from the
training samples), a reducer (:mod:`mhstp_ros.learn.reduction`) and a classifier
(:mod:`mhstp_ros.learn.classifiers`), optionally with more grids stacked beside the body grid
and up to three extra views fused with it (:mod:`mhstp_ros.offline.views`). It works on
:class:`~mhstp_ros.core.skeleton.Sample` lists and saves to one ``.npz`` model file
(:mod:`mhstp_ros.offline.model_file`).

Build it from a configuration, :meth:`OfflineRecognizer.from_config` with an
:class:`~mhstp_ros.offline.config.OfflineConfig` (``OfflineConfig()`` is the strongest
documented stack, ``PRESETS['thesis']`` the thesis' settings), or with keyword arguments,
whose defaults are the bare thesis pipeline (10x10x10x3 grid, OCL 40-D, mean cosine, no
extra view); the online stage 2 builds it that way.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from mhstp_ros.core.mhstp import MHSTPConfig
from mhstp_ros.core.skeleton import JOINTS, Sample
from mhstp_ros.errors import ConfigError, ModelError
from mhstp_ros.features.featurizer import MHSTPFeaturizer
from mhstp_ros.features.trajectory import MOTION_TRIM
from mhstp_ros.io.model_files import load_model, save_model
from mhstp_ros.learn.classifiers import proba_unchecked, scores_unchecked
from mhstp_ros.learn.reduction import linear_map
from mhstp_ros.offline import model_file, views
from mhstp_ros.offline.config import OfflineConfig, recognizer_params
from mhstp_ros.offline.model_file import MODEL_KIND
from mhstp_ros.offline.views import FRAME_WEIGHT

__all__ = ['OfflineRecognizer', 'MODEL_KIND', 'FRAME_WEIGHT']


class OfflineRecognizer:
    """Classify whole, pre-segmented action samples.

    Args:
        config: :class:`mhstp_ros.core.mhstp.MHSTPConfig` of the body grid (default: the
            thesis' 10x10x10x3).
        reducer: ``'ocl'`` or ``'pca'``; n_components: its dimension (thesis: 40), at most
            the number of training samples; reducer_params: its other keyword arguments.
        classifier: a name of :data:`mhstp_ros.learn.classifiers.CLASSIFIERS` (thesis:
            ``'cosine'``); classifier_params: its keyword arguments. The trajectory and
            kinematics views use a classifier of the same kind.
        learn_sizes: learn bone lengths from the training samples
            (:mod:`mhstp_ros.features.featurizer`).
        extra_grids: MH-STP configs stacked beside ``config`` (e.g.
            :func:`mhstp_ros.core.mhstp.arm_grid`).
        augment: train on augmented copies too (:mod:`mhstp_ros.features.augmentation`).
        trajectory_steps: 0 (off) or the resampling steps of the trajectory view;
            trajectory_components: its PCA dimension; trajectory_trim: fraction of the
            motion left out at each end (:func:`mhstp_ros.features.trajectory.motion_span`).
        kinematics: add the arm-kinematics view.
        frame_steps: 0 (off) or the instants of the frame-matching view; frame_weight: the
            weight of its standardised scores (about 1 per class rank) in the sum.

    Attributes (after :meth:`fit`):
        featurizer_, reducer_, classifier_, classes_; with the trajectory view also
        trajectory_reducer_, trajectory_classifier_; with the kinematics view
        kinematics_reducer_, kinematics_classifier_; with the frame-matching view
        frame_classifier_; with any of them fusion_temperature_ (softmax temperature of
        the summed scores).
    """

    def __init__(self, config: MHSTPConfig | None = None, *, reducer: str = 'ocl',
                 n_components: int = 40, classifier: str = 'cosine',
                 reducer_params: dict | None = None, classifier_params: dict | None = None,
                 learn_sizes: bool = True, extra_grids: tuple = (), augment: bool = False,
                 trajectory_steps: int = 0, trajectory_components: int = 40,
                 trajectory_trim: float = MOTION_TRIM, kinematics: bool = False,
                 frame_steps: int = 0, frame_weight: float = FRAME_WEIGHT):
        self.config = config
        self.reducer = reducer
        self.n_components = n_components
        self.classifier = classifier
        self.reducer_params = dict(reducer_params or {})
        self.classifier_params = dict(classifier_params or {})
        self.learn_sizes = learn_sizes
        self.extra_grids = tuple(extra_grids)
        self.augment = augment
        self.trajectory_steps = trajectory_steps
        self.trajectory_components = trajectory_components
        self.trajectory_trim = trajectory_trim
        self.kinematics = kinematics
        self.frame_steps = frame_steps
        self.frame_weight = frame_weight

    @classmethod
    def from_config(cls, cfg: OfflineConfig | None = None) -> OfflineRecognizer:
        """An unfitted recognizer with the settings of ``cfg`` (default ``OfflineConfig()``)."""
        return cls(**recognizer_params(OfflineConfig() if cfg is None else cfg))

    def mhstp_config(self) -> MHSTPConfig:
        """The body grid's config (the thesis' when none was given), validated."""
        cfg = self.config if self.config is not None else MHSTPConfig()
        cfg.validate()
        return cfg

    def make_featurizer(self) -> MHSTPFeaturizer:
        """An unfitted featurizer with this recognizer's grids, views and augmentation."""
        for g in self.extra_grids:
            g.validate()
        views.check_view_settings(self.trajectory_steps, self.trajectory_components,
                                  self.trajectory_trim, self.frame_steps, self.frame_weight)
        return MHSTPFeaturizer(self.mhstp_config(), learn_sizes=self.learn_sizes,
                               extra_grids=self.extra_grids, augment=self.augment,
                               trajectory_steps=int(self.trajectory_steps),
                               trajectory_trim=float(self.trajectory_trim),
                               kinematics=bool(self.kinematics),
                               frame_steps=int(self.frame_steps))

    @property
    def uses_trajectory(self) -> bool:
        """Whether the trajectory view is on."""
        return int(self.trajectory_steps) > 0

    @property
    def uses_kinematics(self) -> bool:
        """Whether the kinematics view is on."""
        return bool(self.kinematics)

    @property
    def uses_frames(self) -> bool:
        """Whether the frame-matching view is on."""
        return int(self.frame_steps) > 0

    @property
    def uses_fusion(self) -> bool:
        """Whether class scores are summed over more than the MH-STP view."""
        return self.uses_trajectory or self.uses_kinematics or self.uses_frames

    def fit(self, samples: Sequence[Sample]) -> OfflineRecognizer:
        """Learn bone lengths, the reducers and the classifiers from labelled ``samples``."""
        samples = list(samples)
        if not samples:
            raise ConfigError('no training samples')
        self.featurizer_ = self.make_featurizer().fit(samples)
        x, source = self.featurizer_.transform_train(samples)
        y = np.array([s.label for s in samples])[source]
        return self.fit_features(x, y, groups=source)

    def fit_features(self, x: np.ndarray, y: np.ndarray, groups: np.ndarray | None = None,
                     *, calibrate: bool = True) -> OfflineRecognizer:
        """Fit every view on precomputed feature rows (needs ``featurizer_``).

        ``groups`` (one per row, e.g. the ``source`` of
        :meth:`~mhstp_ros.features.featurizer.MHSTPFeaturizer.transform_train`) keeps a sample's
        augmented copies out of its own held-out scores in the frame-matching view.
        ``calibrate=False``: same predictions, uncalibrated confidences (accuracy runs only).
        """
        if not hasattr(self, 'featurizer_'):
            raise ConfigError('fit_features needs a fitted featurizer_; call fit()')
        x = self._checked(x)
        kind, params = self.classifier, self.classifier_params
        self.reducer_, self.classifier_ = views.fit_linear_view(
            self.mhstp_part(x), y, self.reducer, self.n_components, self.reducer_params,
            kind, params, calibrate)
        self.classes_ = self.classifier_.classes_
        fused, weights = [self.classifier_], [1.0]
        if self.uses_trajectory:
            self.trajectory_reducer_, self.trajectory_classifier_ = views.fit_linear_view(
                self.trajectory_part(x), y, 'pca',
                min(int(self.trajectory_components), len(x) - 1), {}, kind, params, calibrate)
            fused.append(self.trajectory_classifier_)
            weights.append(1.0)
        if self.uses_kinematics:
            self.kinematics_reducer_, self.kinematics_classifier_ = \
                views.fit_kinematics_view(self.kinematics_part(x), y, kind, params, calibrate)
            fused.append(self.kinematics_classifier_)
            weights.append(1.0)
        if self.uses_frames:
            self.frame_classifier_ = views.fit_frame_view(self.frame_part(x), y,
                                                          self.frame_steps, groups, calibrate)
            fused.append(self.frame_classifier_)
            weights.append(float(self.frame_weight))
        if len(fused) > 1:
            self.fusion_temperature_ = views.fused_temperature(fused, weights, y)
        return self

    def _checked(self, features: np.ndarray) -> np.ndarray:
        x = np.asarray(features)
        if x.ndim != 2 or x.shape[1] != self.featurizer_.n_features:
            raise ConfigError(f'features must have shape (n, {self.featurizer_.n_features}), '
                              f'got {x.shape}')
        return x

    def mhstp_part(self, features: np.ndarray) -> np.ndarray:
        """The MH-STP columns of feature rows (all of them without an extra view)."""
        return features[:, self.featurizer_.columns('mhstp')]

    def trajectory_part(self, features: np.ndarray) -> np.ndarray:
        """The trajectory columns of feature rows (needs the trajectory view)."""
        return features[:, self.featurizer_.columns('trajectory')]

    def kinematics_part(self, features: np.ndarray) -> np.ndarray:
        """The kinematics columns of feature rows (needs the kinematics view)."""
        return features[:, self.featurizer_.columns('kinematics')]

    def frame_part(self, features: np.ndarray) -> np.ndarray:
        """The frame-matching columns of feature rows (needs the frame-matching view)."""
        return features[:, self.featurizer_.columns('frames')]

    def _check_fitted(self) -> None:
        if not hasattr(self, 'classifier_'):
            raise ModelError('OfflineRecognizer is not fitted; call fit() or load()')

    def features(self, samples: Sequence[Sample]) -> np.ndarray:
        """(n, n_features) feature rows of ``samples`` with the learned bone lengths."""
        self._check_fitted()
        return self.featurizer_.transform(list(samples))

    def reduce(self, features: np.ndarray) -> np.ndarray:
        """Reduced MH-STP view (n, n_components) of feature rows (other views ignored)."""
        self._check_fitted()
        return self.reducer_.transform(self.mhstp_part(np.asarray(features)))

    def reduce_views(self, features: np.ndarray) -> tuple[np.ndarray | None, ...]:
        """Reduced MH-STP, trajectory and kinematics views and the frame-matching rows.

        ``None`` for a view that is off; the frame-matching rows are passed on raw (its
        classifier projects every instant itself). Plain linear maps without
        scikit-learn's input validation: the online stage 2 calls this once per decided
        run on a row of tens of thousands of columns, where validation costs more than
        the projection.
        """
        self._check_fitted()
        x = self._checked(features)
        z = linear_map(self.reducer_, self.mhstp_part(x))
        zt = linear_map(self.trajectory_reducer_, self.trajectory_part(x)) \
            if self.uses_trajectory else None
        zk = linear_map(self.kinematics_reducer_, self.kinematics_part(x)) \
            if self.uses_kinematics else None
        zf = self.frame_part(x) if self.uses_frames else None
        return z, zt, zk, zf

    def scores_reduced(self, z: np.ndarray, zt: np.ndarray | None = None,
                       zk: np.ndarray | None = None,
                       zf: np.ndarray | None = None) -> np.ndarray:
        """(n, n_classes) class scores from :meth:`reduce_views`: every view's summed."""
        self._check_fitted()
        s = scores_unchecked(self.classifier_, z)
        for on, rows, clf, weight, name in (
                (self.uses_trajectory, zt, 'trajectory_classifier_', 1.0,
                 'a trajectory view: pass its reduced rows'),
                (self.uses_kinematics, zk, 'kinematics_classifier_', 1.0,
                 'a kinematics view: pass its reduced rows'),
                (self.uses_frames, zf, 'frame_classifier_', float(self.frame_weight),
                 'a frame-matching view: pass its rows')):
            if not on:
                continue
            if rows is None:
                raise ConfigError(f'this model has {name}')
            s = s + weight * scores_unchecked(getattr(self, clf), rows)
        return s

    def proba_reduced(self, z: np.ndarray, zt: np.ndarray | None = None,
                      zk: np.ndarray | None = None,
                      zf: np.ndarray | None = None) -> np.ndarray:
        """(n, n_classes) confidences from :meth:`reduce_views` (softmax of the scores)."""
        from scipy.special import softmax
        if not self.uses_fusion:
            self._check_fitted()
            return proba_unchecked(self.classifier_, z)
        return softmax(self.scores_reduced(z, zt, zk, zf) / self.fusion_temperature_,
                       axis=1)

    def scores_features(self, features: np.ndarray) -> np.ndarray:
        """(n, n_classes) class scores of feature rows; every view's summed."""
        return self.scores_reduced(*self.reduce_views(features))

    def predict_proba_features(self, features: np.ndarray) -> np.ndarray:
        """(n, n_classes) confidences of feature rows (softmax of the class scores)."""
        return self.proba_reduced(*self.reduce_views(features))

    def predict(self, samples: Sequence[Sample]) -> np.ndarray:
        """Predicted label per sample."""
        return self.predict_features(self.features(samples))

    def predict_features(self, features: np.ndarray) -> np.ndarray:
        """Predicted label per feature row."""
        return self.classes_[np.argmax(self.scores_features(features), axis=1)]

    def predict_proba(self, samples: Sequence[Sample]) -> np.ndarray:
        """(n, n_classes) confidences (softmax of class scores, see classifiers)."""
        return self.predict_proba_features(self.features(samples))

    def score(self, samples: Sequence[Sample]) -> float:
        """Fraction of ``samples`` whose label is predicted correctly."""
        samples = list(samples)
        y = np.array([s.label for s in samples])
        return float(np.mean(self.predict(samples) == y))

    # ------------------------------------------------------------------ persistence

    def to_arrays(self) -> tuple[dict[str, np.ndarray], dict]:
        """The fitted model as plain arrays plus JSON-able metadata (see :meth:`save`).

        Also used by models that embed an offline recognizer (the online stage 2).
        """
        self._check_fitted()
        return model_file.to_arrays(self)

    def save(self, path: str | os.PathLike) -> Path:
        """Write the fitted recognizer to ``path`` (``.npz`` + JSON metadata)."""
        arrays, meta = self.to_arrays()
        return save_model(path, arrays, meta)

    @classmethod
    def load(cls, path: str | os.PathLike, *,
             config: MHSTPConfig | None = None) -> OfflineRecognizer:
        """Read a model written by :meth:`save`.

        Args:
            path: the model file.
            config: if given, the MH-STP config the caller will feed; a model built with a
                different grid is refused with :class:`ModelError`.
        """
        expect: dict = {'joints': list(JOINTS)}
        if config is not None:
            expect['grid'] = [*config.shape, config.segments]
            expect['mhstp_config'] = config.to_dict()
        arrays, meta = load_model(path, MODEL_KIND, expect=expect)
        return cls.from_arrays(arrays, meta, where=str(path))

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray], meta: dict, *,
                    where: str = 'offline model') -> OfflineRecognizer:
        """Rebuild a recognizer from :meth:`to_arrays` output; ``where`` names it in errors.

        Raises:
            ModelError: missing, unknown or inconsistent parts (grids, dimensions, classes).
        """
        return model_file.from_arrays(cls, arrays, meta, where)
