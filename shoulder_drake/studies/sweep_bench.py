"""``shoulder-drake bench sweep``: throughput, identity and resume of a 2,000-case sweep on a LocalCluster.

The full spec (:data:`BENCH_SPEC_TOML`: 5 planes x 9 elevations x 3 axial
rotations x 4 hand loads x 2 methods x 2 what-ifs = 2,160 cases, 135 tasks
of 16 cases) runs once on ``LocalCluster(n_workers=2)``
(``cases_per_s_2workers``), and a 100-case subset of it, evenly spread over
the groups, is computed serially in this process, each case in a group of
its own, and compared column by column (``identical_to_serial``; 4 cases
from each of 25 evenly spaced groups, so only 25 poses are wrapped again).

Scaling and resume are measured on the scaling spec
(:data:`SCALING_SPEC_TOML`, 224 cases in 28 tasks of 8: the same factors
on fewer poses and loads), because every case solves an equilibrium
(0.3-1.5 s on this machine class) and the four runs of the full spec would
take hours on 2 shared cores: one worker (``scaling_cases_per_s_1worker``,
and ``overhead_ms_per_case`` = (wall - summed task compute) / cases: the
cluster start, scheduling, transfers and part writes that one worker cannot
overlap with computing), two workers (``scaling_cases_per_s_2workers``,
``speedup_2workers``, and the datasets compared), then ``shoulder-drake
sweep`` in a subprocess with two workers, killed (SIGKILL to its process
group: the client and its workers) once half the cases are on disk, and run
again into the same folder (``resume_ok``: the rerun computed exactly the
missing cases and the dataset equals the uninterrupted one).
``cases_per_s_1worker`` is the full spec's 2-worker rate divided by the
measured speedup.  Pass ``scaling_spec=spec`` to measure everything on the
full spec.

Every comparison leaves out the ``time_*`` columns only.  Rates are wall
clock on a machine that may be shared: the report carries the load average
before and after.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

BENCH_SPEC_TOML = """\
name = "bench sweep: 5 planes x 9 elevations x 3 axial x 4 hand loads x 2 methods x 2 what-ifs"
[poses]
plane_deg = {start = 0, stop = 60, step = 15}
elevation_deg = {start = 20, stop = 100, step = 10}
axial_deg = [-20, 0, 20]
[loads]
hand_load_N = [0, 5, 10, 15]
[methods]
names = ["sum-force2", "sum-stress2"]
stability = ["ratio"]
[[what_ifs]]
name = "intact"
[[what_ifs]]
name = "supraspinatus_tear"
disable = ["SSP1", "SSP2"]
"""

SCALING_SPEC_TOML = """\
name = "bench sweep (scaling): 2 planes x 7 elevations x 2 axial x 2 hand loads x 2 methods x 2 what-ifs"
[poses]
plane_deg = [0, 30]
elevation_deg = {start = 30, stop = 90, step = 10}
axial_deg = [0, 20]
[loads]
hand_load_N = [0, 10]
[methods]
names = ["sum-force2", "sum-stress2"]
stability = ["ratio"]
[[what_ifs]]
name = "intact"
[[what_ifs]]
name = "supraspinatus_tear"
disable = ["SSP1", "SSP2"]
"""

#: Cases of the serial identity subset.
SUBSET = 100


def _parts_cases(out: Path) -> int:
    """Rows in the finished part files (read-only: a live run may be writing into ``out``)."""
    import pyarrow.parquet as pq

    n = 0
    for f in (out / "parts").glob("part-*.parquet") if (out / "parts").is_dir() else []:
        try:
            n += pq.read_metadata(f).num_rows
        except Exception:  # noqa: BLE001 - a part being moved in: count it next time
            pass
    return n


def _subset_ids(sweep, size: int, per_group: int = 4) -> list[int]:
    """``size`` case ids: ``per_group`` spread over each of evenly spaced groups (few poses to wrap again)."""
    from .sweep_run import group_tasks

    groups = group_tasks(sweep)
    k = min(len(groups), -(-size // per_group))
    ids: list[int] = []
    for gi in np.unique(np.linspace(0, len(groups) - 1, k).round().astype(int)):
        cs = groups[gi].cases
        ids += [cs[j].case_id for j in np.unique(np.linspace(0, len(cs) - 1, min(per_group, len(cs))).round()
                                                 .astype(int))]
    return sorted(ids)[:size]


def _killed_run(spec: Path, out: Path, n_cases: int, fraction: float, timeout_s: float) -> int:
    """Start ``shoulder-drake sweep`` with 2 workers, SIGKILL it (and its workers) once ``fraction`` is on disk;
    returns the finished cases left behind."""
    cmd = [sys.executable, "-m", "shoulder_drake.cli", "sweep", str(spec), "--out", str(out), "--workers", "2", "-q"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    t0 = time.perf_counter()
    try:
        while proc.poll() is None and time.perf_counter() - t0 < timeout_s:
            time.sleep(0.5)
            if _parts_cases(out) >= fraction * n_cases:
                break
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    time.sleep(1.0)  # let the killed workers' processes disappear
    return _parts_cases(out)


def bench_sweep(spec: str | os.PathLike | None = None, out: str | os.PathLike | None = None,
                subset_size: int = SUBSET, kill_fraction: float = 0.5,
                scaling_spec: str | os.PathLike | None = None) -> dict:
    """Run the measurements (module docstring); returns the report (plain JSON-ready dict)."""
    from .sweep import Sweep, compare_frames, load_results, run_sweep, subset

    with tempfile.TemporaryDirectory(prefix="bench_sweep_", dir=out) as tmp:
        root = Path(tmp)
        full_path, scale_path = root / "spec.toml", root / "scaling.toml"
        full_path.write_text(Path(spec).read_text(encoding="utf-8") if spec else BENCH_SPEC_TOML, encoding="utf-8")
        scale_path.write_text(Path(scaling_spec).read_text(encoding="utf-8") if scaling_spec else SCALING_SPEC_TOML,
                              encoding="utf-8")
        sw, ss = Sweep.from_toml(full_path), Sweep.from_toml(scale_path)
        n, m = sw.n_cases, ss.n_cases
        load0 = os.getloadavg()[0]
        # scaling first (the cluster starts cold in each run, as a user's would)
        r1 = run_sweep(ss, root / "s1", n_workers=1, progress=False)
        r2 = run_sweep(ss, root / "s2", n_workers=2, progress=False)
        d1, d2 = load_results(root / "s1"), load_results(root / "s2")
        diff12 = compare_frames(d1, d2)
        left = _killed_run(scale_path, root / "killed", m, kill_fraction, timeout_s=max(600.0, 4 * r2.wall_s))
        r3 = run_sweep(ss, root / "killed", n_workers=2, progress=False)
        d3 = load_results(root / "killed")
        diff3 = compare_frames(d3, d1)
        load1 = os.getloadavg()[0]
        rf = run_sweep(sw, root / "full", n_workers=2, progress=False)
        df = load_results(root / "full")
        ids = _subset_ids(sw, subset_size)
        t0 = time.perf_counter()
        ds = subset(sw, ids)
        t_serial = time.perf_counter() - t0
        diff_s = compare_frames(ds, df[df["case_id"].isin(ids)])
        load2 = os.getloadavg()[0]
    rate1, rate2 = m / r1.wall_s, m / r2.wall_s
    speedup = rate2 / rate1
    full_rate2 = n / rf.wall_s
    return {
        "cases": n, "tasks": rf.n_groups_run, "spec": sw.shape_text,
        "cases_per_s_2workers": full_rate2, "cases_per_s_1worker": full_rate2 / speedup,
        "wall_s_2workers": rf.wall_s, "full_rows": len(df), "full_statuses": dict(rf.statuses),
        "identical_to_serial": not diff_s and len(ds) == len(ids), "serial_subset_cases": len(ids),
        "serial_subset_s": t_serial,
        "scaling_cases": m, "scaling_tasks": r1.n_groups_run, "scaling_spec": ss.shape_text,
        "scaling_cases_per_s_1worker": rate1, "scaling_cases_per_s_2workers": rate2, "speedup_2workers": speedup,
        "scaling_wall_s_1worker": r1.wall_s, "scaling_wall_s_2workers": r2.wall_s,
        "compute_s_per_case": r1.compute_s / m, "overhead_ms_per_case": 1e3 * (r1.wall_s - r1.compute_s) / m,
        "identical_1_vs_2_workers": not diff12,
        "resume_ok": (not diff3 and r3.n_skipped == left and r3.n_computed == m - left and len(d3) == m),
        "killed_after_cases": left, "resumed_cases": r3.n_computed,
        "differing_columns": sorted(set(diff12) | set(diff_s) | set(diff3)),
        "load_average_start": load0, "load_average_after_scaling": load1, "load_average_end": load2,
        "cpus": os.cpu_count(),
    }


__all__ = ["bench_sweep", "BENCH_SPEC_TOML", "SCALING_SPEC_TOML"]
