"""The offline model file: which parts of a fitted recognizer it holds, written and read back.

Layout (inside the ``.npz`` of :mod:`mhstp_ros.io.model_files`, kind ``'mhstp-offline'``):

* metadata: every constructor parameter of the recognizer (:data:`PARAMS`), the MH-STP
  config and the extra grids (full dicts), the class list, ``grid`` and ``joints`` (checked
  against the caller's on load) and whether bone lengths are stored;
* arrays: each fitted sub-estimator of :data:`PARTS` under its prefix (its own
  ``to_arrays``), the recognizer's own fitted arrays (:data:`FITTED`, through
  :func:`~mhstp_ros.io.model_files.state_arrays`) and the featurizer's bone lengths.

Both directions follow the same two tables, so writing and reading can not drift apart.
Reading is strict: a missing metadata key or array, an array no part claims, a shape that
does not fit the grids, or classes that disagree is a
:class:`~mhstp_ros.errors.ModelError` naming the file.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from mhstp_ros.core.mhstp import MHSTPConfig
from mhstp_ros.core.skeleton import BONES, JOINTS
from mhstp_ros.errors import ConfigError, ModelError
from mhstp_ros.features.frame_matching import FrameNBNNClassifier
from mhstp_ros.io.model_files import restore_state, state_arrays
from mhstp_ros.learn.classifiers import classifier_from_arrays
from mhstp_ros.learn.reduction import reducer_from_arrays

__all__ = ['MODEL_KIND', 'PARAMS', 'PARTS', 'FITTED', 'BONES_KEY', 'to_arrays',
           'from_arrays']

#: ``kind`` of offline model files.
MODEL_KIND = 'mhstp-offline'

#: Constructor parameters stored in the metadata, with the JSON type each must have.
PARAMS: dict[str, type | tuple[type, ...]] = {
    'reducer': str, 'n_components': int, 'reducer_params': dict, 'classifier': str,
    'classifier_params': dict, 'learn_sizes': bool, 'augment': bool,
    'trajectory_steps': int, 'trajectory_components': int, 'trajectory_trim': (int, float),
    'kinematics': bool, 'frame_steps': int, 'frame_weight': (int, float),
}


@dataclass(frozen=True)
class Part:
    """A fitted sub-estimator: attribute, array prefix, when present, how it is rebuilt."""

    attr: str
    prefix: str
    when: str | None
    rebuild: Callable[[object, dict[str, np.ndarray]], object]


def _clf(rec, arrays):
    return classifier_from_arrays(rec.classifier, arrays, rec.classifier_params)


#: The sub-estimators; ``when`` names the recognizer property that switches the part on.
PARTS: tuple[Part, ...] = (
    Part('reducer_', 'reducer_', None, lambda rec, a: reducer_from_arrays(
        rec.reducer, a, {'n_components': rec.n_components, **rec.reducer_params})),
    Part('classifier_', 'classifier_', None, _clf),
    Part('trajectory_reducer_', 'trajreducer_', 'uses_trajectory',
         lambda rec, a: reducer_from_arrays('pca', a,
                                            {'n_components': rec.trajectory_components})),
    Part('trajectory_classifier_', 'trajclassifier_', 'uses_trajectory', _clf),
    Part('kinematics_reducer_', 'kinreducer_', 'uses_kinematics',
         lambda rec, a: reducer_from_arrays('pca', a)),
    Part('kinematics_classifier_', 'kinclassifier_', 'uses_kinematics', _clf),
    Part('frame_classifier_', 'frameclassifier_', 'uses_frames',
         lambda rec, a: FrameNBNNClassifier.from_arrays(a, {'steps': int(rec.frame_steps)})),
)
#: The recognizer's own fitted arrays, by the property that switches them on.
FITTED: dict[str, tuple[str, ...]] = {'uses_fusion': ('fusion_temperature_',)}
#: Array of the featurizer's learned bone lengths (present when the metadata says so).
BONES_KEY = 'bone_lengths_'


def _active(rec, when: str | None) -> bool:
    return when is None or bool(getattr(rec, when))


def to_arrays(rec) -> tuple[dict[str, np.ndarray], dict]:
    """``(arrays, metadata)`` of a fitted recognizer."""
    cfg = rec.mhstp_config()
    arrays: dict[str, np.ndarray] = {}
    for part in PARTS:
        if _active(rec, part.when):
            for k, v in getattr(rec, part.attr).to_arrays().items():
                arrays[part.prefix + k] = v
    for when, attrs in FITTED.items():
        if _active(rec, when):
            arrays.update(state_arrays(rec, attrs))
    bones = rec.featurizer_.bone_lengths_
    if bones is not None:
        arrays[BONES_KEY] = np.asarray(bones, np.float64)
    meta = {'kind': MODEL_KIND, **{k: getattr(rec, k) for k in PARAMS},
            'mhstp_config': cfg.to_dict(), 'grid': [*cfg.shape, cfg.segments],
            'joints': list(JOINTS), 'extra_grids': [g.to_dict() for g in rec.extra_grids],
            'classes': [str(c) for c in rec.classes_], 'bone_lengths': bones is not None}
    return arrays, meta


def _meta_value(meta: dict, key: str, kind, where: str):
    if key not in meta:
        raise ModelError(f'{where}: model metadata lacks {key!r} (written by another '
                         'mhstp_ros; retrain the model)')
    value = meta[key]
    if (isinstance(value, bool) and kind not in (bool,)) or not isinstance(value, kind):
        raise ModelError(f'{where}: model metadata {key}={value!r} is not of the expected '
                         'type')
    return value


def from_arrays(cls, arrays: dict[str, np.ndarray], meta: dict, where: str):
    """A fitted ``cls`` (the recognizer class) rebuilt from :func:`to_arrays` output."""
    params = {k: _meta_value(meta, k, kind, where) for k, kind in PARAMS.items()}
    for key, kind in (('mhstp_config', dict), ('extra_grids', list), ('classes', list),
                      ('bone_lengths', bool)):
        _meta_value(meta, key, kind, where)
    try:
        grid = MHSTPConfig.from_dict(meta['mhstp_config'])
        extra = tuple(MHSTPConfig.from_dict(d) for d in meta['extra_grids'])
        rec = cls(grid, extra_grids=extra, **params)
        rec.featurizer_ = rec.make_featurizer()
    except ConfigError as exc:       # e.g. view settings out of range in the metadata
        raise ModelError(f'{where}: {exc}') from None
    claimed = set()
    try:
        for part in PARTS:
            if _active(rec, part.when):
                sub = {k[len(part.prefix):]: v for k, v in arrays.items()
                       if k.startswith(part.prefix)}
                claimed.update(part.prefix + k for k in sub)
                setattr(rec, part.attr, part.rebuild(rec, sub))
        for when, attrs in FITTED.items():
            if _active(rec, when):
                restore_state(rec, arrays, attrs, path=where)
                claimed.update(attrs)
    except ModelError as exc:
        raise ModelError(exc if str(exc).startswith(where) else f'{where}: {exc}') from None
    except (TypeError, ValueError, IndexError) as exc:
        # unknown estimator parameters, arrays of the wrong shape or dtype
        raise ModelError(f'{where}: malformed offline model ({exc})') from None
    bones = _bone_lengths(arrays, meta['bone_lengths'], where)
    unknown = sorted(set(arrays) - claimed - {BONES_KEY})
    if unknown:
        raise ModelError(f'{where}: arrays {unknown} belong to no part of this model')
    if rec.uses_fusion:
        t = np.asarray(rec.fusion_temperature_)
        if t.shape != () or t.dtype.kind != 'f' or not float(t) > 0:
            raise ModelError(f'{where}: fusion_temperature_ must be one float > 0')
        rec.fusion_temperature_ = float(t)
    _check_dimensions(rec, where)
    rec.featurizer_.bone_lengths_ = bones
    rec.featurizer_.fitted_ = True
    rec.classes_ = rec.classifier_.classes_
    if [str(c) for c in rec.classes_] != meta['classes']:
        raise ModelError(f'{where}: class list in metadata does not match the arrays')
    return rec


def _bone_lengths(arrays: dict[str, np.ndarray], stored: bool, where: str):
    if not stored:
        return None
    if BONES_KEY not in arrays:
        raise ModelError(f'{where}: model file lacks the array {BONES_KEY!r}')
    bones = arrays[BONES_KEY]
    if bones.shape != (len(BONES),) or bones.dtype.kind != 'f':
        raise ModelError(f'{where}: bone_lengths must be {len(BONES)} floats, got shape '
                         f'{bones.shape} dtype {bones.dtype}')
    return bones


def _check_dimensions(rec, where: str) -> None:
    """Refuse arrays that do not fit the grids and views, or disagree on the classes."""
    f = rec.featurizer_
    n_mhstp = f.n_mhstp_features
    if rec.reducer_.n_features_in_ != n_mhstp:
        raise ModelError(f'{where}: reducer expects {rec.reducer_.n_features_in_} '
                         f'features but the grids have {n_mhstp}')
    if rec.classifier_.n_features_in_ != rec.reducer_.components_.shape[0]:
        raise ModelError(f'{where}: classifier and reducer dimensions disagree')
    classes = list(rec.classifier_.classes_)
    views = [('trajectory', rec.uses_trajectory, 'trajectory_', f.n_trajectory_features),
             ('kinematics', rec.uses_kinematics, 'kinematics_', f.n_kinematics_features)]
    for name, on, attr, n_features in views:
        if not on:
            continue
        red, clf = getattr(rec, attr + 'reducer_'), getattr(rec, attr + 'classifier_')
        if red.n_features_in_ != n_features:
            raise ModelError(f'{where}: {name} reducer expects {red.n_features_in_} '
                             f'features, the view has {n_features}')
        if clf.n_features_in_ != red.components_.shape[0]:
            raise ModelError(f'{where}: {name} classifier and reducer dimensions disagree')
        if list(clf.classes_) != classes:
            raise ModelError(f'{where}: the {name} view disagrees on the class list')
    if rec.uses_frames and list(rec.frame_classifier_.classes_) != classes:
        raise ModelError(f'{where}: the frame-matching view disagrees on the class list')
