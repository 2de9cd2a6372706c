"""The executor: the same results in this process, on a local pool (in order or as
completed), initializers run per worker, worker errors surface, Ray missing is one line."""

from __future__ import annotations

import operator
import os
import sys

import pytest

from grainsim.dataset_job import worker_init
from grainsim.errors import InputError
from grainsim.parallel import RAY_INSTALL_HINT, Executor, parallel_map


def test_in_process_map_in_order():
    with Executor(1) as ex:
        assert ex.backend == "local"
        assert list(ex.map(operator.neg, range(5))) == [(k, -k) for k in range(5)]


def test_pool_results_equal_serial_and_initializer_runs_in_every_worker():
    items = list(range(12))
    with Executor(2, initializer=worker_init, initargs=(3,)) as ex:  # LP_NUM_THREADS=3
        assert ex.backend == "processes"
        ordered = list(ex.map(operator.neg, items, ordered=True))
        assert ordered == [(k, -k) for k in items]
        completed = list(ex.map(operator.neg, items))
        assert sorted(completed) == ordered
        env = [v for _, v in ex.map(_env, ["LP_NUM_THREADS"] * 4)]
        pids = {v for _, v in ex.map(_pid, range(4))}
    assert env == ["3"] * 4
    assert os.getpid() not in pids


def _env(name: str) -> str | None:
    return os.environ.get(name)


def _pid(_: int) -> int:
    return os.getpid()


def test_single_worker_process_when_asked():
    with Executor(1, in_process=False) as ex:
        assert ex.backend == "processes"
        assert [r for _, r in ex.map(operator.abs, [-3, 4], ordered=True)] == [3, 4]


def test_worker_exception_is_raised_in_the_caller():
    with pytest.raises(ZeroDivisionError), Executor(2) as ex:
        list(ex.map(_inverse, [1, 0, 2]))


def _inverse(x: int) -> float:
    return 1 / x


def test_parallel_map_one_shot():
    assert list(parallel_map(operator.neg, [3, 1], ordered=True)) == [(0, -3), (1, -1)]


def test_bad_worker_count_is_an_input_error_naming_the_parameter():
    with pytest.raises(InputError, match=r"^workers must be an integer >= 1, got 0$"):
        Executor(0)


def test_missing_ray_says_how_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)
    with pytest.raises(InputError) as info:
        Executor(ray="auto")
    message = str(info.value)
    assert "\n" not in message
    assert "Ray is not installed" in message
    assert RAY_INSTALL_HINT in message
