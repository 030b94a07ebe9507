"""Train/test splits: reproducibility, disjointness, rounding, literature protocols."""

from __future__ import annotations

import numpy as np
import pytest

from mhstp_ros.core.skeleton import Sample, SkeletonSequence
from mhstp_ros.errors import ConfigError
from mhstp_ros.evaluation.splits import (
    DEVELOPMENT_SUBJECTS,
    alternating_subject_split,
    development_split,
    development_subjects,
    fixed_subject_split,
    instance_folds,
    instance_fraction_splits,
    leave_one_subject_out,
    natural_key,
    random_subject_halves,
)
from mhstp_ros.io.datasets import load_dataset

_SEQ = SkeletonSequence(np.zeros(1), np.zeros((1, 20, 3)))


def _samples(n_labels=3, n_subjects=10, n_instances=3) -> list[Sample]:
    """Synthetic sample list (only label/subject/instance matter to splits)."""
    return [Sample(f'a{a}_s{s}_e{e}', f'action{a}', _SEQ, subject=str(s), instance=str(e))
            for a in range(1, n_labels + 1) for s in range(1, n_subjects + 1)
            for e in range(1, n_instances + 1)]


def _check_partition(split, n):
    assert np.intersect1d(split.train, split.test).size == 0
    assert np.array_equal(np.sort(np.concatenate([split.train, split.test])), np.arange(n))
    assert np.all(np.diff(split.train) > 0) and np.all(np.diff(split.test) > 0)


def test_natural_key_orders_numbers():
    assert sorted(['10', '2', '1', '9'], key=natural_key) == ['1', '2', '9', '10']


def test_fraction_splits_seeded_disjoint_and_rounded():
    samples = _samples(n_labels=2, n_subjects=7, n_instances=4)  # 28 per class
    a = instance_fraction_splits(samples, 1 / 3, n_repeats=4, seed=7)
    b = instance_fraction_splits(samples, 1 / 3, n_repeats=4, seed=7)
    c = instance_fraction_splits(samples, 1 / 3, n_repeats=4, seed=8)
    assert len(a) == 4
    assert all(np.array_equal(x.train, y.train) for x, y in zip(a, b, strict=True))
    assert not all(np.array_equal(x.train, y.train) for x, y in zip(a, c, strict=True))
    assert not np.array_equal(a[0].train, a[1].train)  # repeats differ
    labels = np.array([s.label for s in samples])
    for split in a:
        _check_partition(split, len(samples))
        assert [int(np.sum(labels[split.train] == c)) for c in ('action1', 'action2')] == [9, 9]
    two = instance_fraction_splits(samples, 2 / 3, n_repeats=1, seed=0)[0]
    assert int(np.sum(labels[two.train] == 'action1')) == 19  # round(18.67)


def test_fraction_split_keeps_small_classes_in_both_sets():
    samples = _samples(n_labels=1, n_subjects=2, n_instances=1)  # 2 samples
    split = instance_fraction_splits(samples, 0.1, n_repeats=1, seed=0)[0]
    assert (split.train.size, split.test.size) == (1, 1)


def test_fraction_splits_by_subject_split_every_subjects_repetitions():
    samples = _samples(n_labels=2, n_subjects=5, n_instances=3)
    samples += [Sample('a1_s6_e1', 'action1', _SEQ, subject='6', instance='1')]  # one alone
    groups = {}
    for i, s in enumerate(samples):
        groups.setdefault((s.label, s.subject), []).append(i)
    for frac, k in ((1 / 3, 1), (2 / 3, 2)):
        splits = instance_fraction_splits(samples, frac, n_repeats=6, seed=1, stratify='subject')
        assert splits[0].name.startswith('fraction-') and 'by-subject' in splits[0].name
        lone = set()
        for split in splits:
            _check_partition(split, len(samples))
            train = set(split.train.tolist())
            for key, idx in groups.items():
                n_train = len(train.intersection(idx))
                if len(idx) == 1:
                    lone.add(n_train)
                else:
                    assert n_train == k, (key, frac)
        assert lone == {0, 1}   # a lone sample trains in some repeats, tests in others
    # the class-stratified draw leaves some subject without a training sample of an action
    by_class = instance_fraction_splits(samples, 1 / 3, n_repeats=6, seed=1)
    assert any(not set(sp.train.tolist()).intersection(idx)
               for sp in by_class for idx in groups.values() if len(idx) == 3)


def test_thesis_protocol_split_by_options():
    from mhstp_ros.evaluation.protocols import splits_for
    samples = _samples(n_labels=2, n_subjects=4, n_instances=3)
    inst = {t: s for t, s in splits_for(samples, 'thesis', 5, 0, split_by='instance')}
    assert [f.name for f in inst['Test 1']] == ['instances-1', 'instances-2', 'instances-3']
    assert [f.name for f in inst['Test 2']] == ['instances-1-2', 'instances-1-3',
                                                'instances-2-3']
    assert len(inst['Test 3']) == 5
    subj = {t: s for t, s in splits_for(samples, 'thesis', 5, 0, split_by='subject')}
    assert len(subj['Test 1']) == 5 and 'by-subject' in subj['Test 1'][0].name
    with pytest.raises(ConfigError, match='split_by must be one of'):
        splits_for(samples, 'thesis', 5, 0, split_by='person')
    # the online evaluation plans the same folds (one model seed per fold)
    from mhstp_ros.core.skeleton import Dataset
    from mhstp_ros.evaluation.protocols import split_jobs
    plan = {test: jobs for _, test, _, jobs in
            split_jobs(Dataset('synthetic', samples, {}, 30.0), 'thesis', 5, 0, 'instance')}
    assert [sp.name for sp, _ in plan['Test 1']] == ['instances-1', 'instances-2',
                                                     'instances-3']
    with pytest.raises(ConfigError, match='stratify must be one of'):
        instance_fraction_splits(samples, 1 / 3, stratify='person')


def test_subject_splits_on_synthetic():
    samples = _samples()
    (alt,) = alternating_subject_split(samples)
    _check_partition(alt, len(samples))
    assert sorted({samples[i].subject for i in alt.train}, key=natural_key) == \
        ['1', '3', '5', '7', '9']
    loso = leave_one_subject_out(samples)
    assert [s.name for s in loso] == [f'loso-{i}' for i in range(1, 11)]
    for i, split in enumerate(loso, start=1):
        _check_partition(split, len(samples))
        assert {samples[j].subject for j in split.test} == {str(i)}
    halves = random_subject_halves(samples, n_repeats=5, seed=3)
    assert [h.name for h in halves] == [h.name for h in random_subject_halves(samples, 5, 3)]
    for h in halves:
        _check_partition(h, len(samples))
        tr = {samples[j].subject for j in h.train}
        assert len(tr) == 5 and tr.isdisjoint({samples[j].subject for j in h.test})
    folds = instance_folds(samples, 1)
    assert [f.name for f in folds] == ['instances-1', 'instances-2', 'instances-3']
    for f in folds:
        _check_partition(f, len(samples))


def test_split_errors():
    samples = _samples()
    with pytest.raises(ConfigError, match='train subject'):
        fixed_subject_split(samples, ['11'])
    with pytest.raises(ConfigError, match='test set empty'):
        fixed_subject_split(samples, [str(i) for i in range(1, 11)])
    with pytest.raises(ConfigError, match='train_fraction'):
        instance_fraction_splits(samples, 1.0)
    with pytest.raises(ConfigError, match='at least 2 subjects'):
        leave_one_subject_out(_samples(n_subjects=1))


@pytest.mark.dataset
@pytest.mark.parametrize('spec,expected', [('msr3d:', ['1', '3', '5', '7', '9']),
                                           ('utd-mhad:', ['1', '3', '5', '7'])])
def test_alternating_split_on_real_data(datasets, spec, expected):
    ds = load_dataset(spec)
    (split,) = alternating_subject_split(ds.samples)
    _check_partition(split, len(ds.samples))
    assert sorted({ds.samples[i].subject for i in split.train}, key=natural_key) == expected
    assert len(leave_one_subject_out(ds.samples)) == len(ds.subjects)


def test_subject_folds_deal_each_subject_into_one_fold():
    from mhstp_ros.learn.folds import subject_folds

    # synthetic subject ids: natural order 1, 2, 3, 10, dealt round robin into 3 folds
    groups = ['10', '1', '2', '3', '1', '10', '2']
    folds = subject_folds(groups, 3)
    assert [f.tolist() for f in folds] == [[0, 1, 4, 5], [2, 6], [3]]
    # more folds than subjects: the last ones are empty, nothing is split
    assert [f.tolist() for f in subject_folds(groups, 5)] == [[1, 4], [2, 6], [3], [0, 5], []]
    # a seed deals a shuffled order, reproducibly, still one fold per subject
    a, b = subject_folds(groups, 2, seed=3), subject_folds(groups, 2, seed=3)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    for fold in a:
        subjects = {groups[i] for i in fold}
        assert all(groups[i] not in subjects for other in a if other is not fold for i in other)
    with pytest.raises(ConfigError, match='n_folds'):
        subject_folds(groups, 0)


def _development_check(ds):
    """The development split of ``ds`` against its reported cross-subject split."""
    (reported,) = alternating_subject_split(ds.samples)
    dev = development_split(ds)
    subj = np.array([s.subject for s in ds.samples], dtype=object)
    dev_subjects = set(subj[dev.train]) | set(subj[dev.test])
    assert dev_subjects <= set(subj[reported.train])            # training subjects only
    assert dev_subjects.isdisjoint(set(subj[reported.test]))     # never a reported test one
    assert set(subj[dev.train]).isdisjoint(set(subj[dev.test]))
    assert np.intersect1d(dev.train, dev.test).size == 0
    assert np.all(np.diff(dev.train) > 0) and np.all(np.diff(dev.test) > 0)
    # every sample of a development subject is in it; no other sample is
    assert set(np.flatnonzero(np.isin(subj, sorted(dev_subjects)))) == \
        set(dev.train) | set(dev.test)
    again = development_split(ds)
    assert again.name == dev.name and np.array_equal(again.train, dev.train) and \
        np.array_equal(again.test, dev.test)
    return dev, sorted(set(subj[dev.train]), key=natural_key), \
        sorted(set(subj[dev.test]), key=natural_key)


def test_development_split_generic_rule_on_synthetic_samples():
    from mhstp_ros.core.skeleton import Dataset
    ds = Dataset('unlisted', _samples(), {}, 30.0)   # subjects 1..10, synthetic sample list
    _, train, test = _development_check(ds)
    assert (train, test) == (['1', '5', '7'], ['3', '9'])
    assert development_subjects(['1', '3']) == (['1'], ['3'])
    assert development_subjects(['7', '1', '3', '5']) == (['1', '5', '7'], ['3'])
    with pytest.raises(ConfigError, match='at least 2 training subjects'):
        development_subjects(['1'])


def test_development_table_follows_the_generic_rule():
    training = {'msr3d': ['1', '3', '5', '7', '9'], 'msr3d-all': ['1', '3', '5', '7', '9'],
                'utd-mhad': ['1', '3', '5', '7'], 'kard': ['1', '3', '5', '7', '9'],
                'msrc12-p1': ['04', '08', '19', '21', '24']}
    assert set(DEVELOPMENT_SUBJECTS) == set(training)
    for name, (train, test) in DEVELOPMENT_SUBJECTS.items():
        assert (list(train), list(test)) == development_subjects(training[name]), name


def test_development_split_refuses_a_listed_subject_that_reports_test():
    from mhstp_ros.core.skeleton import Dataset
    # without subject 2 the alternation puts 3 on the test side: 'kard' lists 3 for development
    samples = [s for s in _samples() if s.subject != '2']
    with pytest.raises(ConfigError, match=r'subject\(s\) 3.* are test subjects'):
        development_split(Dataset('kard', samples, {}, 30.0))
    with pytest.raises(ConfigError, match='not in the data'):
        development_split(Dataset('utd-mhad', _samples(n_subjects=4), {}, 30.0))


@pytest.mark.dataset
@pytest.mark.parametrize('spec', ['msr3d:', 'msr3d-all:', 'utd-mhad:', 'kard:'])
def test_development_split_on_real_data(datasets, spec):
    ds = load_dataset(spec)
    _, train, test = _development_check(ds)
    assert (tuple(train), tuple(test)) == DEVELOPMENT_SUBJECTS[ds.name]
    if ds.name.startswith('msr3d'):
        from mhstp_ros.io.datasets.msr3d import CROSS_SUBJECT_TRAIN
        assert set(train + test) <= set(CROSS_SUBJECT_TRAIN)


@pytest.mark.dataset
def test_development_subjects_of_msrc12(datasets):
    from mhstp_ros.io.datasets import load_dataset

    ds = load_dataset(str(datasets / 'MSRC-12'))
    subjects = sorted({s.subject for s in ds.samples}, key=natural_key)
    assert len(subjects) == 10
    assert list(DEVELOPMENT_SUBJECTS[ds.name]) == list(map(tuple, development_subjects(
        subjects[::2])))
