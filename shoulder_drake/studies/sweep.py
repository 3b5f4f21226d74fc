"""Studies at scale: any pose grid x any load x methods x what-ifs, run as Dask tasks, results as a Parquet dataset.

>>> sw = Sweep.from_toml("spec.toml")                      # doctest: +SKIP
>>> run = sw.run("results", scheduler=None, n_workers=2)   # doctest: +SKIP
>>> df = load_results("results")                           # doctest: +SKIP

Modules: :mod:`.sweep_spec` / :mod:`.sweep_parse` (the factors, the TOML
spec and its checks), :mod:`.sweep_run` (one task: a group of cases at one
pose and articular variant), :mod:`.sweep_dask` (where tasks run),
:mod:`.sweep_store` (part files, manifest, resume, :func:`load_results`),
:mod:`.stability_map` (the first product built on it).

The run (:func:`run_sweep`): check the output folder and the scheduler,
write or check the manifest, lock the folder, read the finished case ids,
and submit one task per group with an unfinished case; each finished group
is written as one atomic part file as soon as it arrives, so an
interrupted or killed run keeps everything but the groups in flight, and
rerunning the same spec into the same folder computes only what is left.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, Mapping, Sequence

from .._log import Bar, get_logger
from .._outputs import check_out_dir
from ..errors import InputError
from . import sweep_dask, sweep_store
from .sweep_run import GroupResult, group_tasks, run_group
from .sweep_spec import AnatomySpec, Case, LoadCase, Sweep, WhatIf, sphere_directions
from .sweep_store import compare_frames, load_results

log = get_logger(__name__)


@dataclass(frozen=True, kw_only=True)
class SweepRun:
    """What one run did.

    out : the results folder
    n_cases : cases of the sweep; n_skipped : already finished before this run; n_computed : computed now
    n_groups_run : tasks submitted; wall_s : seconds of the run (from the check of the folder to the last part)
    compute_s : seconds the tasks spent computing (summed over workers); workers : worker processes
    dashboard : the Dask dashboard link, when there is one
    statuses : case_status -> count over the cases computed now
    """

    out: Path
    n_cases: int
    n_skipped: int
    n_computed: int
    n_groups_run: int
    wall_s: float
    compute_s: float
    workers: int
    scheduler: str
    dashboard: str | None = None
    statuses: Mapping[str, int] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "statuses", MappingProxyType(dict(self.statuses)))

    @property
    def cases_per_s(self) -> float:
        return self.n_computed / self.wall_s if self.wall_s > 0 else float("nan")

    def to_dict(self) -> dict:
        return {"out": str(self.out), "n_cases": self.n_cases, "n_skipped": self.n_skipped,
                "n_computed": self.n_computed, "n_groups_run": self.n_groups_run, "wall_s": self.wall_s,
                "compute_s": self.compute_s, "workers": self.workers, "scheduler": self.scheduler,
                "dashboard": self.dashboard, "cases_per_s": self.cases_per_s, "statuses": dict(self.statuses)}


def run_sweep(sweep: Sweep, out: str | os.PathLike, *, scheduler: Any = None, n_workers: int | None = None,
              progress: bool | None = None, groups: Sequence[int] | None = None, on_start=None) -> SweepRun:
    """Run (or resume) ``sweep`` into the folder ``out``.

    Parameters
    ----------
    sweep : Sweep
    out : results folder (created; a folder holding this sweep's parts is resumed)
    scheduler : None or ``"local"`` (a LocalCluster of ``n_workers``), ``"serial"`` (this process, no
        Dask), a Dask scheduler address (``"tcp://host:8786"``) or a ``distributed.Client``
    n_workers : worker processes of the local cluster (default: the machine's cores)
    progress : show a bar with an ETA on stderr (default: when the package logger shows INFO)
    groups : run only these group indices (the others are left for a later run); None: all
    on_start : called with (client or None, dashboard link or None) once the workers are up

    Returns
    -------
    SweepRun
    """
    if not isinstance(sweep, Sweep):
        raise InputError(f"sweep must be a shoulder_drake Sweep, given {type(sweep).__name__}.")
    sweep_dask.check_scheduler(scheduler, n_workers)
    sweep_store.require_scale("a sweep")
    t0 = time.perf_counter()
    out = check_out_dir(out, "out")
    tasks = group_tasks(sweep)
    if groups is not None:
        wanted = set(int(g) for g in groups)
        tasks = [t for t in tasks if t.index in wanted]
    sweep_store.prepare(out, sweep)
    with sweep_store.run_lock(out):
        done = sweep_store.finished_cases(out, sweep.n_cases)
        todo = [t for t in tasks if any(c.case_id not in done for c in t.cases)]
        n_todo = sum(len(t.cases) for t in todo)
        log.info("sweep %s: %d cases (%s), %d finished, %d to compute in %d tasks", sweep.name, sweep.n_cases,
                 sweep.shape_text, len(done), n_todo, len(todo))
        statuses: dict[str, int] = {}
        compute = [0.0]
        label = "serial" if scheduler == sweep_dask.SERIAL else (scheduler if isinstance(scheduler, str) else
                                                                   "local" if scheduler is None else "client")
        if not todo:
            return SweepRun(out=out, n_cases=sweep.n_cases, n_skipped=len(done), n_computed=0, n_groups_run=0,
                            wall_s=time.perf_counter() - t0, compute_s=0.0, workers=0, scheduler=label)
        with sweep_dask.client_for(scheduler, n_workers) as client:
            link = sweep_dask.dashboard_link(client)
            if link:
                log.info("sweep: Dask dashboard at %s", link)
            if on_start is not None:
                on_start(client, link)
            bar = Bar(n_todo, desc="sweep", show=True if progress is None else bool(progress), logger=log)

            def on_result(r: GroupResult) -> None:
                sweep_store.write_part(out, r.index, r.rows)
                compute[0] += r.compute_s
                for row in r.rows:
                    statuses[row["case_status"]] = statuses.get(row["case_status"], 0) + 1
                bar.advance(len(r.rows))

            try:
                sweep_dask.run_tasks(run_group, todo, on_result, client=client, key_prefix=f"sweep-{sweep.key[:12]}")
            finally:
                bar.close()
            workers = sweep_dask.workers_of(client)
    wall = time.perf_counter() - t0
    log.info("sweep %s: %d cases computed in %.1f s (%.2f cases/s)", sweep.name, n_todo, wall, n_todo / wall)
    return SweepRun(out=out, n_cases=sweep.n_cases, n_skipped=len(done), n_computed=n_todo, n_groups_run=len(todo),
                    wall_s=wall, compute_s=compute[0], workers=workers, scheduler=label, dashboard=link,
                    statuses=statuses)


def subset(sweep: Sweep, case_ids: Sequence[int]):
    """The rows of ``case_ids`` computed serially in this process (a DataFrame; for identity checks).

    Each case is computed in a group of its own, so this also checks that a
    case's numbers do not depend on its group.
    """
    pd, _ = sweep_store.require_scale("subset")
    import dataclasses

    wanted = set(int(i) for i in case_ids)
    rows = []
    for t in group_tasks(sweep):
        for c in t.cases:
            if c.case_id in wanted:
                rows += run_group(dataclasses.replace(t, cases=(c,))).rows
    return pd.DataFrame(rows)


__all__ = ["Sweep", "SweepRun", "run_sweep", "load_results", "compare_frames", "subset", "AnatomySpec", "LoadCase",
           "WhatIf", "Case", "sphere_directions"]
