"""Evaluation protocols: which subsets and train/test splits each protocol evaluates.

Shared by the offline and the online evaluation (:mod:`mhstp_ros.evaluation.offline`,
:mod:`mhstp_ros.evaluation.online`); the splits themselves are
:mod:`mhstp_ros.evaluation.splits`.

* ``thesis``: Test 1 = 1/3 of each action's samples train, Test 2 = 2/3, Test 3 = a random
  half of the subjects train (thesis 5.2.1); on MSR Action3D per subset AS1/AS2/AS3.
* ``cross-subject``: the literature's alternating split, once; on MSR for all 20 actions
  and per subset.
* ``loso``: leave one subject out.
"""

from __future__ import annotations

from collections.abc import Sequence

from mhstp_ros.core.skeleton import Dataset, Sample
from mhstp_ros.errors import ConfigError
from mhstp_ros.evaluation import splits
from mhstp_ros.evaluation.splits import Split
from mhstp_ros.io.datasets.msr3d import MSR_SUBSETS

__all__ = ['PROTOCOLS', 'SPLIT_BY', 'is_msr', 'split_jobs', 'splits_for', 'subsets_for']

PROTOCOLS = ('thesis', 'cross-subject', 'loso')


def is_msr(dataset: Dataset) -> bool:
    """Whether ``dataset`` is MSR Action3D (subsets AS1-AS3 apply; not e.g. MSRC-12)."""
    return dataset.name.lower().startswith('msr3d')


def subsets_for(dataset: Dataset, protocol: str) -> list[tuple[str, list[int]]]:
    """``[(subset name, sample indices)]`` evaluated by ``protocol`` on ``dataset``."""
    all_idx = list(range(len(dataset.samples)))
    if not is_msr(dataset):
        return [('all', all_idx)]
    out = []
    if protocol != 'thesis':
        out.append(('all', all_idx))
    if protocol != 'loso':
        for name, labels in MSR_SUBSETS.items():
            keep = set(labels)
            out.append((name, [i for i, s in enumerate(dataset.samples) if s.label in keep]))
    return out


#: ``split_by`` of the thesis protocol's Tests 1-2 (see :func:`splits_for`).
SPLIT_BY: tuple[str, ...] = ('class', 'subject', 'instance')


def splits_for(samples: Sequence[Sample], protocol: str, repeats: int, seed: int,
               split_by: str = 'class') -> list[tuple[str, list]]:
    """``[(test name, list of Split)]`` of ``protocol`` for ``samples``.

    ``split_by`` chooses how the thesis protocol's Tests 1-2 take 1/3 (2/3) of each action's
    samples for training: ``'class'`` at random per action (``repeats`` seeded draws),
    ``'subject'`` at random per action and subject, so every subject contributes a
    training sample of every action it performed, or ``'instance'`` by repetition number,
    the three-fold design of thesis Chapter 6 (Test 1: one repetition id trains, every
    choice once; Test 2: two; with three repetitions that is 1/3 and 2/3, with four
    (UTD-MHAD) 1/4 and 1/2; ``repeats`` does not apply). Test 3 and the other protocols
    ignore it.
    """
    if split_by not in SPLIT_BY:
        raise ConfigError(f'split_by must be one of {", ".join(SPLIT_BY)}, got {split_by!r}')
    if protocol == 'thesis':
        if split_by == 'instance':
            t1, t2 = splits.instance_folds(samples, 1), splits.instance_folds(samples, 2)
        else:
            t1 = splits.instance_fraction_splits(samples, 1.0 / 3.0, repeats, seed, split_by)
            t2 = splits.instance_fraction_splits(samples, 2.0 / 3.0, repeats, seed, split_by)
        return [('Test 1', t1), ('Test 2', t2),
                ('Test 3', splits.random_subject_halves(samples, repeats, seed))]
    if protocol == 'cross-subject':
        return [('cross-subject', splits.alternating_subject_split(samples))]
    if protocol == 'loso':
        return [('loso', splits.leave_one_subject_out(samples))]
    raise ConfigError(f'unknown protocol {protocol!r}; choose one of {", ".join(PROTOCOLS)}')


def split_jobs(dataset: Dataset, protocol: str, repeats: int, seed: int,
               split_by: str = 'class'
               ) -> list[tuple[str, str, list[Sample], list[tuple[Split, int]]]]:
    """Every model an online evaluation trains: ``[(subset, test, samples, jobs)]``.

    ``jobs`` lists ``(split, model seed)`` pairs over ``samples`` (the subset's samples):
    the random splits of the thesis protocol are already one seeded draw per repeat and
    get one model each; the fixed splits of the other protocols are trained ``repeats``
    times with seeds ``seed + k + r``.
    """
    if protocol not in PROTOCOLS:
        raise ConfigError(f'unknown protocol {protocol!r}; choose one of {PROTOCOLS}')
    plan = []
    for subset, idx in subsets_for(dataset, protocol):
        samples = [dataset.samples[i] for i in idx]
        for test, split_list in splits_for(samples, protocol, repeats, seed, split_by):
            jobs = []
            for k, sp in enumerate(split_list):
                reps = range(1) if protocol == 'thesis' else range(repeats)
                for r in reps:
                    jobs.append((sp, seed + k + r))
            plan.append((subset, test, samples, jobs))
    return plan
