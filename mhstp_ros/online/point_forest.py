"""An extremely randomised tree forest kept as plain arrays (no pickle), and its scores.

The point detector (:mod:`mhstp_ros.online.point_detector`) scores every short window with a
scikit-learn :class:`~sklearn.ensemble.ExtraTreesClassifier`. A model file holds plain arrays
only, so the fitted trees are flattened into one node table (:func:`forest_arrays`) and
scored here (:func:`forest_proba`), the same vote share as ``predict_proba``: every tree
walks each row to a leaf, the leaves' class fractions are averaged.
"""

from __future__ import annotations

import numpy as np
from sklearn.ensemble import ExtraTreesClassifier

from mhstp_ros.errors import ModelError

__all__ = ['FOREST_ARRAYS', 'fit_forest', 'forest_arrays', 'forest_proba']

#: Array names of a flattened forest, as :func:`forest_arrays` returns them.
FOREST_ARRAYS = ('left', 'right', 'feature', 'threshold', 'value', 'roots')

#: Rows scored at once (bounds the (rows, trees) node-index table).
_CHUNK = 2048


def fit_forest(X: np.ndarray, y: np.ndarray, *, trees: int, random_state: int
               ) -> ExtraTreesClassifier:
    """The forest the detector uses, fitted on one thread (``X`` float32, ``y`` labels).

    Classes are weighted inversely to their frequency: background windows far outnumber
    any gesture's (a few windows per action point), and unweighted the gestures' scores
    seldom rise far enough above it to peak.
    """
    clf = ExtraTreesClassifier(n_estimators=int(trees), min_samples_leaf=2,
                               max_features='sqrt', n_jobs=1, random_state=random_state,
                               class_weight='balanced')
    return clf.fit(np.asarray(X, dtype=np.float32), y)


def forest_arrays(clf: ExtraTreesClassifier) -> dict[str, np.ndarray]:
    """The node table of a fitted forest; child indices are global (``-1``: leaf).

    ``value`` holds each node's class fractions (float32, rows summing to 1) in the order
    of ``clf.classes_``; ``roots`` the first node of every tree.
    """
    parts: dict[str, list[np.ndarray]] = {k: [] for k in FOREST_ARRAYS}
    offset = 0
    for est in clf.estimators_:
        t = est.tree_
        n = int(t.node_count)
        leaf = t.children_left < 0
        parts['left'].append(np.where(leaf, -1, t.children_left + offset))
        parts['right'].append(np.where(leaf, -1, t.children_right + offset))
        parts['feature'].append(np.where(leaf, 0, t.feature))
        parts['threshold'].append(t.threshold)
        v = t.value[:, 0, :].astype(np.float64)
        parts['value'].append(v / np.maximum(v.sum(axis=1, keepdims=True), 1e-12))
        parts['roots'].append(np.array([offset]))
        offset += n
    return {'left': np.concatenate(parts['left']).astype(np.int32),
            'right': np.concatenate(parts['right']).astype(np.int32),
            'feature': np.concatenate(parts['feature']).astype(np.int32),
            'threshold': np.concatenate(parts['threshold']).astype(np.float64),
            'value': np.concatenate(parts['value']).astype(np.float32),
            'roots': np.concatenate(parts['roots']).astype(np.int32)}


def check_forest(arrays: dict[str, np.ndarray], n_features: int, n_classes: int,
                 where: str) -> None:
    """Raise :class:`ModelError` unless ``arrays`` is a consistent node table."""
    missing = [k for k in FOREST_ARRAYS if k not in arrays]
    if missing:
        raise ModelError(f'{where}: forest lacks {", ".join(missing)}')
    n = len(arrays['left'])
    if not (len(arrays['right']) == len(arrays['feature']) == len(arrays['threshold'])
            == len(arrays['value']) == n) or n == 0:
        raise ModelError(f'{where}: forest node arrays differ in length or are empty')
    if np.asarray(arrays['value']).shape[1:] != (n_classes,):
        raise ModelError(f'{where}: forest values have shape {arrays["value"].shape}, '
                         f'expected (nodes, {n_classes})')
    for k in ('left', 'right', 'roots'):
        a = np.asarray(arrays[k])
        if a.size and (a.min() < -1 or a.max() >= n):
            raise ModelError(f'{where}: forest {k} indices out of range')
    feature = np.asarray(arrays['feature'])
    if feature.min() < 0 or feature.max() >= n_features:
        raise ModelError(f'{where}: forest features out of range 0..{n_features - 1}')


def forest_proba(arrays: dict[str, np.ndarray], X: np.ndarray) -> np.ndarray:
    """(n, classes) mean leaf class fractions of the rows of ``X`` (as ``predict_proba``).

    Rows are compared in float32, as scikit-learn's trees compare them.
    """
    X = np.atleast_2d(np.asarray(X, dtype=np.float32))
    left, right = arrays['left'], arrays['right']
    feature, threshold = arrays['feature'], arrays['threshold']
    value, roots = arrays['value'], arrays['roots']
    out = np.zeros((len(X), value.shape[1]), dtype=np.float64)
    for lo in range(0, len(X), _CHUNK):
        rows = X[lo:lo + _CHUNK]
        r = np.arange(len(rows))[:, None]
        node = np.broadcast_to(roots, (len(rows), len(roots))).copy()
        while True:
            nxt = left[node]
            inner = nxt >= 0
            if not inner.any():
                break
            go_left = rows[r, feature[node]] <= threshold[node]
            node = np.where(inner, np.where(go_left, nxt, right[node]), node)
        out[lo:lo + len(rows)] = value[node].mean(axis=1)
    return out
