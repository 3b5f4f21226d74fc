"""The process and cache helpers: a worker beside the caller (results, laziness on one process,
failures); pickled cache entries (round trip, damage, foreign globals refused)."""

from __future__ import annotations

import os
import pickle
import time

import pytest

from shoulder_drake._pool import beside, map_jobs, pool


def _pid_and(state, job):
    return os.getpid(), state + job


def _fail(state, job):
    raise ValueError(f"bad job {job}")


def _sleep_here(state, job):
    """Say which process runs the job (a file), then sleep far longer than any test waits."""
    path = job
    path.write_text(str(os.getpid()))
    time.sleep(600.0)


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


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/status") as fh:
            return "zombie" not in fh.read()
    except FileNotFoundError:
        return False


def test_an_error_in_the_block_stops_the_worker(tmp_path):
    """The worker is killed, not waited for: its 600 s job cannot have ended by itself."""
    if not os.path.isdir("/proc"):
        pytest.skip("needs /proc to see the worker")
    started = tmp_path / "pid"
    with pytest.raises(RuntimeError, match="caller failed"), beside(_sleep_here, started, processes=2):
        for _ in range(600):  # until the job runs (a bound, not a measurement)
            if started.exists() and started.read_text():
                break
            time.sleep(0.1)
        raise RuntimeError("caller failed")
    pid = int(started.read_text())
    assert pid != os.getpid() and not _alive(pid)


def test_map_jobs_keeps_the_order():
    assert [v for _, v in map_jobs(_pid_and, [1, 2, 3], state=10, processes=2)] == [11, 12, 13]


@pytest.mark.parametrize("processes", [1, 2])
def test_pool_takes_a_second_stage_built_from_the_first(processes):
    """Jobs handed in as earlier results arrive run in the same workers, and a failure is raised again."""
    with pool(_pid_and, state=10, processes=processes) as submit:
        first = [submit(j) for j in (1, 2)]
        second = [submit(f.result()[1]) for f in first]  # built from the first stage's values
        values = [f.result()[1] for f in second]
        pids = {f.result()[0] for f in first + second}
    assert values == [21, 22]
    assert (pids == {os.getpid()}) if processes == 1 else (os.getpid() not in pids)
    with pool(_fail, processes=processes) as submit:
        fut = submit(3)
        with pytest.raises(ValueError, match="bad job 3"):
            fut.result()


class _Planted:
    def __reduce__(self):  # what a planted entry would do on load: call an arbitrary global
        return (print, ("planted code ran",))


def test_pickled_cache_entries_round_trip_and_refuse_foreign_globals(tmp_path, monkeypatch, capsys, caplog):
    import hashlib

    import numpy as np

    from shoulder_drake import _cache

    import logging

    monkeypatch.setenv("SHOULDER_DRAKE_CACHE", str(tmp_path))
    # The CLI's configure() (run in-process by other tests) stops the package logger propagating.
    monkeypatch.setattr(logging.getLogger("shoulder_drake"), "propagate", True)
    value = {"a": np.arange(3.0), "t": (1, "x")}
    _cache.save_pickle("p/ok.pkl", value)
    back = _cache.load_pickle("p/ok.pkl")
    assert np.array_equal(back["a"], value["a"]) and back["t"] == (1, "x")
    # A well-formed entry (tag, format, checksum all right) that names a foreign global is refused unrun.
    payload = pickle.dumps(_Planted())
    head = f"{_cache._PICKLE_TAG} {_cache.FORMAT} {hashlib.sha256(payload).hexdigest()}\n".encode()
    (tmp_path / "p" / "bad.pkl").write_bytes(head + payload)
    with caplog.at_level("WARNING", logger="shoulder_drake"):
        assert _cache.load_pickle("p/bad.pkl") is None
    assert "planted code ran" not in capsys.readouterr().out
    assert "builtins.print is not allowed" in caplog.text
    # A damaged one (checksum) is refused too, and a missing one is simply absent.
    (tmp_path / "p" / "ok.pkl").write_bytes((tmp_path / "p" / "ok.pkl").read_bytes()[:-3])
    assert _cache.load_pickle("p/ok.pkl") is None and _cache.load_pickle("p/none.pkl") is None
