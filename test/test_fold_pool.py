"""FoldPool: per-fold tasks in forked workers answer as they do in this process."""

from __future__ import annotations

import os

import pytest

from mhstp_ros.errors import ConfigError
from mhstp_ros.online.fold_pool import FoldPool, _portable, can_fork


class _Task:
    """A task with state kept between calls (as a fold keeps its streams and models)."""

    def __init__(self, index: int):
        self.index = index
        self.seen: list[int] = []

    def add(self, x: int, *, step=None) -> dict:
        self.seen.append(x)
        for _ in range(self.index + 1):
            if step is not None:
                step()
        return {'index': self.index, 'total': self.index * 10 + sum(self.seen),
                'pid': os.getpid()}

    def fail(self, *, step=None) -> None:
        if self.index == 1:
            raise ValueError(f'task {self.index} cannot')


def _make(i: int) -> _Task:
    return _Task(i)


@pytest.mark.parametrize('jobs', [1, 2, 3, 5])
def test_results_in_task_order_state_kept_and_steps_forwarded(jobs):
    if jobs > 1 and not can_fork():
        pytest.skip('no fork start method on this platform')
    steps: list[int] = []
    with FoldPool(_make, 3, jobs) as pool:
        first = pool.call('add', 1, step=lambda: steps.append(1))
        second = pool.call('add', 2)
        assert pool.parallel == (jobs > 1)
    assert [r['index'] for r in first] == [0, 1, 2]
    assert [r['total'] for r in first] == [1, 11, 21]
    assert [r['total'] for r in second] == [3, 13, 23]        # each task kept its state
    assert len(steps) == 1 + 2 + 3
    pids = {r['pid'] for r in first}
    assert (os.getpid() in pids) == (jobs == 1)
    assert len(pids) == (1 if jobs == 1 else 3)


@pytest.mark.parametrize('jobs', [1, 2])
def test_a_task_error_is_raised_in_the_caller(jobs):
    if jobs > 1 and not can_fork():
        pytest.skip('no fork start method on this platform')
    with FoldPool(_make, 3, jobs) as pool:
        with pytest.raises(ValueError, match='task 1 cannot'):
            pool.call('fail')
        assert [r['index'] for r in pool.call('add', 0)] == [0, 1, 2]   # still serving


class _Odd(Exception):
    """An exception type of no package (its class may not exist in the caller)."""

    def __init__(self, a: int, b: int):
        super().__init__(a, b)


def test_worker_errors_cross_as_their_type_or_a_named_runtime_error():
    assert type(_portable(ConfigError('bad key'))) is ConfigError
    assert str(_portable(ValueError('no'))) == 'no'
    odd = _portable(_Odd(1, 2))
    assert type(odd) is RuntimeError and str(odd).startswith('_Odd: ')


@pytest.mark.parametrize('jobs', [0, -1, 1.5, True, '2'])
def test_bad_jobs_rejected(jobs):
    with pytest.raises(ConfigError, match='jobs must be an integer >= 1'):
        FoldPool(_make, 3, jobs)


@pytest.mark.parametrize('jobs', [1, 2])
def test_map_units_in_unit_order_each_task_in_its_own_order(jobs):
    if jobs > 1 and not can_fork():
        pytest.skip('no fork start method on this platform')
    units = [(i, (x,)) for x in (1, 2, 3) for i in range(3)]      # round-robin over tasks
    with FoldPool(_make, 3, jobs) as pool:
        out = pool.map('add', units)
    assert [r['index'] for r in out] == [i for i, _ in units]
    # a task's running sum shows it worked on its own units in the order given
    assert [r['total'] for r in out] == [i * 10 + {1: 1, 2: 3, 3: 6}[x]
                                         for i, (x,) in units]
