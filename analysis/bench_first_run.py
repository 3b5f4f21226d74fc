"""First-run timings (issue 14's "empty cache" rows): each in a new process with empty caches.

* ``first_wrap_s``: ``load_anatomy()`` and a first ``wrap_many`` of three poses, with
  ``SHOULDER_DRAKE_CACHE`` and ``NUMBA_CACHE_DIR`` pointing at empty folders (the anatomy and
  the distance fields are built and the kernels compiled);
* ``main_job_s``: the main job as a user runs it, ``shoulder-drake elevation --out D``, with the
  same empty folders (the stability table is computed too), its whole process;
* ``main_job_cpu_s``: that process's CPU time (user + system) with its children's: on two cores the
  wall time cannot fall below half of it.

Usage: ``python analysis/bench_first_run.py [--repeat N] [--json]``.  Takes ~1 min per repeat.
The user's own caches are never touched.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time

_FIRST_WRAP = ("import numpy as np, shoulder_drake as sd\n"
               "sd.wrap_many(sd.load_anatomy(), [sd.Pose(0.0, np.radians(e), 0.0) for e in (0.0, 40.0, 80.0)])\n")


def _timed(cmd: list[str], env: dict) -> tuple[float, float]:
    """(wall s, user + system CPU s of the finished children) of one command."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    r = subprocess.run(cmd, env=env, capture_output=True, text=True)
    if r.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed (exit {r.returncode}):\n{r.stderr[-3000:]}")
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def first_run() -> dict[str, float]:
    """One repeat of the two timings, each on its own empty caches."""
    out: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, cmd in (("first_wrap", [sys.executable, "-c", _FIRST_WRAP]),
                          ("main_job", [sys.executable, "-m", "shoulder_drake.cli", "elevation", "-q",
                                        "--out", os.path.join(tmp, "D")])):
            env = dict(os.environ, SHOULDER_DRAKE_CACHE=os.path.join(tmp, f"{name}_cache"),
                       NUMBA_CACHE_DIR=os.path.join(tmp, f"{name}_numba"))
            wall, cpu = _timed(cmd, env)
            out[f"{name}_s"] = wall
            out[f"{name}_cpu_s"] = cpu
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=1, help="repeats (median reported; default 1)")
    ap.add_argument("--json", action="store_true", help="print JSON")
    args = ap.parse_args(argv)
    if args.repeat < 1:
        ap.error(f"--repeat must be >= 1, given {args.repeat}")
    runs = []
    for k in range(args.repeat):
        runs.append(first_run())
        if not args.json:
            print(f"repeat {k + 1}/{args.repeat}: " + ", ".join(f"{n} {v:.1f}" for n, v in runs[-1].items()),
                  flush=True)
    summary = {n: statistics.median(r[n] for r in runs) for n in runs[0]}
    summary["repeats"] = args.repeat
    summary["cpus"] = os.cpu_count()
    if args.json:
        print(json.dumps(summary))
    else:
        print("median: " + ", ".join(f"{n} {v:.1f}" if isinstance(v, float) else f"{n} {v}"
                                     for n, v in summary.items()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
