"""Fitted state written declaratively: an estimator lists its learned attributes once.

Saving and loading a fitted estimator both follow one list of attribute names, so they can
not drift apart:

* :func:`state_arrays` / :func:`restore_state` turn the attributes ``attrs`` of any object
  into plain arrays named ``prefix + attr`` and back (the model files of
  :mod:`mhstp_ros.io.model_files` hold such arrays; the online stages use them directly);
* :class:`FittedArrays` is the mixin of the estimators (reducers, classifiers, neutral SVM,
  action graph, frame matching): the class attribute ``FITTED`` names the learned
  attributes, ``FITTED_DTYPES`` the ones that are not float64 arrays, and the mixin gives
  ``to_arrays()`` and ``from_arrays(arrays, params)``. A class adds only what the list can not
  say, in one :meth:`FittedArrays._check_state` hook: consistency checks between the arrays
  (one direction per class, matching shapes) and attributes that follow from them
  (``n_features_in_``, caches).

Restoring is strict: a missing array, an array that is not part of the state, a dtype that
can not hold the attribute (text where numbers belong, fractions where integers belong) or
several numbers where one is expected is a :class:`~mhstp_ros.errors.ModelError` naming the
array.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, ClassVar, Self

import numpy as np

from mhstp_ros.errors import ModelError

__all__ = ['state_arrays', 'restore_state', 'FittedArrays', 'check_shapes', 'dims']

#: A dtype spec: a numpy dtype (an array of it), ``None`` (an array kept in its own dtype) or
#: the Python type ``float`` / ``int`` (one number, saved as a 0-d array and restored as
#: that Python type).
DTypeSpec = Any
_SCALARS = {float: (np.float64, 'biuf'), int: (np.int64, 'biu')}


def _scalar(dtype: DTypeSpec | None) -> bool:
    """Whether ``dtype`` marks one number (identity: ``np.dtype('f8') == float`` holds)."""
    return dtype is float or dtype is int


def _save_value(obj: object, name: str, dtype: DTypeSpec | None) -> np.ndarray:
    value = getattr(obj, name)
    if _scalar(dtype):
        arr = np.asarray(value, dtype=_SCALARS[dtype][0])
    else:
        arr = np.asarray(value) if dtype is None else np.asarray(value, dtype=dtype)
    if arr.dtype.hasobject:
        raise ModelError(f'{type(obj).__name__}.{name} is not a plain array')
    return arr


def _restored_value(arr: np.ndarray, dtype: DTypeSpec | None, what: str) -> Any:
    arr = np.asarray(arr)
    if dtype is None:
        return arr
    if _scalar(dtype):
        kinds = _SCALARS[dtype][1]
        if arr.shape != () or arr.dtype.kind not in kinds:
            raise ModelError(f'{what} must be one {dtype.__name__}, got shape {arr.shape} '
                             f'dtype {arr.dtype}')
        return dtype(arr)
    if not np.can_cast(arr.dtype, dtype, casting='same_kind'):
        raise ModelError(f'{what} has dtype {arr.dtype}, {np.dtype(dtype)} expected')
    return np.asarray(arr, dtype=dtype)


def state_arrays(obj: object, attrs: Sequence[str], prefix: str = '', *,
                 dtypes: Mapping[str, DTypeSpec] | None = None) -> dict[str, np.ndarray]:
    """The fitted attributes ``attrs`` of ``obj`` as plain arrays named ``prefix + attr``.

    Each attribute must be array-like with a numeric or string dtype. ``dtypes`` optionally
    gives the dtype each attribute is saved as (see :data:`DTypeSpec`); an attribute it does
    not name is saved as it is.
    """
    dtypes = dtypes or {}
    out = {}
    for name in attrs:
        if not hasattr(obj, name):
            raise ModelError(f'{type(obj).__name__} has no fitted attribute {name!r} to save')
        out[prefix + name] = _save_value(obj, name, dtypes.get(name))
    return out


def restore_state(obj: object, arrays: Mapping[str, np.ndarray], attrs: Sequence[str],
                  prefix: str = '', *, dtypes: Mapping[str, DTypeSpec] | None = None,
                  path: object = None) -> object:
    """Set the fitted attributes ``attrs`` of ``obj`` from :func:`state_arrays` output.

    ``dtypes`` as for :func:`state_arrays`: each named attribute is cast back to its dtype
    (a Python ``float`` / ``int`` from a 0-d array) and refused if the stored array can not
    hold it. A missing array is a :class:`~mhstp_ros.errors.ModelError` naming the array and
    the attribute (and ``path``, the file, if given): the arrays were written by other code,
    or are damaged. Returns ``obj``.
    """
    dtypes = dtypes or {}
    where = '' if path is None else f'{path}: '
    for name in attrs:
        key = prefix + name
        what = f'{where}array {key!r} ({type(obj).__name__}.{name})'
        if key not in arrays:
            raise ModelError(f'{where}model file lacks the array {key!r} '
                             f'({type(obj).__name__}.{name})')
        setattr(obj, name, _restored_value(arrays[key], dtypes.get(name), what))
    return obj


def dims(arr: object, ndim: int) -> tuple[int, ...]:
    """The shape of ``arr`` if it has ``ndim`` axes, else ``ndim`` times -1 (matches nothing).

    For :func:`check_shapes` specs that take a size from one array: ``k, d = dims(means, 2)``.
    """
    shape = np.shape(arr)
    return tuple(shape) if len(shape) == ndim else (-1,) * ndim


def _shape_text(shape: tuple[int, ...]) -> str:
    """``(3, ?)``: a shape with the sizes :func:`dims` could not tell shown as ``?``."""
    parts = ['?' if int(n) < 0 else str(int(n)) for n in shape]
    return f'({parts[0]},)' if len(parts) == 1 else f'({", ".join(parts)})'


def check_shapes(obj: object, what: str, expected: Mapping[str, tuple[int, ...]]) -> None:
    """Refuse fitted arrays of ``obj`` whose shapes differ from ``expected`` (name: shape).

    The :class:`~mhstp_ros.errors.ModelError` says ``'<what> arrays disagree'`` and lists
    every array of the wrong shape with the shape it should have (``?`` for a size taken
    from an array that has the wrong number of axes itself).
    """
    bad = [f'{name} has shape {np.shape(getattr(obj, name))}, expected {_shape_text(shape)}'
           for name, shape in expected.items()
           if np.shape(getattr(obj, name)) != tuple(shape)]
    if bad:
        raise ModelError(f'{what} arrays disagree: {"; ".join(bad)}')


class FittedArrays:
    """Mixin: ``to_arrays()`` / ``from_arrays(arrays, params)`` driven by ``FITTED``.

    A subclass sets ``FITTED`` (its learned attributes; the array names are the attribute
    names) and, for the attributes that are not float64 arrays, ``FITTED_DTYPES`` (a numpy
    dtype such as ``np.int64`` or ``np.str_``, or ``float`` / ``int`` for one number). Its
    constructor parameters come back from ``get_params()``-style ``params``; what only the
    fitted arrays together can tell goes in :meth:`_check_state`.
    """

    FITTED: ClassVar[tuple[str, ...]] = ()
    FITTED_DTYPES: ClassVar[Mapping[str, DTypeSpec]] = {}

    def __init_subclass__(cls, **kwargs) -> None:
        super().__init_subclass__(**kwargs)
        stray = set(cls.FITTED_DTYPES) - set(cls.FITTED)
        if stray or len(set(cls.FITTED)) != len(cls.FITTED):
            raise TypeError(f'{cls.__name__}: FITTED_DTYPES names {sorted(stray)} outside '
                            f'FITTED, or FITTED repeats a name: {cls.FITTED}')

    @classmethod
    def fitted_dtypes(cls) -> dict[str, DTypeSpec]:
        """The dtype of every fitted attribute (float64 unless ``FITTED_DTYPES`` says)."""
        return {name: cls.FITTED_DTYPES.get(name, np.float64) for name in cls.FITTED}

    def saved_fitted(self) -> tuple[str, ...]:
        """The attributes :meth:`to_arrays` writes (``FITTED``; a layout's subset)."""
        return tuple(self.FITTED)

    @classmethod
    def _names_in(cls, arrays: Mapping[str, np.ndarray]) -> tuple[str, ...]:
        """The attributes :meth:`from_arrays` restores from ``arrays`` (``FITTED``)."""
        return tuple(cls.FITTED)

    def to_arrays(self) -> dict[str, np.ndarray]:
        """The fitted state as plain arrays, one per :meth:`saved_fitted` attribute."""
        return state_arrays(self, self.saved_fitted(), dtypes=self.fitted_dtypes())

    @classmethod
    def from_arrays(cls, arrays: Mapping[str, np.ndarray], params: dict | None = None) -> Self:
        """A fitted estimator rebuilt from :meth:`to_arrays` output and its ``params``.

        Raises:
            ModelError: an array missing, not part of the state, of the wrong dtype, or
                inconsistent with the others (:meth:`_check_state`).
        """
        obj = cls(**(params or {}))
        names = cls._names_in(arrays)
        stray = sorted(set(arrays) - set(names))
        if stray:
            raise ModelError(f'arrays {stray} are not part of a fitted {cls.__name__} '
                             '(written by other code, or damaged; retrain the model)')
        restore_state(obj, arrays, names, dtypes=cls.fitted_dtypes())
        obj._check_state()
        return obj

    def _check_state(self) -> None:
        """Check restored arrays against each other; set what follows from them.

        Called by :meth:`from_arrays` after every ``FITTED`` attribute is set; raises
        :class:`~mhstp_ros.errors.ModelError`. Subclasses extend it (calling ``super()``).
        """
