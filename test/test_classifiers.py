"""Classifiers on SYNTHETIC arrays (conventions, the thesis rule, confidence)."""

import numpy as np
import pytest
from sklearn.utils.estimator_checks import parametrize_with_checks

from mhstp_ros.errors import ConfigError
from mhstp_ros.learn.classifiers import (
    CosineKNNClassifier,
    KernelSVMClassifier,
    LinearSVMClassifier,
    LocalMeanCosineClassifier,
    MeanCosineClassifier,
    fit_temperature,
    make_classifier,
)


def _blobs(n_per=15, k=4, d=20, seed=0, spread=0.4):
    rng = np.random.default_rng(seed)
    centres = rng.standard_normal((k, d))
    x = np.vstack([c + spread * rng.standard_normal((n_per, d)) for c in centres])
    y = np.repeat([f'class_{i}' for i in range(k)], n_per)
    return x, y


@parametrize_with_checks([MeanCosineClassifier(), CosineKNNClassifier(n_neighbors=3),
                          LocalMeanCosineClassifier(n_neighbors=2), LinearSVMClassifier(),
                          KernelSVMClassifier(max_landmarks=40)])
def test_sklearn_conventions(estimator, check):
    check(estimator)


def test_mean_cosine_is_mean_distance_to_all_training_samples():
    x, y = _blobs()
    clf = MeanCosineClassifier().fit(x, y)
    q = np.random.default_rng(5).standard_normal((9, 20))
    # Brute force thesis 4.2: mean cosine distance to every training sample of each class.
    def cos_dist(a, b):
        return 1 - a @ b / np.sqrt((a @ a) * (b @ b))
    brute = np.array([[np.mean([cos_dist(v, t) for t in x[y == c]]) for c in clf.classes_]
                      for v in q])
    np.testing.assert_allclose(1 - clf.decision_function(q), brute, atol=1e-12)
    np.testing.assert_array_equal(clf.predict(q), clf.classes_[np.argmin(brute, axis=1)])


def test_classes_sorted_and_accuracy_on_separable_data():
    x, y = _blobs()
    for name in ('cosine', 'knn', 'local', 'svm', 'rbf'):
        clf = make_classifier(name).fit(x[::-1], y[::-1])
        assert list(clf.classes_) == sorted(set(y))
        assert clf.score(x, y) > 0.95


def test_predict_proba_consistent_and_temperature_positive():
    x, y = _blobs(spread=1.5)
    for clf in (MeanCosineClassifier(), CosineKNNClassifier(3), LocalMeanCosineClassifier(),
                LinearSVMClassifier(), KernelSVMClassifier()):
        clf.fit(x, y)
        p = clf.predict_proba(x)
        np.testing.assert_allclose(p.sum(axis=1), 1.0)
        np.testing.assert_array_equal(clf.classes_[p.argmax(axis=1)], clf.predict(x))
        assert clf.temperature_ > 0


def test_confidence_higher_on_correct_than_wrong_predictions():
    x, y = _blobs(spread=2.0, n_per=40, seed=2)
    xt, yt = _blobs(spread=2.0, n_per=40, seed=2)[0][1::2], y[1::2]
    clf = MeanCosineClassifier().fit(x[::2], y[::2])
    p = clf.predict_proba(xt).max(axis=1)
    right = clf.predict(xt) == yt
    assert 0 < right.mean() < 1
    assert p[right].mean() > p[~right].mean()


def test_fit_temperature_recovers_generating_temperature():
    rng = np.random.default_rng(0)
    scores = rng.standard_normal((4000, 5))
    t_true = 0.5
    p = np.exp(scores / t_true)
    p /= p.sum(axis=1, keepdims=True)
    y = np.array([rng.choice(5, p=row) for row in p])
    assert abs(fit_temperature(scores, y) - t_true) < 0.05


def test_zero_vector_gets_zero_similarity():
    x, y = _blobs()
    clf = MeanCosineClassifier().fit(x, y)
    np.testing.assert_array_equal(clf.decision_function(np.zeros((1, 20))), 0.0)


@pytest.mark.parametrize('name', ['cosine', 'knn', 'local', 'svm'])
def test_arrays_round_trip(name):
    x, y = _blobs()
    clf = make_classifier(name).fit(x, y)
    again = type(clf).from_arrays(clf.to_arrays(), clf.get_params())
    np.testing.assert_array_equal(clf.predict_proba(x), again.predict_proba(x))
    np.testing.assert_array_equal(clf.predict(x), again.predict(x))


def test_unknown_classifier():
    with pytest.raises(ConfigError, match='unknown classifier'):
        make_classifier('forest')


def test_local_mean_spans_one_nn_and_thesis_rule():
    x, y = _blobs(spread=1.5, seed=4)
    q = np.random.default_rng(9).standard_normal((30, 20))
    big = LocalMeanCosineClassifier(n_neighbors=1000).fit(x, y)
    np.testing.assert_allclose(big.decision_function(q),
                               MeanCosineClassifier().fit(x, y).decision_function(q), atol=1e-12)
    one = LocalMeanCosineClassifier(n_neighbors=1).fit(x, y)
    np.testing.assert_array_equal(one.predict(q), CosineKNNClassifier(1).fit(x, y).predict(q))


def test_local_mean_beats_global_mean_on_multimodal_classes():
    # SYNTHETIC: each class is two far-apart clusters (two "styles" of one action).
    rng = np.random.default_rng(0)
    centres = rng.standard_normal((8, 30)) * 3
    x = np.vstack([c + 0.5 * rng.standard_normal((20, 30)) for c in centres])
    y = np.repeat(['a', 'b', 'c', 'd'], 40)          # class k = clusters 2k and 2k+1
    xt = np.vstack([c + 0.5 * rng.standard_normal((10, 30)) for c in centres])
    yt = np.repeat(['a', 'b', 'c', 'd'], 20)
    local = LocalMeanCosineClassifier(3).fit(x, y).score(xt, yt)
    assert local >= MeanCosineClassifier().fit(x, y).score(xt, yt)
    assert local > 0.95


def test_knn_with_as_many_neighbours_as_training_samples_is_a_majority_vote():
    # 3 samples of 'a', 2 of 'b'; a query next to 'b' with k = n_train: every training
    # sample votes, so 'a' wins (a cap at n_train - 1 would make it a 2-2 tie won by 'b').
    x = np.array([[1.0, 0.0], [0.9, 0.1], [0.8, 0.2], [0.0, 1.0], [0.1, 0.9]])
    y = np.array(['a', 'a', 'a', 'b', 'b'])
    q = np.array([[0.05, 1.0]])
    assert CosineKNNClassifier(n_neighbors=5).fit(x, y).predict(q)[0] == 'a'
    assert CosineKNNClassifier(n_neighbors=1).fit(x, y).predict(q)[0] == 'b'


def test_kernel_svm_is_a_kernel_machine_and_round_trips():
    # directions on a circle, labelled by quadrant parity (XOR): no linear rule separates
    # them, an RBF kernel on the unit rows does
    rng = np.random.default_rng(4)
    ang = rng.uniform(0, 2 * np.pi, 300)
    a = np.stack([np.cos(ang), np.sin(ang)], axis=1) * rng.uniform(0.5, 2, (300, 1))
    y = np.where(np.sign(a[:, 0]) == np.sign(a[:, 1]), 'same', 'diff')
    lin = LinearSVMClassifier(C=10).fit(a[:200], y[:200]).score(a[200:], y[200:])
    ker = KernelSVMClassifier(C=10, gamma=2.0).fit(a[:200], y[:200])
    assert lin < 0.75 and ker.score(a[200:], y[200:]) > 0.9
    # the map reproduces the kernel on the training span: phi(x) . phi(l) = k(x, l)
    phi_x, phi_l = ker._prep(a[200:]), ker._prep(ker.landmarks_)
    np.testing.assert_allclose(phi_x @ phi_l.T, ker._kernel(a[200:]), atol=1e-6)
    assert 'normalization_' not in ker.to_arrays()          # derived from the landmarks
    again = KernelSVMClassifier.from_arrays(ker.to_arrays(), ker.get_params())
    np.testing.assert_allclose(again.normalization_, ker.normalization_, rtol=1e-10,
                               atol=1e-10)
    np.testing.assert_array_equal(again.predict(a), ker.predict(a))
    np.testing.assert_allclose(again.predict_proba(a), ker.predict_proba(a))
    assert again.n_features_in_ == 2
    sub = KernelSVMClassifier(max_landmarks=10).fit(a, y)
    assert sub.landmarks_.shape == (10, 2) and sub.coef_.shape[1] == 10
    with pytest.raises(ConfigError, match='gamma'):
        KernelSVMClassifier(gamma=0).fit(a, y)


@pytest.mark.parametrize('name', ['cosine', 'knn', 'local', 'svm', 'rbf'])
def test_unchecked_scores_equal_the_validated_ones(name):
    from mhstp_ros.learn.classifiers import proba_unchecked, scores_unchecked
    x, y = _blobs()
    clf = make_classifier(name).fit(x, y)
    q = np.random.default_rng(7).standard_normal((6, x.shape[1]))
    np.testing.assert_allclose(scores_unchecked(clf, q), clf.class_scores(q), rtol=1e-12,
                               atol=1e-12)
    np.testing.assert_allclose(proba_unchecked(clf, q), clf.predict_proba(q), rtol=1e-12,
                               atol=1e-12)
    with pytest.raises(ConfigError, match='scores rows of 20 features, got shape'):
        scores_unchecked(clf, q[:, :5])
