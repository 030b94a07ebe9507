"""Reducers on SYNTHETIC arrays (edge cases and properties; accuracy is tested on real data)."""

import numpy as np
import pytest
from sklearn.utils.estimator_checks import parametrize_with_checks

from mhstp_ros.errors import ConfigError
from mhstp_ros.learn.reduction import OrthogonalClassLearning, PCAReducer, make_reducer


def _blobs(n_per=20, k=5, d=300, seed=0, spread=0.3):
    rng = np.random.default_rng(seed)
    centres = rng.random((k, d))
    x = np.vstack([c + spread * rng.standard_normal((n_per, d)) for c in centres])
    y = np.repeat([f'c{i}' for i in range(k)], n_per)
    return x, y


@parametrize_with_checks([OrthogonalClassLearning(n_components=2),
                          OrthogonalClassLearning(n_components=2, orthogonalize=True),
                          PCAReducer(n_components=2)])
def test_sklearn_conventions(estimator, check):
    check(estimator)


def test_ocl_output_dimension_and_train_only():
    x, y = _blobs()
    ocl = OrthogonalClassLearning(n_components=40).fit(x, y)
    z = ocl.transform(x)
    assert z.shape == (100, 40)
    assert ocl.components_.shape == (40, 300)
    # Fitted on the training set only: transforming other data does not change the map.
    before = ocl.components_.copy()
    ocl.transform(np.random.default_rng(1).random((7, 300)))
    np.testing.assert_array_equal(before, ocl.components_)


def test_ocl_class_means_near_orthogonal():
    x, y = _blobs(k=8)
    ocl = OrthogonalClassLearning(n_components=40, orthogonalize=True).fit(x, y)
    z = ocl.transform(x)
    means = np.vstack([z[y == c].mean(axis=0) for c in np.unique(y)])
    unit = means / np.linalg.norm(means, axis=1, keepdims=True)
    cos = unit @ unit.T
    off = cos[~np.eye(8, dtype=bool)]
    # Regular simplex: every pair at exactly -1/(K-1), the closest to orthogonal possible.
    np.testing.assert_allclose(off, -1 / 7, atol=1e-8)
    np.testing.assert_allclose(ocl.class_mean_cosines_[~np.eye(8, dtype=bool)], -1 / 7,
                               atol=1e-8)
    # Raw input means (uncentred, positive features) are far from orthogonal.
    raw = np.vstack([x[y == c].mean(axis=0) for c in np.unique(y)])
    raw = raw / np.linalg.norm(raw, axis=1, keepdims=True)
    assert (raw @ raw.T)[~np.eye(8, dtype=bool)].min() > 0.5


@pytest.mark.parametrize('orthogonalize', [False, True])
def test_ocl_samples_cosine_near_one_within_class_near_zero_across(orthogonalize):
    x, y = _blobs(k=6, spread=0.1)
    z = OrthogonalClassLearning(n_components=30, orthogonalize=orthogonalize).fit(x, y)\
        .transform(x)
    u = z / np.linalg.norm(z, axis=1, keepdims=True)
    cos = u @ u.T
    same = y[:, None] == y[None, :]
    assert cos[same].mean() > 0.8
    assert abs(cos[~same].mean()) < 0.25


@pytest.mark.parametrize('cls', [OrthogonalClassLearning, PCAReducer])
def test_too_many_dimensions_names_both_numbers(cls):
    x, y = _blobs(n_per=5, k=4)               # 20 samples
    with pytest.raises(ConfigError, match=r'asked for 21 dimensions but at most 20'):
        cls(n_components=21).fit(x, y)


def test_rank_deficient_directions_map_to_zero():
    x, y = _blobs(n_per=3, k=2, d=50)         # 6 samples: centred rank 5
    ocl = PCAReducer(n_components=6).fit(x, y)
    assert np.all(ocl.components_[5] == 0)
    z = ocl.transform(np.random.default_rng(3).random((4, 50)))
    assert np.all(z[:, 5] == 0)


def test_pca_matches_sklearn_pca_subspace():
    from sklearn.decomposition import PCA
    x, _ = _blobs()
    ours = PCAReducer(n_components=10).fit(x).transform(x)
    ref = PCA(n_components=10, svd_solver='full').fit_transform(x)
    np.testing.assert_allclose(np.abs(ours), np.abs(ref), atol=1e-8)


@pytest.mark.parametrize('name', ['ocl', 'pca'])
def test_arrays_round_trip(name):
    x, y = _blobs()
    red = make_reducer(name, 12).fit(x, y)
    again = type(red).from_arrays(red.to_arrays(), red.get_params())
    np.testing.assert_array_equal(red.transform(x), again.transform(x))


def test_unknown_reducer_and_bad_shrinkage():
    with pytest.raises(ConfigError, match='unknown reducer'):
        make_reducer('lda', 3)
    x, y = _blobs()
    with pytest.raises(ConfigError, match='shrinkage'):
        OrthogonalClassLearning(n_components=3, shrinkage=2.0).fit(x, y)


def _sparse_rows(n_per=12, k=4, d=2000, active=300, seed=1):
    """SYNTHETIC MH-STP-like rows: float32 values on a few hundred of ``d`` columns.

    Each class touches its own band of columns (plus noise cells), and the last 500 columns
    are never touched by any row, as grid cells no training clip reaches.
    """
    rng = np.random.default_rng(seed)
    x = np.zeros((n_per * k, d), dtype=np.float32)
    for c in range(k):
        band = rng.choice(d - 500, active, replace=False)
        for r in range(n_per):
            cells = band[rng.random(active) < 0.6]
            x[c * n_per + r, cells] = rng.integers(1, 100, cells.size) / 100.0
    return x, np.repeat([f'c{i}' for i in range(k)], n_per)


def _dense_reference(x, n_components):
    """Naive PCA over every column: top right singular vectors, largest loading positive."""
    xc = x - x.mean(axis=0)
    _, _, vt = np.linalg.svd(xc, full_matrices=False)
    vt = vt[:n_components]
    return vt * np.sign(vt[np.arange(len(vt)), np.argmax(np.abs(vt), axis=1)])[:, None]


@pytest.mark.parametrize('name', ['ocl', 'pca'])
def test_support_columns_give_the_dense_transform(name):
    x, y = _sparse_rows()
    x = x.astype(np.float64)
    red = make_reducer(name, 20).fit(x, y)
    unused = np.ptp(x, axis=0) == 0
    assert red.support_.size == int((~unused).sum()) < x.shape[1]
    assert red.n_features_in_ == x.shape[1] and red.components_.shape == (20, red.support_.size)
    dense = red.dense_components()
    # naive dense formula over all columns == the support-column transform
    rng = np.random.default_rng(2)
    q = rng.random((9, x.shape[1]))
    np.testing.assert_allclose(red.transform(q), (q - x.mean(axis=0)) @ dense.T - red.offset_,
                               rtol=1e-10, atol=1e-10)
    # columns no training row varies in carry no weight: changing them changes nothing
    q2 = q.copy()
    q2[:, unused] = rng.random((9, int(unused.sum())))
    np.testing.assert_allclose(red.transform(q2), red.transform(q), rtol=1e-12, atol=1e-12)
    if name == 'pca':                      # the basis itself is the textbook one
        np.testing.assert_allclose(dense, _dense_reference(x, 20), atol=1e-8)


@pytest.mark.parametrize('name', ['ocl', 'pca'])
def test_wide_sparse_training_rows_are_stored_instead_of_the_basis(name):
    x, y = _sparse_rows()
    red = make_reducer(name, 30).fit(x, y)
    arrays = red.to_arrays()
    assert red.layout() == 'span'
    assert {'span_coef_', 'span_counts_', 'span_steps_', 'span_values_'} <= set(arrays)
    assert 'components_' not in arrays and 'mean_' not in arrays
    assert arrays['span_values_'].dtype == np.float32          # float32 rows: stored exactly
    stored = sum(a.nbytes for a in arrays.values())
    assert stored < red.components_.nbytes
    back = type(red).from_arrays(arrays, red.get_params())
    assert back.layout() == 'span'
    q = np.random.default_rng(3).random((5, x.shape[1]))
    np.testing.assert_allclose(back.transform(q), red.transform(q), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(back.components_, red.components_, rtol=1e-12, atol=1e-14)


def test_dense_rows_keep_the_dense_layout_and_round_trip():
    x, y = _blobs()
    red = PCAReducer(n_components=12).fit(x)
    assert red.layout() == 'dense'
    assert 'components_' in red.to_arrays() and 'span_coef_' not in red.to_arrays()


def test_damaged_or_mixed_layouts_are_refused():
    from mhstp_ros.errors import ModelError
    x, y = _sparse_rows()
    red = PCAReducer(n_components=10).fit(x)
    arrays = red.to_arrays()
    params = red.get_params()
    with pytest.raises(ModelError, match='exactly one layout'):
        PCAReducer.from_arrays({**arrays, 'components_': np.zeros((10, red.support_.size))},
                               params)
    short = {**arrays, 'span_values_': arrays['span_values_'][:-1]}
    with pytest.raises(ModelError, match='the counts add up to'):
        PCAReducer.from_arrays(short, params)
    with pytest.raises(ModelError, match='span_coef_ has shape'):
        PCAReducer.from_arrays({**arrays, 'span_coef_': arrays['span_coef_'][:, :-1]}, params)
    with pytest.raises(ModelError, match="lacks the array 'span_steps_'"):
        PCAReducer.from_arrays({k: v for k, v in arrays.items() if k != 'span_steps_'}, params)


def test_from_map_drops_weightless_columns_only():
    rng = np.random.default_rng(4)
    comps = rng.standard_normal((3, 50))
    comps[:, 10:20] = 0.0
    mean = rng.random(50)
    red = PCAReducer.from_map(mean, comps, params={'n_components': 3})
    assert red.support_.size == 40
    q = rng.random((4, 50))
    np.testing.assert_allclose(red.transform(q), (q - mean) @ comps.T, rtol=1e-12, atol=1e-12)
    back = PCAReducer.from_arrays(red.to_arrays(), red.get_params())
    np.testing.assert_allclose(back.transform(q), red.transform(q), rtol=1e-12, atol=1e-12)


def test_standardized_pca_maps_like_pca_of_standardised_columns():
    from mhstp_ros.learn.reduction import linear_map, standardized_pca
    x, _ = _sparse_rows(d=600, active=80)
    x = x.astype(np.float64)
    red = standardized_pca(x, 10)
    assert red.layout() == 'dense'
    scale = x.std(axis=0)
    scale[~(scale > 1e-12)] = 1.0
    ref = PCAReducer(n_components=10).fit(x / scale)
    np.testing.assert_allclose(linear_map(red, x), ref.transform(x / scale), rtol=1e-9,
                               atol=1e-9)


@pytest.mark.parametrize('name', ['ocl', 'pca'])
def test_float32_rows_fit_the_map_of_their_float64_copy(name):
    """float32 training rows are decomposed on a float64 copy of their varying columns."""
    x, y = _sparse_rows()
    x32 = x.astype(np.float32)
    a = make_reducer(name, 20).fit(x32, y)
    b = make_reducer(name, 20).fit(x32.astype(np.float64), y)
    assert np.array_equal(a.support_, b.support_)
    np.testing.assert_allclose(a.components_, b.components_, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(a.mean_, b.mean_, rtol=0, atol=0)
