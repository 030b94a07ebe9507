"""Model file round trip and refusals (SYNTHETIC arrays)."""

import json
import zipfile

import numpy as np
import pytest

from mhstp_ros.errors import ModelError
from mhstp_ros.io import model_files as model_io


def _save(tmp_path, **meta):
    arrays = {'w': np.arange(6, dtype=np.float32).reshape(2, 3), 'labels': np.array(['a', 'b'])}
    meta = {'kind': 'test-kind', 'grid': [10, 10, 10, 3], 'joints': ['hip_center'], **meta}
    return model_io.save_model(tmp_path / 'm.npz', arrays, meta), arrays


def test_round_trip(tmp_path):
    path, arrays = _save(tmp_path, extra={'x': (1, 2)})
    got, meta = model_io.load_model(path, 'test-kind', expect={'grid': (10, 10, 10, 3)})
    assert set(got) == set(arrays)
    np.testing.assert_array_equal(got['w'], arrays['w'])
    assert got['w'].dtype == np.float32
    assert list(got['labels']) == ['a', 'b']
    assert meta['schema_version'] == model_io.SCHEMA_VERSION
    assert meta['extra'] == {'x': [1, 2]}


def test_suffix_added(tmp_path):
    path = model_io.save_model(tmp_path / 'model', {'a': np.zeros(2)}, {'kind': 'k'})
    assert path.name == 'model.npz' and path.is_file()


def test_refuses_wrong_kind(tmp_path):
    path, _ = _save(tmp_path)
    with pytest.raises(ModelError, match="holds a 'test-kind' model, but a 'other' model"):
        model_io.load_model(path, 'other')


@pytest.mark.parametrize('key,value', [('grid', [20, 20, 20, 3]), ('joints', ['head'])])
def test_refuses_mismatching_layout(tmp_path, key, value):
    path, _ = _save(tmp_path)
    with pytest.raises(ModelError, match=f'built with {key}='):
        model_io.load_model(path, 'test-kind', expect={key: value})


def test_refuses_missing_expected_field(tmp_path):
    path, _ = _save(tmp_path)
    with pytest.raises(ModelError, match="lacks 'bones'"):
        model_io.load_model(path, 'test-kind', expect={'bones': [1]})


def _rewrite_meta(path, **changes):
    with np.load(path, allow_pickle=False) as npz:
        data = {k: npz[k] for k in npz.files}
    meta = json.loads(str(data['__meta__']))
    meta.update(changes)
    data['__meta__'] = np.array(json.dumps(meta))
    np.savez(path, **data)


def test_refuses_future_schema_version(tmp_path):
    path, _ = _save(tmp_path)
    _rewrite_meta(path, schema_version=model_io.SCHEMA_VERSION + 1)
    with pytest.raises(ModelError, match='newer than this mhstp_ros reads'):
        model_io.load_model(path, 'test-kind')


def test_refuses_missing_schema_version(tmp_path):
    path, _ = _save(tmp_path)
    _rewrite_meta(path, schema_version='1')
    with pytest.raises(ModelError, match='no integer schema_version'):
        model_io.load_model(path, 'test-kind')


def test_refuses_corrupted_file(tmp_path):
    path, _ = _save(tmp_path)
    raw = path.read_bytes()
    path.write_bytes(raw[: len(raw) // 2])
    with pytest.raises(ModelError, match='corrupt'):
        model_io.load_model(path, 'test-kind')
    path.write_bytes(b'not a zip at all')
    with pytest.raises(ModelError, match='m.npz'):
        model_io.load_model(path, 'test-kind')


def test_refuses_object_arrays(tmp_path):
    path = tmp_path / 'evil.npz'
    meta = np.array(json.dumps({'kind': 'test-kind', 'schema_version': 1}))
    np.savez(path, __meta__=meta, payload=np.array([{'a': 1}, None], dtype=object))
    with pytest.raises(ModelError, match='object'):
        model_io.load_model(path, 'test-kind')


def test_save_refuses_object_arrays_and_bad_meta(tmp_path):
    with pytest.raises(ModelError, match='dtype object'):
        model_io.save_model(tmp_path / 'x.npz', {'a': np.array([None])}, {'kind': 'k'})
    with pytest.raises(ModelError, match='kind'):
        model_io.save_model(tmp_path / 'x.npz', {}, {})
    with pytest.raises(ModelError, match='not plain JSON'):
        model_io.save_model(tmp_path / 'x.npz', {}, {'kind': 'k', 'f': object()})


def test_refuses_missing_file_and_foreign_npz(tmp_path):
    with pytest.raises(ModelError, match='not found'):
        model_io.load_model(tmp_path / 'nope.npz', 'k')
    np.savez(tmp_path / 'plain.npz', a=np.zeros(3))
    with pytest.raises(ModelError, match='no metadata'):
        model_io.load_model(tmp_path / 'plain.npz', 'k')
    assert zipfile.is_zipfile(tmp_path / 'plain.npz')


def test_refuses_plain_npy_file(tmp_path):
    # Regression: np.load returns an ndarray for a .npy file; that used to escape as a
    # TypeError traceback ("does not support the context manager protocol").
    path = tmp_path / 'm.npz'
    with open(path, 'wb') as fh:
        np.save(fh, np.zeros(3))
    with pytest.raises(ModelError, match='single .npy array'):
        model_io.load_model(path, 'k')


def _offline_model(tmp_path):
    """A tiny fitted OfflineRecognizer on SYNTHETIC features, saved; returns (arrays, meta)."""
    from mhstp_ros.features.featurizer import MHSTPFeaturizer
    from mhstp_ros.offline.recognizer import MODEL_KIND, OfflineRecognizer
    rng = np.random.default_rng(0)
    rec = OfflineRecognizer(n_components=5)
    rec.featurizer_ = MHSTPFeaturizer().fit([])
    rec.featurizer_.bone_lengths_ = np.full(19, 0.2)
    rec.fit_features(rng.random((30, 3000)), np.array(['a', 'b', 'c'] * 10))
    path = rec.save(tmp_path / 'ok.npz')
    return model_io.load_model(path, MODEL_KIND)


@pytest.mark.parametrize('change', ['params', 'temperature', 'bones', 'cells'])
def test_offline_load_malformed_model_is_one_model_error(tmp_path, change):
    # Regression: unknown estimator parameters or wrongly shaped arrays in a model file
    # escaped OfflineRecognizer.load as TypeError tracebacks (or, for bone_lengths, were
    # accepted and failed only later without naming the file).
    from mhstp_ros.offline.recognizer import OfflineRecognizer
    arrays, meta = _offline_model(tmp_path)
    if change == 'params':
        meta['reducer_params'] = {'bogus': 1}
    elif change == 'temperature':
        arrays['classifier_temperature_'] = np.zeros(3)
    elif change == 'cells':
        meta['mhstp_config']['cells'] = 'ten'
    else:
        arrays['bone_lengths_'] = np.zeros(3)
    bad = model_io.save_model(tmp_path / 'bad.npz', arrays, meta)
    with pytest.raises(ModelError, match='bad.npz'):
        OfflineRecognizer.load(bad)
    # the unmodified model still loads
    assert OfflineRecognizer.load(tmp_path / 'ok.npz').classes_.tolist() == ['a', 'b', 'c']


@pytest.mark.parametrize('old', range(1, model_io.MIN_SCHEMA_VERSION))
def test_old_schema_files_are_refused_with_a_retrain_hint(tmp_path, old):
    path = model_io.save_model(tmp_path / 'm.npz', {'a': np.zeros(2)}, {'kind': 'test-kind'})
    _rewrite_meta(path, schema_version=old)
    with pytest.raises(ModelError, match=rf'schema version {old} is no longer read.*mhstp train'):
        model_io.load_model(path, 'test-kind')


class _Fitted:
    FITTED = ('means_', 'labels_')


def test_declarative_state_round_trip(tmp_path):
    obj = _Fitted()
    obj.means_ = np.arange(6.0).reshape(2, 3)
    obj.labels_ = np.array(['a', 'b'])
    arrays = model_io.state_arrays(obj, _Fitted.FITTED, prefix='graph_')
    assert sorted(arrays) == ['graph_labels_', 'graph_means_']
    path = model_io.save_model(tmp_path / 'm.npz', arrays, {'kind': 'test-kind'})
    loaded, _ = model_io.load_model(path, 'test-kind')
    again = model_io.restore_state(_Fitted(), loaded, _Fitted.FITTED, prefix='graph_')
    np.testing.assert_array_equal(again.means_, obj.means_)
    np.testing.assert_array_equal(again.labels_, obj.labels_)
    del loaded['graph_means_']
    with pytest.raises(ModelError, match="lacks the array 'graph_means_'"):
        model_io.restore_state(_Fitted(), loaded, _Fitted.FITTED, prefix='graph_', path=path)


def test_state_of_an_unfitted_object_is_refused():
    with pytest.raises(ModelError, match="no fitted attribute 'means_'"):
        model_io.state_arrays(_Fitted(), _Fitted.FITTED)


def _wide_offline_model():
    """An OfflineRecognizer fitted on SYNTHETIC sparse rows: 40 rows of 3000 grid cells."""
    from mhstp_ros.features.featurizer import MHSTPFeaturizer
    from mhstp_ros.offline.recognizer import OfflineRecognizer
    rng = np.random.default_rng(1)
    x = np.where(rng.random((40, 3000)) < 0.05, rng.integers(1, 50, (40, 3000)) / 50.0, 0.0)
    x[:, 2000:] = 0.0                                   # cells no training row touches
    y = np.array(['a', 'b', 'c', 'd'] * 10)
    rec = OfflineRecognizer(reducer='pca', n_components=20, classifier='rbf')
    rec.featurizer_ = MHSTPFeaturizer().fit([])
    rec.featurizer_.bone_lengths_ = np.full(19, 0.2)
    return rec.fit_features(x.astype(np.float32), y), x


def test_offline_model_with_training_rows_round_trips_with_the_same_decisions(tmp_path):
    from mhstp_ros.offline.recognizer import MODEL_KIND, OfflineRecognizer
    rec, x = _wide_offline_model()
    path = rec.save(tmp_path / 'wide.npz')
    arrays, _ = model_io.load_model(path, MODEL_KIND)
    assert 'reducer_span_values_' in arrays and 'reducer_components_' not in arrays
    assert 'classifier_normalization_' not in arrays
    back = OfflineRecognizer.load(path)
    q = np.vstack([x[:10], np.random.default_rng(2).random((5, 3000))])
    np.testing.assert_allclose(back.predict_proba_features(q), rec.predict_proba_features(q),
                               rtol=1e-9, atol=1e-12)
    np.testing.assert_array_equal(back.predict_features(q), rec.predict_features(q))


def test_offline_model_of_an_old_schema_is_refused_with_a_retrain_hint(tmp_path):
    from mhstp_ros.offline.recognizer import OfflineRecognizer
    rec, _ = _wide_offline_model()
    path = rec.save(tmp_path / 'wide.npz')
    _rewrite_meta(path, schema_version=2)
    with pytest.raises(ModelError, match=r'wide.npz: schema version 2 is no longer read '
                                         r'.*retrain the model with `mhstp train`'):
        OfflineRecognizer.load(path)
