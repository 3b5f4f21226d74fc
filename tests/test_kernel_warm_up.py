"""The wrapping kernels compiled beside the field build on a first run (shoulder_drake.wrapping._warm)."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time

import pytest

from shoulder_drake import _aot
from shoulder_drake.wrapping import _warm


@pytest.fixture
def fresh(monkeypatch, tmp_path, jit_only):
    """_warm's module state reset and numba's cache folder pointed at an empty folder (this process only)."""
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(_warm, "_PENDING", None)
    monkeypatch.setattr(_warm, "_READY", False)
    return tmp_path


def test_start_compiles_nothing_when_the_kernels_were_built_at_install(fresh, monkeypatch):
    monkeypatch.setattr(_aot, "covers", lambda function: True)
    assert _warm.start() is False
    assert _warm._PENDING is None and _warm._READY and not _warm._lock().exists()


def test_marker_lives_in_numba_cache_and_names_the_sources(fresh):
    m = _warm.marker()
    assert m.parent == fresh and m.name.startswith("wrapping_kernels_") and m.suffix == ".ready"
    assert not _warm.compiled()
    m.write_text("x")
    assert _warm.compiled()


def test_marker_changes_with_a_kernel_source(fresh, monkeypatch, tmp_path):
    """A kernel module touched or edited (modification time, size: what numba checks) is not 'compiled'."""
    import shutil
    from pathlib import Path

    src = tmp_path / "src"
    src.mkdir()
    for name in _warm.KERNEL_MODULES:
        shutil.copy2(Path(_warm.__file__).parent / f"{name}.py", src / f"{name}.py")
    monkeypatch.setattr(_warm, "__file__", str(src / "_warm.py"))
    before = _warm.marker()
    assert _warm.marker() == before
    st = (src / "exits.py").stat()
    os.utime(src / "exits.py", ns=(st.st_atime_ns, st.st_mtime_ns + 1_000_000_000))
    touched = _warm.marker()
    assert touched != before
    with open(src / "_solve_kernel.py", "a") as fh:
        fh.write("\n")
    assert _warm.marker() not in (before, touched)


def test_start_does_nothing_when_compiled(fresh):
    _warm.marker().write_text("x")
    assert _warm.start() is False
    assert _warm._PENDING is None and _warm._READY
    _warm.wait()  # nothing to wait for


def test_a_forked_child_waits_for_the_marker(fresh, monkeypatch):
    """In a process that did not start the compile (pool workers), wait() polls the marker while the compile
    process lives, and returns when it appears."""

    monkeypatch.setattr(_warm, "_PENDING", (-1, _warm._Holder(os.getpid())))  # "alive"
    _warm._lock().write_text("1")  # the compile's lock, while it runs
    threading.Timer(0.3, lambda: _warm.marker().write_text("x")).start()
    t0 = time.perf_counter()
    _warm.wait()
    assert 0.25 < time.perf_counter() - t0 < 5.0
    _warm.wait()  # once only: later calls return at once


def test_a_second_run_waits_for_the_first_runs_compile(fresh):
    """Two first runs on one cache: the second finds the first's lock (its pid alive) and waits for that
    compile instead of compiling the same kernels again; it stops when the lock goes (done or failed)."""
    other = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        _warm._lock().write_text(str(other.pid))
        assert _warm.start() is False
        assert _warm._PENDING[1].pid == other.pid
        threading.Timer(0.3, lambda: _warm._lock().unlink()).start()  # that compile failed: no marker
        t0 = time.perf_counter()
        _warm.wait()
        assert 0.25 < time.perf_counter() - t0 < 5.0 and not _warm.compiled()
    finally:
        other.kill()
        other.wait()


def test_a_stale_lock_is_taken_over(fresh):
    _warm._lock().write_text(str(2 ** 22 + 12345))  # a run that died mid-compile
    assert _warm._take_lock() is None
    assert _warm._lock().read_text() == str(os.getpid())
    _warm._release_lock()
    assert not _warm._lock().exists()


def test_a_dead_compile_process_is_not_waited_for(fresh, monkeypatch):
    # above the default pid_max: no such process
    monkeypatch.setattr(_warm, "_PENDING", (-1, _warm._Holder(2 ** 22 + 12345)))
    _warm._lock().write_text(str(2 ** 22 + 12345))  # its lock is left: only the dead process ends the wait
    t0 = time.perf_counter()
    _warm.wait()
    assert time.perf_counter() - t0 < 1.0 and not _warm.compiled()


def test_a_failed_warm_up_marks_nothing(fresh, monkeypatch):
    said = []

    def broken():
        raise RuntimeError("no compiler today")

    monkeypatch.setattr(_warm, "warm_up", broken)
    # (the package logger may not propagate to pytest's handler once a CLI test has configured it)
    monkeypatch.setattr(_warm.log, "warning", lambda msg, *args: said.append(msg % args))
    assert _warm._compile_and_mark() is False
    assert not _warm.compiled() and len(said) == 1 and "no compiler today" in said[0]


def test_start_runs_a_compile_process_that_marks_and_ends(anatomy, monkeypatch, jit_only):
    """The real thing, on this session's numba cache (the kernels are in it: the process only loads them)."""
    import numpy as np

    import shoulder_drake as sd

    sd.wrap_many(anatomy, [sd.Pose(0.0, np.radians(30.0), 0.0)])
    m = _warm.marker()
    m.unlink(missing_ok=True)
    monkeypatch.setattr(_warm, "_PENDING", None)
    monkeypatch.setattr(_warm, "_READY", False)
    assert _warm.start() is True
    _, proc = _warm._PENDING
    assert _warm._lock().read_text() == str(os.getpid())
    _warm.wait()
    assert proc.returncode == 0 and m.is_file()  # ended (reaped) and marked
    assert not _warm._lock().exists()  # released
    assert _warm.start() is False  # compiled: nothing more to start


def test_the_compile_process_ends_with_its_starter(tmp_path, monkeypatch, jit_only):
    """A run that dies (an error, a signal) leaves no compile process behind: its watchdog ends it."""
    code = ("import os; from shoulder_drake.wrapping import _warm\n"
            "assert _warm.start()\nprint(_warm._PENDING[1].pid, flush=True)\nos._exit(0)")
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path))  # empty: the child would compile for ~15 s
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    child = int(r.stdout.split()[-1])
    deadline = time.time() + 20
    while _warm._alive(child) and time.time() < deadline:
        time.sleep(0.1)
    assert not _warm._alive(child)
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))  # its lock is left, stale: the next run takes it over
    assert _warm._lock().exists() and _warm._take_lock() is None
    _warm._release_lock()


@pytest.mark.skipif(not os.path.exists("/proc/self/stat") or not hasattr(os, "fork"), reason="Linux /proc")
def test_an_exited_compile_process_is_not_alive_before_it_is_reaped():
    """A compile that failed is a zombie until its starter reaps it: the pollers must not wait for it."""
    pid = os.fork()
    if pid == 0:  # the child exits at once
        os._exit(0)
    try:
        time.sleep(0.2)
        assert not _warm._alive(pid)
        assert _warm._alive(os.getpid())
    finally:
        os.waitpid(pid, 0)


_REAL_WRAP = """
import numpy as np, shoulder_drake as sd
from shoulder_drake.wrapping import _warm, _solve_kernel, _field_kernel, exits
assert _warm.compiled(), "no marker after the compile process"
assert _warm.start() is False
sd.wrap_many(sd.load_anatomy(), [sd.Pose(0.0, np.radians(e), 0.0) for e in (0.0, 40.0)])
kernels = (_solve_kernel.solve_loop, _field_kernel.evaluate_field, exits.exit_lines, exits.span_ends)
print(sum(sum(k.stats.cache_misses.values()) for k in kernels), sum(sum(k.stats.cache_hits.values()) for k in kernels))
"""


@pytest.mark.slow
def test_warm_up_compiles_what_a_real_wrap_calls(tmp_path, anatomy, jit_only):
    """After the compile process (in an empty numba cache), a real wrap loads every kernel from the cache and
    compiles nothing: the warm-up passes the wrapper's argument types.  (~20 s: one full compile.)"""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path))
    r = subprocess.run([sys.executable, "-c", "from shoulder_drake.wrapping import _warm\n"
                        "assert _warm.start()\n_warm.wait()"], env=env, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    r = subprocess.run([sys.executable, "-c", _REAL_WRAP], env=env, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    misses, hits = map(int, r.stdout.split()[-2:])
    assert (misses, hits) == (0, 4), r.stdout
