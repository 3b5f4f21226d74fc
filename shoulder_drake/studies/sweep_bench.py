"""``shoulder-drake bench sweep``: throughput, identity and resume of a 2,000-case sweep on a LocalCluster.

Four runs of the same spec (:data:`BENCH_SPEC_TOML`: 5 planes x 9
elevations x 3 axial rotations x 4 hand loads x 2 methods x 2 what-ifs =
2,160 cases, 135 tasks of 16 cases):

1. one worker (``LocalCluster(n_workers=1)``) -> ``cases_per_s_1worker`` and
   ``overhead_ms_per_case`` = (wall - summed task compute) / cases: the
   cluster start, scheduling, transfers and part writes that one worker
   cannot overlap with computing;
2. two workers -> ``cases_per_s_2workers``, ``speedup``, and the two datasets
   compared column by column (``identical_1_vs_2_workers``);
3. a 100-case subset, evenly spread over the case ids, computed serially in
   this process, each case in a group of its own -> ``identical_to_serial``;
4. ``shoulder-drake sweep`` in a subprocess with two workers, killed
   (SIGKILL to its process group: the client and its workers) once half the
   cases are on disk, then run again into the same folder ->
   ``resume_ok`` (the rerun computed exactly the cases that were missing,
   and the dataset equals run 1).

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
                subset_size: int = SUBSET, kill_fraction: float = 0.5) -> dict:
    """Run the four measurements (module docstring); returns the report (plain JSON-ready dict)."""
    from .sweep import Sweep, compare_frames, load_results, run_sweep, subset

    with tempfile.TemporaryDirectory(prefix="bench_sweep_", dir=out) as tmp:
        root = Path(tmp)
        spec_path = root / "spec.toml"
        spec_path.write_text(Path(spec).read_text(encoding="utf-8") if spec else BENCH_SPEC_TOML, encoding="utf-8")
        sw = Sweep.from_toml(spec_path)
        n = sw.n_cases
        load0 = os.getloadavg()[0]
        r1 = run_sweep(sw, root / "w1", n_workers=1, progress=False)
        r2 = run_sweep(sw, root / "w2", n_workers=2, progress=False)
        d1, d2 = load_results(root / "w1"), load_results(root / "w2")
        diff12 = compare_frames(d1, d2)
        ids = np.unique(np.linspace(0, n - 1, min(subset_size, n)).round().astype(int)).tolist()
        t0 = time.perf_counter()
        ds = subset(sw, ids)
        t_serial = time.perf_counter() - t0
        diff_s = compare_frames(ds, d1[d1["case_id"].isin(ids)])
        left = _killed_run(spec_path, root / "killed", n, kill_fraction, timeout_s=max(600.0, 4 * r2.wall_s))
        r3 = run_sweep(sw, root / "killed", n_workers=2, progress=False)
        d3 = load_results(root / "killed")
        diff3 = compare_frames(d3, d1)
        load1 = os.getloadavg()[0]
    rate1, rate2 = n / r1.wall_s, n / r2.wall_s
    return {
        "cases": n, "tasks": r1.n_groups_run, "spec": sw.shape_text,
        "cases_per_s_1worker": rate1, "cases_per_s_2workers": rate2, "speedup_2workers": rate2 / rate1,
        "wall_s_1worker": r1.wall_s, "wall_s_2workers": r2.wall_s,
        "compute_s_per_case": r1.compute_s / n,
        "overhead_ms_per_case": 1e3 * (r1.wall_s - r1.compute_s) / n,
        "identical_1_vs_2_workers": not diff12, "identical_to_serial": not diff_s and len(ds) == len(ids),
        "serial_subset_cases": len(ids), "serial_subset_s": t_serial,
        "resume_ok": (not diff3 and r3.n_skipped == left and r3.n_computed == n - left and len(d3) == n),
        "killed_after_cases": left, "resumed_cases": r3.n_computed,
        "differing_columns": sorted(set(diff12) | set(diff_s) | set(diff3)),
        "statuses": dict(r1.statuses), "load_average_before": load0, "load_average_after": load1,
        "cpus": os.cpu_count(),
    }


__all__ = ["bench_sweep", "BENCH_SPEC_TOML"]
