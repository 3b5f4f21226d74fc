"""Where a sweep's tasks run: in this process, on a local Dask cluster, or on an existing Dask scheduler.

``scheduler`` (API) / ``--scheduler`` (CLI):

* ``None`` / ``"local"``: a ``distributed.LocalCluster`` of ``n_workers``
  single-threaded worker processes (default: this machine's cores), started
  for the run and closed after it (also on Ctrl-C or an error);
* ``"tcp://host:8786"`` (any Dask scheduler address): connect to a running
  cluster, e.g. one started by ``dask-jobqueue`` on SLURM (README, Studies
  at scale); the cluster is left running;
* a ``distributed.Client``: use it as it is;
* ``"serial"``: no Dask at all, every task in this process, in order (the
  reference the distributed runs are compared with).

Results are handed to ``on_result`` in this process as tasks finish, so the
caller is the only writer of the results (no shared file system is needed
between the workers and the client).  Dask is imported lazily: it is part
of the optional ``[scale]`` extra.
"""

from __future__ import annotations

import contextlib
import logging
import os
from typing import Any, Callable, Iterator, Sequence

from .._log import get_logger
from ..errors import InputError

log = get_logger(__name__)

SERIAL = "serial"
LOCAL = "local"


def _require_dask():
    try:
        import distributed
    except ImportError as exc:
        raise InputError(f"running a sweep on Dask needs dask[distributed]: pip install 'shoulder_drake[scale]' "
                         f"(missing: {exc.name}); or use scheduler='serial'.") from None
    return distributed


def default_workers() -> int:
    return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1))


def check_scheduler(scheduler: Any, n_workers: int | None) -> None:
    """Refuse a scheduler argument that cannot work, before any work (no connection is tried here)."""
    if n_workers is not None and (isinstance(n_workers, bool) or not isinstance(n_workers, int) or n_workers < 1):
        raise InputError(f"n_workers must be a positive integer, given {n_workers!r}.")
    if scheduler is None or scheduler in (SERIAL, LOCAL):
        return
    if isinstance(scheduler, str):
        if "://" not in scheduler:
            raise InputError(f"scheduler must be 'local', 'serial' or a Dask address such as tcp://host:8786, "
                             f"given {scheduler!r}.")
        if n_workers is not None:
            raise InputError(f"n_workers applies to a local cluster only; the cluster at {scheduler} has its own "
                             f"workers (given n_workers={n_workers}).")
        return
    if type(scheduler).__name__ != "Client":
        raise InputError(f"scheduler must be None, 'local', 'serial', an address or a distributed.Client, given "
                         f"{type(scheduler).__name__}.")


@contextlib.contextmanager
def client_for(scheduler: Any, n_workers: int | None) -> Iterator[Any]:
    """A ``distributed.Client`` for ``scheduler`` (None for serial), closed afterwards if we opened it."""
    if scheduler == SERIAL:
        yield None
        return
    if scheduler is not None and not isinstance(scheduler, str):
        yield scheduler
        return
    distributed = _require_dask()
    if scheduler is None or scheduler == LOCAL:
        n = n_workers or default_workers()
        # One thread per worker: the solvers hold the GIL, and processes keep
        # each worker's plants and caches its own.  Dashboard on any free port
        # (two sweeps on one machine never fight over 8787).
        with distributed.LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0",
                                      silence_logs=logging.ERROR) as cluster, distributed.Client(cluster) as client:
            yield client
        return
    try:
        client = distributed.Client(scheduler, timeout="20s")
    except (OSError, TimeoutError) as exc:
        raise InputError(f"scheduler {scheduler!r} cannot be reached: {exc}") from None
    with client:
        yield client


def dashboard_link(client) -> str | None:
    if client is None:
        return None
    try:
        link = client.dashboard_link
    except Exception:  # noqa: BLE001 - no dashboard (bokeh missing, or none configured)
        return None
    return link or None


def run_tasks(fn: Callable, tasks: Sequence, on_result: Callable[[Any], None], *, client, key_prefix: str) -> None:
    """Run ``fn(task)`` for every task on ``client`` (in order in this process when it is None).

    ``on_result(result)`` is called here as each task finishes.  The first
    exception of a task cancels the rest and is raised; an interrupt
    cancels everything in flight (what was already handed to ``on_result``
    is kept).
    """
    if client is None:
        for t in tasks:
            on_result(fn(t))
        return
    distributed = _require_dask()
    futures = [client.submit(fn, t, key=f"{key_prefix}-{i}", pure=False) for i, t in enumerate(tasks)]
    try:
        for fut, result in distributed.as_completed(futures, with_results=True):
            on_result(result)
            fut.release()
    except BaseException:
        client.cancel(futures)
        raise


def workers_of(client) -> int:
    if client is None:
        return 1
    try:
        return len(client.scheduler_info().get("workers", {}))
    except Exception:  # noqa: BLE001
        return 0


__all__ = ["client_for", "run_tasks", "check_scheduler", "dashboard_link", "default_workers", "workers_of", "SERIAL",
           "LOCAL"]
