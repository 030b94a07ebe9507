"""The views of the offline recognizer and their late fusion.

A feature row of :class:`~mhstp_ros.features.featurizer.MHSTPFeaturizer` is the MH-STP
blocks, then (each optional) the joint-trajectory, arm-kinematics and frame-matching
columns. Every view is reduced and classified on its own columns, and a sample's class
scores are the sum of the views' scores (the frame view's times its weight): each view
keeps its own reduced space, so none drowns another's variance in a shared PCA.

* MH-STP view: the configured reducer (OCL or PCA) and classifier.
* Trajectory view: PCA to at most ``n_components`` (and fewer than the training rows),
  the MH-STP view's kind of classifier.
* Kinematics view: PCA of its standardised columns (full rank), same kind of classifier.
* Frame view: :class:`~mhstp_ros.features.frame_matching.FrameNBNNClassifier` on the raw
  rows, whatever the other views' classifier is.

The fused softmax temperature is fitted on the views' held-out training scores
(``cv_scores_``) summed the same way.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from mhstp_ros.errors import ConfigError
from mhstp_ros.features.frame_matching import LAG, FrameNBNNClassifier
from mhstp_ros.learn.classifiers import fit_temperature, make_classifier
from mhstp_ros.learn.reduction import linear_map, make_reducer, standardized_pca

__all__ = ['FRAME_WEIGHT', 'check_view_settings', 'fit_linear_view', 'fit_kinematics_view',
           'fit_frame_view', 'fit_classifier', 'fused_temperature']

#: Weight of the frame-matching view's per-sample standardised scores in the fused sum
#: (about 1 per class rank; the other views' scores weigh 1).
FRAME_WEIGHT = 3.0


def check_view_settings(trajectory_steps: int, trajectory_components: int,
                        trajectory_trim: float, frame_steps: int,
                        frame_weight: float) -> None:
    """Raise :class:`ConfigError` for view settings out of range (0 steps = view off)."""
    steps = int(trajectory_steps)
    if steps != 0 and steps < 2:
        raise ConfigError(f'trajectory_steps must be 0 (off) or >= 2, got {steps}')
    if steps and int(trajectory_components) < 1:
        raise ConfigError(f'trajectory_components must be >= 1, got {trajectory_components}')
    if steps and not 0.0 <= float(trajectory_trim) < 0.5:
        raise ConfigError(f'trajectory_trim must be in [0, 0.5), got {trajectory_trim}')
    fsteps = int(frame_steps)
    if fsteps != 0 and fsteps <= LAG:
        raise ConfigError(f'frame_steps must be 0 (off) or > {LAG}, got {fsteps}')
    if fsteps and not (math.isfinite(float(frame_weight)) and float(frame_weight) > 0):
        raise ConfigError(f'frame_weight must be > 0, got {frame_weight}')


def fit_linear_view(x: np.ndarray, y: np.ndarray, reducer: str, n_components: int,
                    reducer_params: dict, classifier: str, classifier_params: dict,
                    calibrate: bool = True):
    """``(reducer, classifier)`` fitted on the view's columns ``x`` (n, d), labels ``y``.

    ``calibrate=False``: see :func:`fit_classifier`.
    """
    red = make_reducer(reducer, n_components, **reducer_params)
    z = red.fit_transform(x, y)
    return red, fit_classifier(classifier, classifier_params, z, y, calibrate)


def fit_classifier(kind: str, params: dict, z: np.ndarray, y: np.ndarray,
                   calibrate: bool = True):
    """A classifier of ``kind`` fitted on reduced rows ``z``.

    ``calibrate=False`` lets the SVMs skip their cross-validated temperature fits (same
    decisions, uncalibrated confidences); the cosine rules calibrate cheaply and always do.
    """
    clf = make_classifier(kind, **params)
    if not calibrate and kind in ('svm', 'rbf'):
        return clf.fit(z, y, calibrate=False)
    return clf.fit(z, y)


def fit_kinematics_view(x: np.ndarray, y: np.ndarray, classifier: str,
                        classifier_params: dict, calibrate: bool = True):
    """``(standardised PCA, classifier)`` of the kinematics columns ``x`` (n, d)."""
    red = standardized_pca(x, max(min(x.shape[1], len(x) - 1), 1))
    z = linear_map(red, x.astype(np.float64))
    return red, fit_classifier(classifier, classifier_params, z, y, calibrate)


def fit_frame_view(x: np.ndarray, y: np.ndarray, steps: int,
                   groups: np.ndarray | None, calibrate: bool = True) -> FrameNBNNClassifier:
    """The frame-matching classifier of the frame rows ``x``; ``groups`` as in its ``fit``."""
    return FrameNBNNClassifier(int(steps)).fit(x, y, groups=groups, calibrate=calibrate)


def fused_temperature(classifiers: Sequence, weights: Sequence[float],
                      y: np.ndarray) -> float:
    """Softmax temperature of the weighted sum of ``classifiers``' scores.

    Fitted on their summed held-out training scores; when one of them has none (a class
    too small for the SVM's 3 folds), the weighted sum of their own temperatures.
    """
    cvs = [c.cv_scores_ for c in classifiers]
    if all(c is not None for c in cvs):
        _, yi = np.unique(y, return_inverse=True)
        return fit_temperature(np.sum([w * c for w, c in zip(weights, cvs, strict=True)],
                                      axis=0), yi)
    return float(sum(w * c.temperature_ for w, c in zip(weights, classifiers, strict=True)))
