"""The process helpers: a worker beside the caller (results, laziness on one process, failures)."""

from __future__ import annotations

import os
import time

import pytest

from shoulder_drake._pool import beside, map_jobs


def _pid_and(state, job):
    return os.getpid(), state + job


def _fail(state, job):
    raise ValueError(f"bad job {job}")


def _sleep(state, job):
    time.sleep(job)
    return job


def test_beside_runs_in_another_process_and_returns_the_value():
    with beside(_pid_and, 2, state=40, processes=2) as fut:
        pid, value = fut.result()
    assert value == 42 and pid != os.getpid()


def test_beside_on_one_process_runs_here_when_asked():
    calls = []

    def record(state, job):
        calls.append(job)
        return state * job

    with beside(record, 3, state=5, processes=1) as fut:
        assert calls == []  # nothing runs before the result is wanted
        assert fut.result() == 15 and fut.result() == 15
    assert calls == [3]  # once


def test_beside_reraises_the_workers_exception():
    with beside(_fail, 7, processes=2) as fut, pytest.raises(ValueError, match="bad job 7"):
        fut.result()


def test_an_error_in_the_block_stops_the_worker_at_once():
    t0 = time.perf_counter()
    with pytest.raises(RuntimeError, match="caller failed"), beside(_sleep, 60.0, processes=2):
        raise RuntimeError("caller failed")
    assert time.perf_counter() - t0 < 10  # the 60 s job was terminated, not waited for


def test_map_jobs_keeps_the_order():
    assert [v for _, v in map_jobs(_pid_and, [1, 2, 3], state=10, processes=2)] == [11, 12, 13]
