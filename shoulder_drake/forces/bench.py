"""Forces benchmark (``shoulder-drake bench forces``): prints the issue's figures."""

from __future__ import annotations

import time

import numpy as np

from ..anatomy.frames import Pose
from ..anatomy.model import load_anatomy
from ..wrapping import wrap_many
from . import METHODS, ForceProblem, RatioCriterion, solve_asfe, solve_forces, solve_qp
from .cases import elevation_load
from .criteria import QP_METHODS


def bench_forces() -> dict:
    """Time ASFE and the QPs on the default anatomy (wrapping excluded: paths are solved first).

    * ``asfe_ms_per_pose``: median ASFE (full threshold sweep, no stability
      criterion) over scapular-plane elevation 10..80 deg, arm weight;
      ``asfe_first_call_s`` is the one-off load (or first-ever compile) of
      the compiled kernel, excluded from the median.
    * ``qp_ms_per_solve``: median of one QP solve, every criterion, unconstrained.
    * ``qp_stability_ms_per_solve``: the same with the stability-ratio cone.
    * ``comparison_wall_s``: 9 poses (0..80 deg) x all five methods, one core.
    * ``comparison_with_stability_wall_s``: the same plus every method again
      with the stability-ratio criterion (ASFE's cuff-supplement loop, the
      QPs' stability cone).
    """
    a = load_anatomy()
    poses = [Pose(0.0, e, 0.0) for e in np.radians(np.arange(0, 81, 10))]
    sweep = wrap_many(a, poses, progress=False)
    problems = [ForceProblem.from_paths(a, p, elevation_load(p.pose)) for p in sweep]
    t0 = time.perf_counter()
    solve_asfe(problems[1])  # loads (or compiles, the very first time) the numba kernel
    t_first = time.perf_counter() - t0
    t_asfe, t_qp, t_qps = [], [], []
    for prob in problems[1:]:
        t0 = time.perf_counter()
        solve_asfe(prob)
        t_asfe.append(time.perf_counter() - t0)
        for method in QP_METHODS:
            t0 = time.perf_counter()
            solve_qp(prob, method)
            t_qp.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            solve_qp(prob, method, RatioCriterion())
            t_qps.append(time.perf_counter() - t0)
    t0 = time.perf_counter()
    statuses = [solve_forces(prob, method).status for prob in problems for method in METHODS]
    wall = time.perf_counter() - t0
    t0 = time.perf_counter()
    statuses += [solve_forces(prob, method, stab).status for prob in problems for method in METHODS
                 for stab in ("none", "ratio")]
    wall_both = time.perf_counter() - t0
    return {
        "asfe_ms_per_pose": float(np.median(t_asfe) * 1e3),
        "asfe_ms_max": float(np.max(t_asfe) * 1e3),
        "asfe_first_call_s": t_first,
        "qp_ms_per_solve": float(np.median(t_qp) * 1e3),
        "qp_stability_ms_per_solve": float(np.median(t_qps) * 1e3),
        "comparison_wall_s": wall,
        "comparison_with_stability_wall_s": wall_both,
        "comparison_solves": len(statuses),
        "comparison_balanced_fraction": float(np.mean([s == "solved" for s in statuses])),
    }


__all__ = ["bench_forces"]
