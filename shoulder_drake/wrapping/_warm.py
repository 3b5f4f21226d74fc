"""The wrapping kernels compiled beside the field build, on a first run (issue 14).

Only when the kernels compiled at install (:mod:`shoulder_drake._aot`) are
not there or not current: with them :func:`start` does nothing.

On an empty numba cache the string solver's kernels take ~13 s to compile,
and a first run used to compile them only when the first path was solved,
after the distance fields (~5 s) had been built: the two in series.  Now
:class:`.Wrapper` calls :func:`start` before it builds its fields: if the
kernels of these sources have not been compiled into this cache yet, a
child process compiles them (:func:`warm_up`, the argument types the
wrapper passes, so the real calls find the same compiled versions) while
the fields are built, and the first kernel call waits for it
(:func:`wait`).  Whether they have is a marker file in numba's cache
folder, named by a hash of the kernel sources' paths, sizes and
modification times (what numba checks) and numba's and Python's versions;
it is written only after a warm-up that succeeded.  A marker that says
"compiled" over entries numba then refuses only costs the old inline
compile, never a wrong result: numba still checks its own cache.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

from .. import _aot
from .._log import get_logger

log = get_logger(__name__)

#: The modules holding the wrapping's compiled kernels.
KERNEL_MODULES = ("_field_kernel", "_string_kernel", "_solve_kernel", "exits")
#: The kernels the wrapper calls (as :func:`shoulder_drake._aot.kernel` names them).
_WRAPPER_KERNELS = (".wrapping._solve_kernel:solve_loop", ".wrapping._field_kernel:evaluate_field",
                    ".wrapping.exits:exit_lines", ".wrapping.exits:span_ends")
#: Longest wait for a compile process, s (then the caller compiles whatever is missing itself).
WAIT_LIMIT_S = 600.0

# The compile in flight, if any: (pid of the process that started it, its subprocess.Popen), or (-1, _Holder)
# for a compile another run started.
_PENDING: tuple[int, object] | None = None
_READY = False


def _cache_dir() -> Path:
    from .._cache import numba_cache_dir

    return Path(os.environ.get("NUMBA_CACHE_DIR") or numba_cache_dir())


def marker() -> Path:
    """The marker file that says the kernels of these sources are compiled in this cache."""
    import platform

    import numba

    from .._cache import content_key

    here = Path(__file__).resolve().parent
    stamps = []
    for name in KERNEL_MODULES:
        st = (here / f"{name}.py").stat()
        stamps.append((name, str(here), st.st_mtime_ns, st.st_size))
    key = content_key("wrapping_kernels", numba.__version__, sys.version, platform.machine(), stamps)
    return _cache_dir() / f"wrapping_kernels_{key}.ready"


def compiled() -> bool:
    """True when the kernels of these sources were compiled into this cache (by :func:`warm_up`)."""
    try:
        return marker().is_file()
    except OSError:
        return False


class _Holder:
    """A compile in another process (another run, or this run's parent): what :func:`wait` polls on."""

    def __init__(self, pid: int) -> None:
        self.pid = pid


def _lock() -> Path:
    """While a compile runs, this file beside the marker holds its starter's pid (another run then waits for
    that compile instead of compiling the same kernels again)."""
    return marker().with_suffix(".compiling")


def _take_lock() -> int | None:
    """Create the lock with this process's pid: None when taken, else the pid of the live run holding it.

    A lock whose holder is gone (a run killed mid-compile) is stale and taken over.
    """
    lock = _lock()
    for _ in range(2):
        try:
            fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            holder = _lock_holder(lock)
            if holder and holder != os.getpid() and _alive(holder):
                return holder
            lock.unlink(missing_ok=True)  # stale (or half-written by a run that died): take it over
            continue
        with os.fdopen(fd, "w") as fh:
            fh.write(str(os.getpid()))
        return None
    return None  # lost a take-over race twice: compile anyway (a cost, never a wrong result)


def _lock_holder(lock: Path) -> int:
    """The pid in the lock file; 0 when it is gone, unreadable or half-written."""
    try:
        return int(lock.read_text().strip() or "0")
    except (OSError, ValueError):
        return 0


def _release_lock() -> None:
    """Remove the lock if this process holds it."""
    lock = _lock()
    if _lock_holder(lock) == os.getpid():
        lock.unlink(missing_ok=True)


def start() -> bool:
    """Compile the kernels in a child process unless they are compiled (or compiling) already.

    The child is a new interpreter (``python -c``), not a multiprocessing
    child: under the spawn and forkserver start methods those import the
    user's ``__main__`` again, running an unguarded script twice.

    Returns
    -------
    bool
        True when a compile was started.  Never raises: if the process
        cannot start, the kernels compile on first use as before.
    """
    global _PENDING, _READY
    if _READY or _PENDING is not None:
        return False
    if all(_aot.covers(f) for f in _WRAPPER_KERNELS):  # built at install: nothing to compile
        _READY = True
        return False
    if compiled():
        _READY = True
        return False
    try:
        holder = _take_lock()
    except OSError:  # an unwritable cache folder: compile on first use
        holder = None
    if holder is not None:
        _PENDING = (-1, _Holder(holder))  # another run compiles these kernels: wait for its marker
        log.info("waiting for another run's compile of the wrapping kernels (process %d) ...", holder)
        return False
    import subprocess

    env = dict(os.environ, NUMBA_CACHE_DIR=str(_cache_dir()))
    package_root = str(Path(__file__).resolve().parents[2])  # importable there, installed or not
    env["PYTHONPATH"] = os.pathsep.join(p for p in (package_root, env.get("PYTHONPATH", "")) if p)
    try:
        proc = subprocess.Popen([sys.executable, "-c", f"from shoulder_drake.wrapping._warm import _compile; "
                                 f"_compile({os.getpid()})"], env=env, stdin=subprocess.DEVNULL)
    except OSError as exc:  # pragma: no cover - no interpreter to start
        log.debug("could not start the kernel compile process (%s); compiling on first use", exc)
        _release_lock()
        _READY = True
        return False
    _PENDING = (os.getpid(), proc)
    log.info("compiling the wrapping kernels beside the other work (once per installation, ~15 s) ...")
    return True


def wait() -> None:
    """Before a kernel call: wait for a compile started by :func:`start` (in this process or a parent).

    The starter waits for its child to end; a forked child of the starter
    (a pool worker), or a run that found another run's lock, polls for the
    marker while the lock and the compile's process live.
    """
    global _PENDING, _READY
    if _READY:
        return
    pending, _PENDING = _PENDING, None
    _READY = True
    if pending is None:
        return
    pid, proc = pending
    t0 = time.perf_counter()
    if pid == os.getpid():
        import subprocess

        try:
            proc.wait(WAIT_LIMIT_S)  # type: ignore[attr-defined]
        except subprocess.TimeoutExpired:  # the calls compile whatever is still missing themselves
            pass
        _release_lock()  # (the child releases it; not if it was killed)
    else:  # a pool worker of the starter, or another run: while the compile runs (its lock and process live)
        m, lock = marker(), _lock()
        while (not m.is_file() and lock.exists() and _alive(proc.pid)  # type: ignore[attr-defined]
               and time.perf_counter() - t0 < WAIT_LIMIT_S):
            time.sleep(0.05)
    log.debug("waited %.1f s for the kernel compile", time.perf_counter() - t0)


def _alive(pid: int | None) -> bool:
    """The process exists and has not exited (a compile that failed is a zombie until its starter reaps it,
    which a starter waiting on its pool's workers does not do)."""
    if pid is None:
        return False
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii", errors="replace") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except (OSError, IndexError):
        pass  # no /proc here, or no such process
    try:
        os.kill(pid, 0)
    except OSError:
        return False
    return True


def _compile(parent: int) -> None:
    """The compile process (``parent``: the starter's pid): :func:`_compile_and_mark`.

    It must not outlive the run: Ctrl-C reaches it (pool workers, which may
    start it, ignore SIGINT, and a child inherits that), and a watchdog
    thread ends it when the starter is gone (a run stopped by an error or a
    signal terminates its workers, not their children).
    """
    import signal
    import threading

    global _READY
    _READY = True  # this process never waits for a compile: it is the compile
    signal.signal(signal.SIGINT, signal.SIG_DFL)

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(0.2)
        os._exit(1)

    threading.Thread(target=watch, daemon=True).start()
    _compile_and_mark()


def _compile_and_mark() -> bool:
    """:func:`warm_up`, then the marker (atomically).

    Returns
    -------
    bool
        False (with a warning; nothing is marked) when the warm-up failed.
    """
    from .._cache import _atomic_write

    try:
        t0 = time.perf_counter()
        warm_up()
        _atomic_write(marker(), f"compiled in {time.perf_counter() - t0:.1f} s\n".encode())
    except Exception as exc:  # the real calls compile instead; say why
        log.warning("compiling the wrapping kernels ahead failed (%s: %s); they compile on first use",
                    type(exc).__name__, exc)
        return False
    finally:
        _lock().unlink(missing_ok=True)  # done (or failed): whoever waits stops waiting
    return True


def warm_up() -> None:
    """Call every wrapping kernel once, on a toy problem with the argument types the wrapper passes.

    A ball on a small grid as both bodies, two segments, one held by a
    sheath, clearance balls, and the exit-line and span kernels on the
    result, as :meth:`.Wrapper.solve` and :meth:`.Wrapper.assemble` call
    them.  ``tests/test_kernel_warm_up.py`` checks that a real wrap after
    it compiles nothing.
    """
    from types import SimpleNamespace

    import numpy as np
    from scipy import ndimage

    from .compiled import FieldBody, Tunnel, solve_fields
    from .distance import DistanceField
    from .exits import exit_lines, span_ends
    from .solver import Chain, SolverSettings

    spacing = 2e-3
    origin = np.full(3, -20e-3)
    n = 21
    axis = origin[0] + spacing * np.arange(n)
    X, Y, Z = np.meshgrid(axis, axis, axis, indexing="ij")
    values = (np.sqrt(X ** 2 + Y ** 2 + Z ** 2) - 10e-3).astype(np.float32)
    coeffs = ndimage.spline_filter(values.astype(np.float64), order=3, mode="nearest")
    field = DistanceField(name="ball", origin=origin, spacing=spacing, values=values, coeffs=coeffs, key="warm")
    field.evaluate(np.zeros((2, 3)))
    chain = Chain.from_counts(np.array([6, 6]))
    A = np.array([[12e-3, 0.0, 1e-3], [12e-3, 1e-3, 0.0]])
    B = np.array([[-12e-3, 0.0, 1e-3], [-12e-3, 1e-3, 0.0]])
    X0 = np.concatenate([np.linspace(a, b, 8)[1:-1] for a, b in zip(A, B)]) + [0.0, 0.0, 15e-3]
    R = np.eye(3)
    bodies = (FieldBody(field, R, 0.0), FieldBody(field, np.eye(3), 0.0))
    holes = [(1, B.copy(), 2e-3), (0, np.full_like(A, np.nan), 3e-3)]
    sheath = SimpleNamespace(centre_line=np.array([[0.0, 0.0, 14e-3], [0.0, 0.0, -14e-3]]), radius_m=3e-3,
                             funnel_slope=0.25, funnel_length_m=12e-3)
    tunnels = [Tunnel(sheath, R, np.array([False, True]))]  # type: ignore[arg-type]
    res = solve_fields(chain, X0, A, B, bodies, SolverSettings(max_iterations=5), holes, tunnels)
    K = len(chain.counts)
    p0 = chain.start + 2 * np.arange(K)
    P = np.empty((chain.n_nodes + 2 * K, 3))
    P[p0] = A
    P[p0 + chain.counts + 1] = B
    P[np.arange(chain.n_nodes) + 2 * chain.seg + 1] = res.nodes
    P.flags.writeable = False
    e, q, at_sheath = span_ends(res.phi < 1e-4, chain.start, chain.counts)
    exit_lines(P, p0, np.where(at_sheath, 0, e), q, field.coeffs, field.origin, float(field.spacing),
               field.outside_phi, R, 0.0)


__all__ = ["start", "wait", "warm_up", "compiled", "marker", "KERNEL_MODULES"]
