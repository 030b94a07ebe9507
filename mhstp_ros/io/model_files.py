"""Model files: plain numeric arrays plus JSON metadata in one ``.npz``, never pickle.

Layout: every array of the model under its own name, plus ``__meta__``, a 0-d unicode
array holding the JSON metadata. The metadata always has ``schema_version`` (an integer,
:data:`SCHEMA_VERSION` for files written now), ``kind`` (what the file holds, e.g.
``'mhstp-offline'``) and ``mhstp_ros_version``; the rest is up to the model (MH-STP grid,
joint layout, labels, estimator parameters).

:func:`load_model` reads with ``allow_pickle=False`` and refuses, with a
:class:`~mhstp_ros.errors.ModelError` naming the file and what is wrong: a missing or
corrupt file, an object array, a file of another kind, a schema version newer than this
code (or older than it can read), and any ``expect``-ed metadata field that differs (so a
model trained on one grid or joint layout can not be used on another).

:func:`state_arrays` / :func:`restore_state` (defined in
:mod:`mhstp_ros.learn.fitted_state`, re-exported here) turn the listed fitted attributes
of an object into such arrays and back.
"""

from __future__ import annotations

import json
import os
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from mhstp_ros import __version__
from mhstp_ros.errors import ModelError
from mhstp_ros.learn.fitted_state import restore_state, state_arrays

__all__ = ['SCHEMA_VERSION', 'MIN_SCHEMA_VERSION', 'save_model', 'load_model',
           'state_arrays', 'restore_state']

#: Schema version written by this code. Schema 4 adds the online model's confidence
#: calibration (``routing.confidence_``); a schema-3 online model loads without it (its
#: training-fit temperatures, :mod:`mhstp_ros.online.confidence`); offline files are alike
#: in 3 and 4.
SCHEMA_VERSION = 4
#: Oldest schema version this code can read: files of schema 1 and 2 (linear reducers over
#: every input column, the kernel SVM's normalisation stored) must be retrained.
MIN_SCHEMA_VERSION = 3
_META = '__meta__'


def _jsonable(value: Any) -> Any:
    """Metadata with numpy scalars/arrays turned into plain JSON types."""
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    return value


def save_model(path: str | os.PathLike, arrays: dict[str, np.ndarray], meta: dict) -> Path:
    """Write ``arrays`` and ``meta`` (must contain ``kind``) to ``path`` (``.npz``).

    The file is written to a temporary name and renamed, so a crash never leaves a
    half-written model under the final name. Returns the path written.
    """
    path = Path(path)
    if 'kind' not in meta or not isinstance(meta['kind'], str):
        raise ModelError('model metadata needs a string "kind"')
    out: dict[str, np.ndarray] = {}
    for name, arr in arrays.items():
        if name == _META or not name.isidentifier():
            raise ModelError(f'invalid array name {name!r} for a model file')
        a = np.asarray(arr)
        if a.dtype.hasobject:
            raise ModelError(f'array {name!r} has dtype object; model files hold plain arrays')
        out[name] = a
    full = dict(_jsonable(meta))
    full['schema_version'] = SCHEMA_VERSION
    full.setdefault('mhstp_ros_version', __version__)
    try:
        text = json.dumps(full, sort_keys=True, allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise ModelError(f'model metadata is not plain JSON: {exc}') from None
    out[_META] = np.array(text)
    if path.suffix != '.npz':
        path = path.with_name(path.name + '.npz')
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f'.{path.name}.tmp{os.getpid()}')
    try:
        with open(tmp, 'wb') as fh:
            np.savez_compressed(fh, **out)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def load_model(path: str | os.PathLike, kind: str, *,
               expect: dict[str, Any] | None = None) -> tuple[dict[str, np.ndarray], dict]:
    """Read a model written by :func:`save_model`; returns ``(arrays, meta)``.

    Args:
        path: the ``.npz`` file.
        kind: the ``kind`` the caller can use; any other is refused.
        expect: metadata fields that must equal the given values (compared after a JSON
            round trip, so tuples equal lists), e.g. the grid and joint layout in use.
    """
    path = Path(path)
    if not path.is_file():
        raise ModelError(f'{path}: model file not found')
    try:
        loaded = np.load(path, allow_pickle=False)
        if not isinstance(loaded, np.lib.npyio.NpzFile):  # a plain .npy array
            raise ModelError(f'{path}: not an mhstp_ros model file (a single .npy array, '
                             'not an .npz archive)')
        with loaded as npz:
            names = list(npz.files)
            if _META not in names:
                raise ModelError(f'{path}: not an mhstp_ros model file (no metadata)')
            arrays = {}
            for name in names:
                arrays[name] = npz[name]
    except ModelError:
        raise
    except ValueError as exc:
        if 'allow_pickle' in str(exc) or 'Object arrays' in str(exc):
            raise ModelError(
                f'{path}: contains an object (pickled) array; refusing to load it') from None
        raise ModelError(f'{path}: corrupt model file ({exc})') from None
    except (OSError, EOFError, zipfile.BadZipFile, KeyError) as exc:
        raise ModelError(f'{path}: corrupt or unreadable model file ({exc})') from None
    meta_arr = arrays.pop(_META)
    if meta_arr.dtype.kind != 'U' or meta_arr.shape != ():
        raise ModelError(f'{path}: metadata entry is not a JSON string')
    try:
        meta = json.loads(str(meta_arr))
    except json.JSONDecodeError as exc:
        raise ModelError(f'{path}: metadata is not valid JSON ({exc})') from None
    if not isinstance(meta, dict):
        raise ModelError(f'{path}: metadata is not a JSON object')
    version = meta.get('schema_version')
    if isinstance(version, bool) or not isinstance(version, int):
        raise ModelError(f'{path}: metadata has no integer schema_version')
    if version > SCHEMA_VERSION:
        raise ModelError(
            f'{path}: schema version {version} is newer than this mhstp_ros reads '
            f'({SCHEMA_VERSION}); upgrade mhstp_ros or retrain the model')
    if version < MIN_SCHEMA_VERSION:
        raise ModelError(
            f'{path}: schema version {version} is no longer read (this mhstp_ros reads '
            f'{MIN_SCHEMA_VERSION}..{SCHEMA_VERSION}); retrain the model with `mhstp train`')
    if meta.get('kind') != kind:
        raise ModelError(
            f'{path}: holds a {meta.get("kind")!r} model, but a {kind!r} model is needed')
    for name, arr in arrays.items():
        if arr.dtype.hasobject or arr.dtype.kind not in 'biufcUS':
            raise ModelError(f'{path}: array {name!r} has unsupported dtype {arr.dtype}')
    for key, want in (expect or {}).items():
        want_j = json.loads(json.dumps(_jsonable(want)))
        if key not in meta:
            raise ModelError(f'{path}: model metadata lacks {key!r} (expected {want_j!r})')
        if meta[key] != want_j:
            raise ModelError(
                f'{path}: model was built with {key}={meta[key]!r}, but {want_j!r} is in use')
    return arrays, meta
