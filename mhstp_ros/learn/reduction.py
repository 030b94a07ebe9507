"""Dimensionality reduction of MH-STP feature vectors: orthogonal class learning and PCA.

An MH-STP of 10x10x10x3 cells is a 3000-dimensional, sparse vector while a training set
holds a few hundred samples, so the thesis (sections 2.9 and 4.2) maps it to about 40
dimensions with *orthogonal class learning* (OCL, Oliveira et al. 2012) before the cosine
classifier. The thesis gives OCL's properties but not its equations:

* it is fitted on training samples only and its output dimension is at most the number of
  training samples;
* after the mapping, samples of different classes are (close to) orthogonal, so cosine
  similarities come out near 1 (same class) or near 0 (different class).

:class:`OrthogonalClassLearning` realises exactly these properties with a linear map
``z = (x - mean) @ components_.T - offset_``, built in three steps:

1. **PCA onto the span of the centred training samples**: the top ``n_components``
   right singular vectors of the centred training matrix. Nothing outside that span can
   be learned from the training set, and its dimension is at most ``n_samples - 1``,
   which is where the "at most the number of training samples" bound comes from.
2. **Class whitening**: the within-class scatter in that subspace is shrunk towards a
   multiple of the identity (``shrinkage`` in [0, 1], the Ledoit-Wolf-like regulariser that
   keeps the inverse stable when a class has fewer samples than dimensions) and whitened,
   so within-class variation becomes isotropic; this is the LDA step and is what makes
   directions that separate classes dominate the angles the cosine classifier measures.
3. **Class-mean orthogonalisation** (optional, ``orthogonalize=True``): the class means
   (taken relative to the average class mean, which becomes the new origin) are mapped onto
   a *regular simplex* by equalising the singular values of the centred class-mean matrix
   and leaving its orthogonal complement untouched. ``K`` centred points can not be
   mutually orthogonal (they sum to zero); a regular simplex is the configuration closest
   to orthogonal, with pairwise cosine exactly ``-1 / (K - 1)``.

After steps 1-2 alone, *samples* of different classes are already close to orthogonal,
which is the property the thesis asks for. Step 3 makes the class *means* exactly
simplex-orthogonal but stretches weakly separating directions, which amplifies
within-class noise, so same-class samples become less alike. It is off by default;
docs/offline.md has the measurements behind that choice.

Steps 2 and 3 are linear, so the whole map is one ``(n_components, n_features)`` matrix: the
cost per sample is the ``N (2M - 1) + M`` operations of the thesis' section 5.2.4.3. Only
the columns with non-zero training variance (the *support*: MH-STP cells some training
sample touches) are kept, and a map learned from fewer samples than support columns can be
stored as those samples (sparse) and the coefficients that combine them
(:class:`_LinearReducer`).

:class:`PCAReducer` is plain PCA (step 1 alone), the thesis' alternative.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import ClassVar

import numpy as np
from sklearn.base import BaseEstimator, TransformerMixin
from sklearn.utils.multiclass import check_classification_targets
from sklearn.utils.validation import check_is_fitted, validate_data

from mhstp_ros.errors import ConfigError, ModelError
from mhstp_ros.learn.fitted_state import FittedArrays, check_shapes, dims
from mhstp_ros.learn.sparse_rows import pack_rows, unpack_rows

__all__ = ['OrthogonalClassLearning', 'PCAReducer', 'REDUCERS', 'make_reducer',
           'reducer_from_arrays', 'linear_map', 'standardized_pca', 'varying_columns']

_EPS = float(np.finfo(np.float64).eps)


def _live(values: np.ndarray, n: int, d: int) -> np.ndarray:
    """Which singular values, or eigenvalues of a Gram / scatter matrix, are above rounding.

    The threshold is ``numpy.linalg.matrix_rank``'s: ``eps * max(n, d)`` times the largest
    value. It is applied to the values as computed: to eigenvalues on the Gram path, since a
    null direction's eigenvalue is only known to about ``eps * max`` absolute (its square root
    is not, which would make the rank depend on the BLAS kernel), and to singular values on
    the SVD path.
    """
    top = float(values.max()) if values.size else 0.0
    if not top > 0:
        return np.zeros(values.shape, dtype=bool)
    return values > top * _EPS * max(n, d, 1)


def _check_n_components(n_components: object, n_samples: int, n_features: int,
                        what: str) -> int:
    """Validate ``n_components`` against the training set; clear error naming both numbers."""
    if isinstance(n_components, bool) or not isinstance(n_components, (int, np.integer)):
        raise ConfigError(f'{what}: n_components must be an integer, got {n_components!r}')
    n_components = int(n_components)
    if n_components < 1:
        raise ConfigError(f'{what}: n_components must be at least 1, got {n_components}')
    limit = min(n_samples, n_features)
    if n_components > limit:
        raise ConfigError(
            f'{what}: asked for {n_components} dimensions but at most {limit} are possible '
            f'with {n_samples} training samples of {n_features} feature(s) (the reduced '
            f'dimension can not exceed the number of training samples)')
    return n_components


def varying_columns(x: np.ndarray) -> np.ndarray:
    """Indices of the columns of ``x`` (n, D) that are not constant over its rows.

    A PCA's support: a constant column is zero once centred, so it has a zero loading in
    every direction and can be left out of the decomposition.
    """
    return np.flatnonzero(np.ptp(x, axis=0) != 0) if len(x) else np.arange(0)


def _pca_basis(x: np.ndarray, n_components: int, support: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
    """Mean, top principal directions (rows), singular values and span coefficients of ``x``.

    Computed on the ``support`` columns (:func:`varying_columns`) only, in float64, and
    returned on them: a constant column is zero once centred, so it adds nothing to the Gram
    matrix and has a zero loading in every direction. The training rows of MH-STPs are
    mostly cells no sample touches, so this is several times less work than the full
    width, and ``x`` may stay float32 (only the support columns are copied).

    Directions beyond the rank of the centred data carry no information about the training
    set; they are returned as zero rows so they map every sample to 0. The rank threshold is
    taken at the full width of ``x`` (:func:`_live`). The coefficients ``coef``
    (n_components, n_samples) give the directions as combinations of the centred training
    rows, ``vt = coef @ (x[:, support] - mean)``, on the Gram path (fewer samples than
    support columns); ``None`` on the SVD path.

    Returns:
        ``(mean (n_support,), vt (n_components, n_support), s (n_components,), coef)``.
    """
    n, d_full = x.shape
    xc = np.asarray(x[:, support], dtype=np.float64)
    mean = xc.mean(axis=0)
    xc -= mean
    d_in = xc.shape[1]
    coef = None
    if d_in == 0:
        # every column constant: no direction has data
        vt, s = np.zeros((n_components, 0)), np.zeros(n_components)
        return mean, vt, s, (np.zeros((n_components, n)) if n else None)
    if n < d_in:
        # n_samples << n_features (hundreds of MH-STPs of thousands of cells): the
        # eigendecomposition of the (n, n) Gram matrix gives the same top directions several
        # times faster than an SVD of the (n, D) matrix: v_i = xc^T u_i / s_i.
        evals, u = np.linalg.eigh(xc @ xc.T)
        order = np.argsort(evals)[::-1][:n_components]
        dead = ~_live(evals, n, d_full)[order]
        s = np.sqrt(np.clip(evals[order], 0.0, None))
        s[dead] = 0.0
        coef = u[:, order].T.copy()
        coef[~dead] /= s[~dead, None]
        coef[dead] = 0.0
        vt = coef @ xc
    else:
        _, s, vt = np.linalg.svd(xc, full_matrices=False)
        dead = ~_live(s, n, d_full)[:n_components]
        vt = vt[:n_components].copy()
        s = s[:n_components].copy()
        if vt.shape[0] < n_components:                  # fewer support columns than asked
            vt = np.vstack([vt, np.zeros((n_components - vt.shape[0], d_in))])
            s = np.concatenate([s, np.zeros(n_components - s.size)])
            dead = np.concatenate([dead, np.ones(n_components - dead.size, dtype=bool)])
    vt[dead] = 0.0
    s[dead] = 0.0
    # Deterministic sign: largest-magnitude loading of each direction positive.
    if vt.size:
        signs = np.sign(vt[np.arange(vt.shape[0]), np.argmax(np.abs(vt), axis=1)])
        signs[signs == 0] = 1.0
        vt *= signs[:, None]
        if coef is not None:
            coef *= signs[:, None]
    return mean, vt, s, coef


class _LinearReducer(FittedArrays, TransformerMixin, BaseEstimator):
    """Shared transform/serialisation of a fitted ``z = (x - mean) @ components.T - offset_``.

    Only the *support* columns enter the map: the columns with non-zero training variance
    (an MH-STP cell that no training sample touches has a zero column in every direction
    learned from the centred training rows, so dropping it changes no output).

    Fitted state: ``support_`` (n_support,) column indices into the ``n_features_in_``
    input columns, ``mean_`` (n_support,) the training mean of those columns,
    ``components_`` (n_components, n_support) the map on them and ``offset_``
    (n_components,). A map learned on fewer training rows than support columns (the Gram
    path of the PCA) also keeps the rows it is a combination of: ``span_coef_``
    (n_components, n_samples), ``span_counts_`` / ``span_steps_`` / ``span_values_`` (the
    training rows on the support columns, :mod:`mhstp_ros.learn.sparse_rows`), with
    ``components_ = span_coef_ @ (rows - mean_)`` and ``mean_`` the rows' mean; when those
    take fewer bytes than the dense map, a model file stores them instead of ``mean_`` and
    ``components_`` (:meth:`saved_fitted`), and the map is rebuilt from them on load.

    The choice compares uncompressed bytes: augmented training sets (several copies per
    clip) or dense views (trajectory, kinematics) keep the dense layout.
    """

    #: Arrays of every layout: the input width (one int), the support as a packed bit mask
    #: over the input columns, the offset.
    COMMON: ClassVar[tuple[str, ...]] = ('n_features_in_', 'support_mask_', 'offset_')
    #: The two ways of storing the map on the support: dense, or as training rows.
    LAYOUTS: ClassVar[dict[str, tuple[str, ...]]] = {
        'dense': ('mean_', 'components_'),
        'span': ('span_coef_', 'span_counts_', 'span_steps_', 'span_values_'),
    }
    FITTED = ('n_features_in_', 'support_mask_', 'offset_', 'mean_', 'components_',
              'span_coef_', 'span_counts_', 'span_steps_', 'span_values_')
    #: ``span_steps_`` and ``span_values_`` are written as they are: uint16 steps unless one
    #: does not fit, float32 values when that holds the rows exactly.
    FITTED_DTYPES = {'n_features_in_': int, 'support_mask_': np.uint8,
                     'span_counts_': np.int64, 'span_steps_': None, 'span_values_': None}

    def transform(self, X) -> np.ndarray:
        """Map ``X`` (n_samples, n_features) to (n_samples, n_components) float64."""
        check_is_fitted(self, 'components_')
        X = validate_data(self, X, reset=False, dtype=np.float64)
        return linear_map(self, X)

    def _set_map(self, mean: np.ndarray, components: np.ndarray, x: np.ndarray,
                 coef: np.ndarray | None, support: np.ndarray) -> None:
        """Keep a map fitted on the ``support`` columns of ``x``; its span if it is smaller.

        ``mean`` (n_support,) and ``components`` (d, n_support) are given on the support.
        """
        self.n_features_in_ = x.shape[1]
        self.support_ = support
        self.support_mask_ = np.packbits(_column_mask(support, x.shape[1]))
        self.drop_span()
        self.mean_ = mean
        self.components_ = components
        self._columns = _columns(support, x.shape[1])
        if coef is not None:
            # cheapest possible span (uint16 steps, float32 values) first: packing costs a
            # pass over the rows, skipped when even that can not beat the dense map
            nnz = int(np.count_nonzero(x[:, support]))
            if coef.nbytes + 8 * len(x) + 6 * nnz >= self.components_.nbytes:
                return
            packed = pack_rows(x, support)
            if coef.nbytes + sum(a.nbytes for a in packed) < self.components_.nbytes:
                self.span_coef_ = coef
                self.span_counts_, self.span_steps_, self.span_values_ = packed

    def drop_span(self) -> None:
        """Forget the training rows: the map is stored dense (e.g. after rescaling it)."""
        for name in self.LAYOUTS['span']:
            self.__dict__.pop(name, None)

    def _map_from_span(self) -> None:
        """``mean_`` and ``components_`` from the stored training rows (on load).

        The same map as the fit's up to rounding: ``components_`` is the combination
        ``span_coef_`` of the centred rows by construction (:func:`_pca_basis`).
        """
        n_support = self.support_.size
        rows = unpack_rows(self.span_counts_, self.span_steps_, self.span_values_, n_support,
                           f'{type(self).__name__} span rows')
        coef = np.asarray(self.span_coef_, dtype=np.float64)
        if coef.ndim != 2 or coef.shape[1] != rows.shape[0]:
            raise ModelError(f'reducer arrays disagree: span_coef_ has shape {coef.shape}, '
                             f'expected (?, {rows.shape[0]})')
        self.mean_ = np.asarray(rows.mean(axis=0)).ravel()
        self.components_ = np.asarray(rows.T @ coef.T).T - np.outer(coef.sum(axis=1),
                                                                      self.mean_)
        self._columns = _columns(self.support_, self.n_features_in_)

    def layout(self) -> str:
        """``'span'`` when the map is kept as training rows, else ``'dense'``."""
        return 'span' if hasattr(self, 'span_coef_') else 'dense'

    def saved_fitted(self) -> tuple[str, ...]:
        """:attr:`COMMON`, the arrays of :meth:`layout`, then the subclass's own."""
        return self._layout_names(self.layout())

    @classmethod
    def _layout_names(cls, layout: str) -> tuple[str, ...]:
        mapped = {*cls.COMMON, *(n for names in cls.LAYOUTS.values() for n in names)}
        return (*cls.COMMON, *cls.LAYOUTS[layout], *(n for n in cls.FITTED if n not in mapped))

    @classmethod
    def _names_in(cls, arrays: Mapping[str, np.ndarray]) -> tuple[str, ...]:
        """The names of the one layout ``arrays`` hold; neither or both is refused."""
        found = [k for k, names in cls.LAYOUTS.items() if set(names) & set(arrays)]
        if len(found) != 1:
            raise ModelError(f'{cls.__name__} arrays must hold exactly one layout of the map '
                             f'({" or ".join(map(str, cls.LAYOUTS.values()))}), found '
                             f'{sorted(arrays)}')
        return cls._layout_names(found[0])

    @classmethod
    def from_map(cls, mean: np.ndarray, components: np.ndarray,
                 offset: np.ndarray | None = None, params: dict | None = None):
        """A fitted reducer of the dense map ``mean`` (D,), ``components`` (d, D).

        Columns where every component is zero are left out of the support (exactly the
        same outputs). For maps learned elsewhere (e.g. a PCA of stream windows).
        """
        mean = np.asarray(mean, dtype=np.float64)
        components = np.asarray(components, dtype=np.float64)
        d, n_in = dims(components, 2)
        if mean.shape != (n_in,) or d < 0:
            raise ModelError(f'from_map: mean {mean.shape} and components '
                             f'{components.shape} disagree')
        obj = cls(**(params or {}))
        support = np.flatnonzero(np.any(components != 0, axis=0))
        obj.n_features_in_ = n_in
        obj.support_ = support
        obj.support_mask_ = np.packbits(_column_mask(support, n_in))
        obj.mean_, obj.components_ = mean[support], components[:, support]
        obj.offset_ = np.zeros(d) if offset is None else np.asarray(offset, np.float64)
        obj._check_state()
        return obj

    def dense_components(self) -> np.ndarray:
        """The map over all ``n_features_in_`` columns, (n_components, n_features_in_)."""
        out = np.zeros((self.components_.shape[0], self.n_features_in_))
        out[:, self.support_] = self.components_
        return out

    def _check_state(self) -> None:
        """Support inside the input width; a mean per support column; an offset per row."""
        n_in = int(self.n_features_in_)
        if n_in < 0:
            raise ModelError(f'reducer arrays: n_features_in_ must be >= 0, got {n_in}')
        check_shapes(self, 'reducer', {'support_mask_': ((n_in + 7) // 8,)})
        self.support_ = np.flatnonzero(np.unpackbits(self.support_mask_, count=n_in))
        if self.layout() == 'span':
            self._map_from_span()
        d = dims(self.components_, 2)[0]
        check_shapes(self, 'reducer', {'mean_': (self.support_.size,),
                                       'components_': (d, self.support_.size),
                                       'offset_': (d,)})
        self._columns = _columns(self.support_, n_in)
        self.n_components_ = d


def _column_mask(support: np.ndarray, n_cols: int) -> np.ndarray:
    mask = np.zeros(n_cols, dtype=bool)
    mask[support] = True
    return mask


def _columns(support: np.ndarray, n_cols: int) -> np.ndarray | slice:
    """The index that selects the support columns of a row (a slice when it is all)."""
    return slice(None) if support.size == n_cols else support


class OrthogonalClassLearning(_LinearReducer):
    """Orthogonal class learning: PCA span, class whitening (, simplex class means).

    See the module docstring for the construction and why.

    Args:
        n_components: output dimension; at most the number of training samples (and the
            number of features); the thesis uses 40.
        shrinkage: in [0, 1]; weight of the identity in the within-class scatter before
            whitening (0 = plain LDA whitening, 1 = no whitening, only the simplex step).
        orthogonalize: apply step 3 (map the class means to a regular simplex); off by
            default, see the module docstring.

    Attributes:
        mean_: (n_features,) training mean.
        components_: (n_components, n_features) the linear map.
        offset_: (n_components,) subtracted after the map (the new origin).
        classes_: the training labels, sorted.
    """

    FITTED = (*_LinearReducer.FITTED, 'classes_')
    FITTED_DTYPES = {**_LinearReducer.FITTED_DTYPES, 'classes_': np.str_}

    def __init__(self, n_components: int = 40, *, shrinkage: float = 0.5,
                 orthogonalize: bool = False):
        self.n_components = n_components
        self.shrinkage = shrinkage
        self.orthogonalize = orthogonalize

    def fit(self, X, y) -> OrthogonalClassLearning:
        """Learn the map from training features ``X`` (n, D) and labels ``y`` (n,)."""
        X, y = validate_data(self, X, y, dtype=(np.float64, np.float32), y_numeric=False)
        check_classification_targets(y)
        if not 0.0 <= float(self.shrinkage) <= 1.0:
            raise ConfigError(f'OCL: shrinkage must be in [0, 1], got {self.shrinkage!r}')
        n, d_in = X.shape
        d = _check_n_components(self.n_components, n, d_in, 'OCL')
        self.classes_, yi = np.unique(y, return_inverse=True)
        k = self.classes_.size

        support = varying_columns(X)
        mean, vt, _, coef = _pca_basis(X, d, support)
        z = (np.asarray(X[:, support], dtype=np.float64) - mean) @ vt.T   # PCA coordinates
        live = np.any(vt != 0, axis=1)                             # directions with data

        # Step 2: shrunk within-class whitening (symmetric inverse square root).
        means = np.zeros((k, d))
        np.add.at(means, yi, z)
        counts = np.bincount(yi, minlength=k).astype(np.float64)
        means /= counts[:, None]
        resid = z - means[yi]
        sw = resid.T @ resid / n
        scale = np.trace(sw) / max(int(live.sum()), 1)
        if not scale > 0:
            scale = 1.0
        a = float(self.shrinkage)
        sw = (1.0 - a) * sw + a * scale * np.diag(live.astype(np.float64))
        evals, evecs = np.linalg.eigh(sw)
        ok = _live(evals, n, d)
        inv_sqrt = np.zeros_like(evals)
        inv_sqrt[ok] = 1.0 / np.sqrt(evals[ok] / scale)             # keep overall scale
        whiten = (evecs * inv_sqrt) @ evecs.T                         # (d, d) symmetric
        zw = z @ whiten
        means_w = means @ whiten

        # Step 3: class means onto a regular simplex around their average.
        origin = means_w.mean(axis=0)
        transform = np.eye(d)
        if self.orthogonalize and k > 1:
            centred = means_w - origin
            _, sv, qt = np.linalg.svd(centred, full_matrices=False)
            keep = _live(sv, k, d)
            sv, qt = sv[keep], qt[keep]
            if sv.size:
                target = np.sqrt(np.mean(sv ** 2))                  # keep the mean norm
                transform = np.eye(d) + qt.T @ np.diag(target / sv - 1.0) @ qt
        mix = (whiten @ transform).T                                  # (d, d)
        self.offset_ = origin @ transform
        self._set_map(mean, mix @ vt, X, None if coef is None else mix @ coef, support)
        self.n_components_ = d
        # Diagnostics: the cosine between centred class means after the map.
        mz = (means_w - origin) @ transform
        norms = np.linalg.norm(mz, axis=1)
        norms[norms == 0] = 1.0
        self.class_mean_cosines_ = (mz / norms[:, None]) @ (mz / norms[:, None]).T
        del zw
        return self

    def __sklearn_tags__(self):  # noqa: D105
        tags = super().__sklearn_tags__()
        tags.target_tags.required = True
        return tags


class PCAReducer(_LinearReducer):
    """Plain PCA onto the top ``n_components`` directions of the centred training samples.

    ``y`` is accepted and ignored so both reducers are interchangeable in a pipeline.
    """

    def __init__(self, n_components: int = 40, *, whiten: bool = False):
        self.n_components = n_components
        self.whiten = whiten

    def fit(self, X, y=None) -> PCAReducer:
        """Learn the principal directions of ``X`` (n, D)."""
        X = validate_data(self, X, dtype=(np.float64, np.float32))
        n, d_in = X.shape
        d = _check_n_components(self.n_components, n, d_in, 'PCA')
        support = varying_columns(X)
        mean, vt, s, coef = _pca_basis(X, d, support)
        if self.whiten:
            std = s / np.sqrt(max(n - 1, 1))
            inv = np.zeros_like(std)
            inv[std > 0] = 1.0 / std[std > 0]
            vt = vt * inv[:, None]
            coef = None if coef is None else coef * inv[:, None]
        self.offset_ = np.zeros(d)
        self._set_map(mean, vt, X, coef, support)
        self.n_components_ = d
        self.explained_variance_ = s ** 2 / max(n - 1, 1)
        return self


#: Reducer names accepted on the command line and in model files.
REDUCERS: dict[str, type[_LinearReducer]] = {
    'ocl': OrthogonalClassLearning,
    'pca': PCAReducer,
}


def standardized_pca(x: np.ndarray, n_components: int) -> PCAReducer:
    """PCA of the standardised columns of ``x``, as one fitted :class:`PCAReducer`.

    For views whose columns have unrelated units (covariance ratios, log energies,
    distances in metres: :mod:`mhstp_ros.features.kinematics`): every column is scaled to unit
    variance over the training rows (a constant column keeps scale 1), then PCA. The scaling
    is folded into the reducer (``components_ / scale``), so it maps, saves and loads like any
    other PCA reducer: ``(x - mean_) @ components_.T = ((x - mean_) / scale) @ vt.T``.
    """
    x = np.asarray(x, dtype=np.float64)
    scale = x.std(axis=0)
    scale[~(scale > 1e-12)] = 1.0
    red = PCAReducer(n_components).fit(x / scale)
    red.drop_span()
    red.mean_ = red.mean_ * scale[red.support_]
    red.components_ = red.components_ / scale[red.support_]
    return red


def linear_map(reducer: _LinearReducer, x: np.ndarray) -> np.ndarray:
    """``reducer.transform(x)`` without scikit-learn's per-call validation (hot paths).

    The same arithmetic as :meth:`_LinearReducer.transform`, on the support columns only;
    the caller guarantees a fitted reducer and rows of the right width.
    """
    return (x[:, reducer._columns] - reducer.mean_) @ reducer.components_.T - reducer.offset_


def make_reducer(name: str, n_components: int, **params) -> _LinearReducer:
    """A fresh reducer by name (``'ocl'`` or ``'pca'``)."""
    try:
        cls = REDUCERS[name]
    except KeyError:
        raise ConfigError(
            f'unknown reducer {name!r}; choose one of {", ".join(REDUCERS)}') from None
    return cls(n_components=n_components, **params)


def reducer_from_arrays(name: str, arrays: dict[str, np.ndarray],
                        params: dict | None = None) -> _LinearReducer:
    """Rebuild a fitted reducer by name from its ``to_arrays()`` and ``get_params()``."""
    try:
        cls = REDUCERS[name]
    except KeyError:
        raise ModelError(f'model names unknown reducer {name!r}') from None
    return cls.from_arrays(arrays, params)
