"""Wrapping benchmark: the timings ``shoulder-drake bench wrapping`` reports (returned as a dict)."""

from __future__ import annotations

import time

import numpy as np

from ..anatomy.frames import Pose
from ..anatomy.model import load_anatomy
from .sweep import wrap_many
from .types import WrapOptions
from .wrapper import Wrapper


#: Poses in the benchmark's warm sweep (1 deg steps).
DEFAULT_POSES = 100


def bench_wrapping(n_poses: int = DEFAULT_POSES, max_elevation_rad: float = np.radians(120.0)) -> dict:
    """Time the wrapper on the default anatomy.

    * ``cold_pose_s``: a fresh :class:`Wrapper` (distance fields loaded from
      the disk cache, built first if absent) solves all 27 segments at
      30 deg scapular-plane elevation: rest solve plus continuation.
    * ``warm_median_ms_per_segment_pose`` / ``warm_p95_...``: per-pose wall
      time / 27 over an ``n_poses`` sweep of scapular-plane elevation
      0..120 deg, warm-started (one core).
    * ``sweep_wall_s_1proc`` / ``_2proc``: wall time of that sweep.
    """
    anatomy = load_anatomy()
    opts = WrapOptions()
    Wrapper(anatomy, opts)  # make sure the fields are on disk
    t0 = time.perf_counter()
    w = Wrapper(anatomy, opts)
    t_load = time.perf_counter() - t0
    idx = list(range(len(w.ids)))
    t0 = time.perf_counter()
    pose = Pose(0.0, np.radians(30.0), 0.0)
    solved, iters = w.continuation(idx, pose.R_JH)
    w.assemble(idx, pose, pose.R_JH, solved, iters)
    cold = time.perf_counter() - t0 + t_load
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


__all__ = ["bench_wrapping"]
