"""The training's background threads (:mod:`mhstp_ros.online.overlap`)."""

from __future__ import annotations

import threading

import pytest

from mhstp_ros.errors import ConfigError
from mhstp_ros.online.overlap import Pending


@pytest.mark.parametrize('thread', [False, True])
def test_pending_returns_the_value_and_raises_the_error_in_the_caller(thread):
    names: list[str] = []

    def work() -> int:
        names.append(threading.current_thread().name)
        return 42

    assert Pending(work, thread=thread, name='t-work').result() == 42
    assert names == (['t-work'] if thread else [threading.current_thread().name])

    def fail() -> None:
        raise ConfigError('bad labels (forced)')

    pending = Pending(fail, thread=thread)
    with pytest.raises(ConfigError, match='forced'):
        pending.result()


def test_pending_inline_runs_before_the_constructor_returns():
    done: list[int] = []
    Pending(lambda: done.append(1), thread=False)
    assert done == [1]


def test_pending_thread_runs_beside_the_caller_until_result():
    release = threading.Event()
    pending = Pending(lambda: release.wait(10.0), thread=True)
    release.set()                            # the caller goes on while the thread waits
    assert pending.result() is True
