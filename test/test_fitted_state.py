"""Declarative fitted state of the estimators (learn.fitted_state), on SYNTHETIC arrays.

Every estimator that lists its fitted attributes in ``FITTED`` must save exactly those,
restore them bit for bit through a model file, and refuse a damaged set of arrays with a
:class:`ModelError` naming what is wrong.
"""

import numpy as np
import pytest

from mhstp_ros.errors import ModelError
from mhstp_ros.features.frame_matching import FrameNBNNClassifier
from mhstp_ros.io import model_files as model_io
from mhstp_ros.learn.action_graph import ActionGraph
from mhstp_ros.learn.classifiers import CLASSIFIERS, make_classifier
from mhstp_ros.learn.fitted_state import FittedArrays, check_shapes, dims
from mhstp_ros.learn.neutral import NeutralPoseClassifier
from mhstp_ros.learn.reduction import make_reducer


def _blobs(n_per=12, k=3, d=12, seed=0):
    """SYNTHETIC: ``k`` Gaussian blobs of ``n_per`` rows in ``d`` dimensions."""
    rng = np.random.default_rng(seed)
    centres = 3.0 * rng.standard_normal((k, d))
    x = np.vstack([c + 0.5 * rng.standard_normal((n_per, d)) for c in centres])
    return x, np.repeat([f'c{i}' for i in range(k)], n_per)


def _classifier(name):
    x, y = _blobs()
    return make_classifier(name).fit(x, y)


def _reducer(name):
    x, y = _blobs()
    return make_reducer(name, 5).fit(x, y)


def _neutral():
    x, y = _blobs(n_per=40, k=2, d=15)
    return NeutralPoseClassifier(n_components=4, max_samples=200).fit(x, y == 'c0')


def _graph(cov='diag'):
    """SYNTHETIC: two actions visiting four 2-D poses in opposite orders."""
    rng = np.random.default_rng(0)
    centres = np.array([[0, 0], [4, 0], [4, 4], [0, 4]], dtype=float)
    xs, lengths, ys = [], [], []
    for label, order in (('cw', [0, 1, 2, 3]), ('ccw', [0, 3, 2, 1])):
        for _ in range(8):
            states = np.repeat(order, rng.integers(1, 3, size=4))
            xs.append(centres[states] + rng.normal(0, 0.15, (len(states), 2)))
            lengths.append(len(states))
            ys.append(label)
    return ActionGraph(4, covariance_type=cov, random_state=0).fit(
        np.concatenate(xs), lengths, ys)


def _frames():
    """SYNTHETIC frame-view rows: random joints at 4 instants, two classes."""
    rng = np.random.default_rng(1)
    x = rng.standard_normal((10, 4 * 60))
    return FrameNBNNClassifier(4, lag=1, n_components=6).fit(x, np.repeat(['a', 'b'], 5))


FITTED_ESTIMATORS = {
    **{f'classifier-{n}': (lambda n=n: _classifier(n)) for n in CLASSIFIERS},
    'reducer-ocl': lambda: _reducer('ocl'), 'reducer-pca': lambda: _reducer('pca'),
    'neutral': _neutral, 'graph-diag': _graph, 'graph-full': lambda: _graph('full'),
    'graph-spherical': lambda: _graph('spherical'), 'frames': _frames,
}


@pytest.fixture(scope='module', params=sorted(FITTED_ESTIMATORS))
def fitted(request):
    return FITTED_ESTIMATORS[request.param]()


def test_saves_exactly_the_listed_attributes_and_restores_them_through_a_file(fitted, tmp_path):
    arrays = fitted.to_arrays()
    assert sorted(arrays) == sorted(fitted.saved_fitted())
    assert set(fitted.saved_fitted()) <= set(type(fitted).FITTED)
    path = model_io.save_model(tmp_path / 'm.npz', arrays, {'kind': 'test-kind'})
    loaded, _ = model_io.load_model(path, 'test-kind')
    back = type(fitted).from_arrays(loaded, fitted.get_params())
    for name in fitted.saved_fitted():
        dtype = type(fitted).fitted_dtypes()[name]
        want, got = getattr(fitted, name), getattr(back, name)
        if dtype in (float, int):
            assert type(got) is dtype and got == want, name
        else:
            same = got.dtype.kind == 'U' if dtype is np.str_ else got.dtype == np.dtype(dtype)
            assert same, (name, got.dtype)
            np.testing.assert_array_equal(got, want, err_msg=name)
    assert back.n_features_in_ == fitted.n_features_in_


def test_restored_estimator_decides_as_the_fitted_one(fitted):
    back = type(fitted).from_arrays(fitted.to_arrays(), fitted.get_params())
    if isinstance(fitted, ActionGraph):
        x = fitted.means_[[0, 1, 2, 3, 3, 2]]
        np.testing.assert_array_equal(back.score(x), fitted.score(x))
        return
    x = np.random.default_rng(5).standard_normal((7, fitted.n_features_in_))
    out = 'transform' if hasattr(fitted, 'transform') else 'decision_function'
    np.testing.assert_array_equal(getattr(back, out)(x), getattr(fitted, out)(x))


def test_a_missing_or_stray_array_is_refused_by_name(fitted):
    arrays = fitted.to_arrays()
    for name in fitted.saved_fitted():
        with pytest.raises(ModelError, match=f"lacks the array '{name}'"):
            type(fitted).from_arrays({k: v for k, v in arrays.items() if k != name},
                                     fitted.get_params())
    with pytest.raises(ModelError, match=r"arrays \['stray'\] are not part of a fitted"):
        type(fitted).from_arrays({**arrays, 'stray': np.zeros(2)}, fitted.get_params())


def test_an_array_of_the_wrong_kind_or_shape_is_refused(fitted):
    arrays = fitted.to_arrays()
    params = fitted.get_params()
    floats = [n for n, d in type(fitted).fitted_dtypes().items()
              if d is np.float64 and n in arrays]
    cls = type(fitted)
    text = {**arrays, floats[0]: np.full(arrays[floats[0]].shape, 'x')}
    with pytest.raises(ModelError, match=f"'{floats[0]}'.*dtype <U1, float64 expected"):
        cls.from_arrays(text, params)
    # one row fewer in the last float array: it no longer fits the arrays it goes with
    with pytest.raises(ModelError, match='arrays disagree: .* has shape'):
        cls.from_arrays({**arrays, floats[-1]: arrays[floats[-1]][:-1]}, params)


def test_one_number_attributes_must_hold_one_number():
    clf = _classifier('cosine')
    arrays = clf.to_arrays()
    with pytest.raises(ModelError, match=r"'temperature_'.*must be one float, got shape \(3,\)"):
        type(clf).from_arrays({**arrays, 'temperature_': np.ones(3)}, clf.get_params())
    with pytest.raises(ModelError, match='temperature_ must be a finite float > 0'):
        type(clf).from_arrays({**arrays, 'temperature_': np.array(0.0)}, clf.get_params())
    knn = _classifier('knn')
    arrays = knn.to_arrays()
    with pytest.raises(ModelError, match=r"'train_index_'.*float64, int64 expected"):
        type(knn).from_arrays({**arrays, 'train_index_': arrays['train_index_'] + 0.5},
                              knn.get_params())


def test_neutral_search_results_survive_the_round_trip():
    clf = _neutral()
    back = NeutralPoseClassifier.from_arrays(clf.to_arrays(), clf.get_params())
    assert back.best_params_ == clf.best_params_ and back.cv_accuracy_ == clf.cv_accuracy_


def test_a_dtype_for_an_unlisted_attribute_is_a_programming_error():
    with pytest.raises(TypeError, match=r"FITTED_DTYPES names \['labels'\] outside FITTED"):
        type('Bad', (FittedArrays,), {'FITTED': ('labels_',), 'FITTED_DTYPES': {'labels': str}})


def test_check_shapes_lists_every_wrong_array():
    class _Obj:
        a_ = np.zeros((2, 3))
        b_ = np.zeros(4)
    k, d = dims(_Obj.a_, 2)
    assert (k, d) == (2, 3) and dims(_Obj.b_, 2) == (-1, -1)
    check_shapes(_Obj(), 'thing', {'a_': (k, d)})
    with pytest.raises(ModelError, match=r'thing arrays disagree: b_ has shape \(4,\), '
                                         r'expected \(2,\); a_ has shape \(2, 3\), '
                                         r'expected \(\?, \?\)'):
        check_shapes(_Obj(), 'thing', {'b_': (k,), 'a_': dims(_Obj.b_, 2)})
