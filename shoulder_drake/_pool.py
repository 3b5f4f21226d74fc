"""One process pool for every parallel sweep (wrapping blocks, stability-table rows), and one
worker beside the caller (:func:`beside`: the study wraps while it builds the contact model), and a pool
fed in stages (:func:`pool`: a stability table's seats, then the sweeps that start from them).

``map_jobs(fn, jobs, state=..., processes=n)`` returns ``[fn(state, job) for
job in jobs]`` in order.  With ``n > 1`` it runs a
``concurrent.futures.ProcessPoolExecutor`` of the platform's default start
method: the shared, read-only ``state`` (a prepared wrapper, a contact
plant) reaches each worker once, through the pool initializer -- inherited
for free under ``fork``, pickled under ``spawn`` (macOS, Windows), so state
objects must pickle (a contact plant rebuilds itself from its recipe).  The
parent process never stores anything in a module global for the workers to
find; each worker keeps its own copy of the state it was initialised with.

Interrupts: workers ignore SIGINT, so Ctrl-C reaches only the parent, which
terminates the workers and re-raises ``KeyboardInterrupt`` at once -- no
worker outlives the run, and the pool fails whatever was still queued.
"""

from __future__ import annotations

import signal
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager
from typing import Any, Callable, Iterator, Sequence, TypeVar

from ._checks import positive_int

J = TypeVar("J")
R = TypeVar("R")

# The worker's own copy of the state it was initialised with (set only inside worker processes).
_worker: dict[str, Any] = {}


def _init(fn: Callable, state: Any) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _worker["fn"], _worker["state"] = fn, state


def _call(job: Any) -> Any:
    return _worker["fn"](_worker["state"], job)


def _terminate(ex: ProcessPoolExecutor) -> None:
    stop = getattr(ex, "terminate_workers", None)  # Python >= 3.14
    if stop is not None:
        stop()
        return
    for p in list((getattr(ex, "_processes", None) or {}).values()):
        try:
            p.terminate()
        except Exception:  # pragma: no cover - already gone
            pass
    for p in list((getattr(ex, "_processes", None) or {}).values()):
        p.join(timeout=1.0)


def _forget(ex: ProcessPoolExecutor) -> None:
    """Let the pool's manager thread finish, and drop it from the exit hook's list.

    In Python 3.11 the interpreter's exit hook wakes every pool's manager
    thread through a pipe that a pool broken by terminated workers has
    already closed ("Exception ignored ... Bad file descriptor").
    """
    import concurrent.futures.process as cfp

    thread = getattr(ex, "_executor_manager_thread", None)
    if thread is not None:
        thread.join(timeout=2.0)
        if not thread.is_alive():
            getattr(cfp, "_threads_wakeups", {}).pop(thread, None)


def _abandon(ex: ProcessPoolExecutor) -> None:
    """Stop a pool after an exception or Ctrl-C: kill the workers first; the pool then fails what is
    queued by itself.  (Cancelling the queued futures as well races with that in Python 3.11:
    InvalidStateError.)"""
    _terminate(ex)
    ex.shutdown(wait=False)
    _forget(ex)


def map_jobs(fn: Callable[[Any, J], R], jobs: Sequence[J], *, state: Any = None, processes: int = 1,
             on_result: Callable[[int, R], None] | None = None) -> list[R]:
    """``[fn(state, job) for job in jobs]``, in order, on up to ``processes`` worker processes.

    Parameters
    ----------
    fn : picklable (module-level) callable ``(state, job) -> result``
    jobs : sequence of picklable jobs
    state : shared read-only state, sent to each worker once
    processes : int >= 1; 1 (or a single job) runs in this process
    on_result : called as ``on_result(i, result)`` as results arrive in order (progress bars)
    """
    processes = positive_int("processes", processes)
    jobs = list(jobs)
    out: list[R] = []
    if processes == 1 or len(jobs) <= 1:
        for i, job in enumerate(jobs):
            out.append(fn(state, job))
            if on_result:
                on_result(i, out[-1])
        return out
    ex = ProcessPoolExecutor(max_workers=min(processes, len(jobs)), initializer=_init, initargs=(fn, state))
    try:
        # Not ex.map: on an exception its iterator cancels the queued futures, which then
        # races with the pool failing them once the workers are gone (InvalidStateError).
        futures = [ex.submit(_call, job) for job in jobs]
        for i, fut in enumerate(futures):
            out.append(fut.result())
            if on_result:
                on_result(i, out[-1])
    except BaseException:
        _abandon(ex)
        raise
    ex.shutdown(wait=True)
    return out


@contextmanager
def pool(fn: Callable[[Any, J], R], *, state: Any = None, processes: int = 1) -> Iterator[Callable[[J], Any]]:
    """A pool of ``processes`` workers that jobs can be handed to as they become known.

    Yields ``submit(job)``, which returns an object whose ``result()`` is
    ``fn(state, job)`` (waiting for it; a worker's exception is raised
    again).  Jobs run in the order they are submitted, so a caller can
    submit the jobs of a second stage when the first stage's results it
    needs arrive, in the same workers.  ``state`` reaches the workers as in
    :func:`map_jobs`.  With one process each job runs in this process when
    its result is first asked for (as :func:`beside`'s).  An exception or
    Ctrl-C in the block terminates the workers;
    leaving it normally waits for them.
    """
    processes = positive_int("processes", processes)
    if processes == 1:
        yield lambda job: _Later(fn, state, job)
        return
    ex = ProcessPoolExecutor(max_workers=processes, initializer=_init, initargs=(fn, state))
    try:
        yield lambda job: ex.submit(_call, job)
    except BaseException:
        _abandon(ex)
        raise
    ex.shutdown(wait=True)


class _Later:
    """:func:`beside` on one process: ``fn(state, job)`` runs when its result is first asked for."""

    def __init__(self, fn: Callable, state: Any, job: Any) -> None:
        self._call = (fn, state, job)
        self._out: list = []

    def result(self) -> Any:
        if not self._out:
            fn, state, job = self._call
            try:
                self._out.append((True, fn(state, job)))
            except Exception as exc:  # like a Future: the same exception on every call, fn run once
                self._out.append((False, exc))
        ok, value = self._out[0]
        if not ok:
            raise value
        return value


@contextmanager
def beside(fn: Callable[[Any, J], R], job: J, *, state: Any = None, processes: int = 2) -> Iterator[Any]:
    """Run ``fn(state, job)`` in one worker process while the ``with`` block goes on.

    Parameters
    ----------
    fn : picklable (module-level) callable ``(state, job) -> result``
    job : picklable argument
    state : shared read-only state, reaching the worker as in :func:`map_jobs` (inherited under ``fork``)
    processes : int >= 1; 1 starts nothing: ``fn`` runs in this process when ``result()`` is first
        called (once; an exception is raised again on every call)

    Yields
    ------
    an object whose ``result()`` waits for the value and re-raises the worker's exception (the result is
    pickled: arrays come back writable, see :func:`~shoulder_drake._checks.lock_arrays`)

    An exception or Ctrl-C in the block terminates the worker; leaving the
    block normally waits for it.
    """
    processes = positive_int("processes", processes)
    if processes == 1:
        yield _Later(fn, state, job)
        return
    ex = ProcessPoolExecutor(max_workers=1, initializer=_init, initargs=(fn, state))
    try:
        yield ex.submit(_call, job)
    except BaseException:
        _abandon(ex)
        raise
    ex.shutdown(wait=True)


__all__ = ["map_jobs", "beside", "pool"]
