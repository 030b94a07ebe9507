"""Offline evaluation jobs: parallel splits, the feature cache, uncalibrated fits, --labels-only.

Real data: a KARD slice (3 actions x 4 subjects x 3 repetitions = 36 clips), leave one
subject out (4 splits). Every check compares two ways of computing the same thing (serial
and parallel, cached and per split, calibrated and not), never a stored figure.
"""

from dataclasses import replace

import numpy as np
import pytest

from mhstp_ros.core.normalization import Normalization
from mhstp_ros.core.skeleton import Dataset
from mhstp_ros.errors import ConfigError
from mhstp_ros.evaluation import offline as ev
from mhstp_ros.evaluation.split_runs import (
    FeatureCache,
    check_jobs,
    core_jobs,
    default_jobs,
    learns_from_training,
    run_jobs,
)
from mhstp_ros.evaluation.splits import leave_one_subject_out
from mhstp_ros.offline.config import PRESETS, OfflineConfig
from mhstp_ros.offline.recognizer import OfflineRecognizer

pytestmark = pytest.mark.dataset

LABELS = ('bend', 'hand_clap', 'two_hand_wave')
SUBJECTS = ('1', '2', '3', '4')


@pytest.fixture(scope='module')
def kard_slice(datasets):
    from mhstp_ros.io.datasets import load_dataset
    kard = load_dataset(f'kard:{datasets / "KARD"}')
    samples = [s for s in kard.samples if s.label in LABELS and s.subject in SUBJECTS]
    assert len(samples) == 36
    return Dataset('kard', samples)


#: The thesis settings with a reduced dimension the 27 training clips of a split allow.
THESIS = replace(PRESETS['thesis'], reduction=replace(PRESETS['thesis'].reduction,
                                                      n_components=20))


def _thesis_size_config(**sections) -> OfflineConfig:
    """:data:`THESIS` with fixed (thesis Table 7) bone lengths: nothing is learned."""
    grid = replace(THESIS.grid, normalization=Normalization(size='thesis'))
    return replace(THESIS, grid=grid, **sections)


def _same(a, b) -> None:
    for ca, cb in zip(a, b, strict=True):
        assert ca.accuracies == cb.accuracies
        assert ca.split_names == cb.split_names
        np.testing.assert_array_equal(ca.confusion, cb.confusion)


def test_parallel_splits_give_the_serial_results(kard_slice):
    cfgs = [THESIS, replace(THESIS, frames=PRESETS['default'].frames)]
    serial = ev.evaluate(kard_slice, 'loso', cfgs, jobs=1)
    parallel = ev.evaluate(kard_slice, 'loso', cfgs, jobs=2)
    for s, p in zip(serial, parallel, strict=True):
        assert len(s[0].accuracies) == len(SUBJECTS)
        _same(s, p)


def test_default_features_are_learned_per_split_and_fixed_sizes_are_not():
    default = OfflineRecognizer.from_config(OfflineConfig()).make_featurizer()
    fixed = OfflineRecognizer.from_config(_thesis_size_config()).make_featurizer()
    assert learns_from_training(default)
    assert not learns_from_training(fixed)
    with pytest.raises(ConfigError, match='depend on the training samples'):
        FeatureCache(default, [])


def test_feature_cache_rows_equal_per_split_featurisation(kard_slice):
    cfg = _thesis_size_config(augmentation=PRESETS['default'].augmentation,
                              trajectory=PRESETS['default'].trajectory)
    samples = kard_slice.samples
    cache = FeatureCache(OfflineRecognizer.from_config(cfg).make_featurizer(), samples)
    split = leave_one_subject_out(samples)[1]
    train = [samples[i] for i in split.train]
    feat = OfflineRecognizer.from_config(cfg).make_featurizer().fit(train)
    x, src = feat.transform_train(train)
    cx, csrc = cache.train(split.train)
    assert len(x) > len(train)                        # augmented copies are there
    np.testing.assert_array_equal(cx, x)
    np.testing.assert_array_equal(csrc, src)
    np.testing.assert_array_equal(cache.test(split.test),
                                  feat.transform([samples[i] for i in split.test]))


def test_cached_evaluation_equals_the_uncached_one(kard_slice):
    cfg = _thesis_size_config(augmentation=PRESETS['default'].augmentation)
    _same(ev.evaluate(kard_slice, 'loso', [cfg], cache=True, jobs=2)[0],
          ev.evaluate(kard_slice, 'loso', [cfg], cache=False, jobs=1)[0])


def test_uncalibrated_fit_makes_the_same_predictions(kard_slice):
    cfg = replace(THESIS, classifier=PRESETS['default'].classifier,
                  reduction=replace(PRESETS['default'].reduction, n_components=20),
                  trajectory=PRESETS['default'].trajectory, frames=PRESETS['default'].frames)
    samples = kard_slice.samples
    split = leave_one_subject_out(samples)[0]
    train = [samples[i] for i in split.train]
    test = [samples[i] for i in split.test]
    feat = OfflineRecognizer.from_config(cfg).make_featurizer().fit(train)
    x, src = feat.transform_train(train)
    y = np.array([s.label for s in train])[src]
    x_te = feat.transform(test)
    scores = []
    for calibrate in (True, False):
        model = OfflineRecognizer.from_config(cfg)
        model.featurizer_ = feat
        model.fit_features(x, y, groups=src, calibrate=calibrate)
        scores.append(model.scores_features(x_te))
        assert (model.frame_classifier_.cv_scores_ is None) == (not calibrate)
    np.testing.assert_allclose(scores[0], scores[1], rtol=1e-9, atol=1e-12)


def test_jobs_options():
    assert check_jobs(None) is None and check_jobs(3) == 3
    for bad in (0, -1, 1.5, True):
        with pytest.raises(ConfigError, match='jobs'):
            check_jobs(bad)
    assert 1 <= default_jobs(5) <= 5 and default_jobs(1) == 1
    assert 1 <= core_jobs(64) <= 64 and core_jobs(1) == 1
    seen = []
    assert run_jobs(pow, [(2, 3), (3, 2), (4, 1)], 2, seen.append) == [8, 9, 4]
    assert seen == [0, 1, 2]


def test_eval_offline_labels_only_and_wall_time(datasets, capsys):
    from mhstp_ros.cli.main import main
    code = main(['eval', 'offline', '--dataset', f'kard:{datasets / "KARD"}', '--protocol',
                 'cross-subject', '--preset', 'thesis', '--labels-only', *LABELS,
                 '--jobs', '1', '--quiet'])
    assert code == 0
    out = capsys.readouterr().out
    assert 'kard: 90 samples, 3 actions, 10 subjects' in out
    assert 'wall time' in out
    assert main(['eval', 'offline', '--dataset', f'kard:{datasets / "KARD"}',
                 '--labels-only', 'no_such_action', '--quiet']) == 2
    assert 'no_such_action' in capsys.readouterr().err
