"""Wrapping benchmark: the timings ``shoulder-drake bench wrapping`` reports (returned as a dict)."""

from __future__ import annotations

import json
import subprocess
import sys
import time

import numpy as np

from ..anatomy.frames import Pose
from ..anatomy.model import load_anatomy
from .sweep import wrap_many
from .types import WrapOptions
from .wrapper import Wrapper


#: Poses in the benchmark's warm sweep (1 deg steps).
DEFAULT_POSES = 100
#: New processes timed for the cold pose (their median is reported: one is at the mercy of the machine).
COLD_PROCESSES = 5


def bench_wrapping(n_poses: int = DEFAULT_POSES, max_elevation_rad: float = np.radians(120.0)) -> dict:
    """Time the wrapper on the default anatomy.

    * ``cold_pose_s``: in a new process (the caches filled first, the
      package imported), the anatomy loaded, a :class:`Wrapper` built
      (distance fields loaded from the disk cache) and all 27 segments
      solved at 30 deg scapular-plane elevation (rest routes plus
      continuation); ``cold_pose_field_load_s`` is the wrapper's part.  (In
      the process that filled the caches numba and everything the first
      wrapper imported would already be started: not cold.)  The median of
      :data:`COLD_PROCESSES` such processes (each in ``cold_pose_s_each``).
    * ``warm_median_ms_per_segment_pose`` / ``warm_p95_...``: per-pose wall
      time / 27 over an ``n_poses`` sweep of scapular-plane elevation
      0..120 deg, warm-started (one core).
    * ``sweep_wall_s_1proc`` / ``_2proc``: wall time of that sweep.
    """
    anatomy = load_anatomy()
    idx = list(range(len(Wrapper(anatomy, WrapOptions()).ids)))  # the fields on disk
    _cold_pose()  # and the rest routes
    colds = []
    for _ in range(COLD_PROCESSES):
        out = subprocess.run([sys.executable, "-c", "import json; from shoulder_drake.wrapping.bench import "
                              "_cold_pose; print(json.dumps(_cold_pose()))"], capture_output=True, text=True, check=True)
        colds.append(json.loads(out.stdout.strip().splitlines()[-1]))
    cold, t_load = (float(np.median([c[i] for c in colds])) for i in (0, 1))
    poses = [Pose(0.0, e, 0.0) for e in np.linspace(0.0, max_elevation_rad, n_poses)]
    wrap_many(anatomy, poses[:3], progress=False)  # import and allocation warm-up
    t0 = time.perf_counter()
    res = wrap_many(anatomy, poses, processes=1, progress=False)
    wall1 = time.perf_counter() - t0
    t0 = time.perf_counter()
    res2 = wrap_many(anatomy, poses, processes=2, progress=False)
    wall2 = time.perf_counter() - t0
    per = np.array([r.wall_time_s for r in res[1:]]) / len(idx) * 1e3  # the first pose is a continuation
    same = all(np.allclose(a.lengths_m, b.lengths_m, atol=0, rtol=0) for a, b in zip(res, res2))
    return {
        "cold_pose_s": cold,
        "cold_pose_field_load_s": t_load,
        "cold_pose_s_each": [c[0] for c in colds],
        "warm_median_ms_per_segment_pose": float(np.median(per)),
        "warm_p95_ms_per_segment_pose": float(np.percentile(per, 95)),
        "sweep_wall_s_1proc": wall1,
        "sweep_wall_s_2proc": wall2,
        "n_poses": n_poses,
        "n_segments": len(idx),
        "converged_fraction": float(np.mean([p.converged for r in res for p in r])),
        "route_events": int(sum(p.route_event == "route_change" for r in res for p in r)),
        "same_result_1_and_2_processes": bool(same),
    }


def _cold_pose() -> tuple[float, float]:
    """(seconds for anatomy + wrapper + the 30 deg pose, seconds for the wrapper alone): see :func:`bench_wrapping`."""
    t0 = time.perf_counter()
    anatomy = load_anatomy()
    t1 = time.perf_counter()
    w = Wrapper(anatomy, WrapOptions())
    t_load = time.perf_counter() - t1
    idx = list(range(len(w.ids)))
    pose = Pose(0.0, np.radians(30.0), 0.0)
    solved, iters = w.continuation(idx, pose.R_JH)
    w.assemble(idx, pose, pose.R_JH, solved, iters)
    return time.perf_counter() - t0, t_load


__all__ = ["bench_wrapping"]
