"""The stability map: the largest hand load, per pose and per direction, that the muscles balance with a stable joint.

For each pose, articular variant, what-if and force method, and each
direction of a hand load on a sphere (:func:`~.sweep_spec.sphere_directions`,
26 by default: the cube's faces, edges and corners, in the thorax frame T,
applied at the hand, 0.6 m along the humerus, on top of the arm weight),
the capacity is found by bisection on the magnitude against *feasibility*:
the force method balances the load (status ``solved``) **and** the joint
reaction meets the contact model's load-dependent stability limits, which
the method enforces (``stability="ratio"``, the elevation study's limits
with their 5 % margin; the table is extended for each load's compression as
in the sweep).  This answers "after this repair, which loads and positions
are unsafe?".

Decisions:

* Bracket [0, ``max_load_N``], bisection to ``tol_N``: the capacity
  reported is the largest magnitude found feasible.  ``status``:
  ``bracketed`` (capacity within ``tol_N`` of the limit), ``above_max``
  (feasible at ``max_load_N``: the capacity is at least that), or
  ``unstable_unloaded`` (not even the arm weight alone is feasible:
  capacity 0).
* Feasibility need not be monotone in the magnitude (a load along gravity
  first unloads the arm weight's moment, then adds to it; ASFE's heuristic
  can fail where a larger load succeeds).  Bisection finds *a* boundary
  between the last feasible and the first infeasible magnitude it tried; the
  magnitudes probed are deterministic, so the map is reproducible.
* A load whose reaction's compression lies beyond the contact model's
  usable stability table (past the last ladder row at which every
  direction still resists, see :func:`~.sweep_run.case_forces`) counts as
  infeasible (``failure = "beyond_table"``): the limits there are unknown,
  and clamping them would overstate the capacity.  No
  equilibrium is solved: the limits are the contact model's own (stability
  ratios), which is what "stable" means in the force stage.
* The work runs on the sweep's engine: one task per (pose, articular
  variant), sharing each worker's paths, plant and stability table
  (:mod:`.sweep_run`), on Dask or serially (:mod:`.sweep_dask`).
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field

import numpy as np

from .._log import Bar, get_logger
from ..anatomy.articular import ArticularParameters
from ..anatomy.frames import Pose
from ..errors import InputError
from . import sweep_dask
from .sweep_spec import AnatomySpec, LoadCase, WhatIf, sphere_directions

log = get_logger(__name__)

DEFAULT_MAX_LOAD_N = 150.0
DEFAULT_TOL_N = 1.0
STATUSES = ("bracketed", "above_max", "unstable_unloaded")


@dataclass(frozen=True, kw_only=True)
class CapacityRow:
    """One direction at one pose, what-if and method.

    capacity_N : the largest feasible hand-load magnitude found, N (0 if the unloaded arm is not feasible)
    first_infeasible_N : the smallest infeasible magnitude probed, N (NaN with ``above_max``)
    failure : the force status (or ``unstable``) at ``first_infeasible_N``
    """

    plane_of_elevation_rad: float
    elevation_rad: float
    axial_rotation_rad: float
    what_if: str
    disable: str
    method: str
    direction_T_x: float
    direction_T_y: float
    direction_T_z: float
    capacity_N: float
    first_infeasible_N: float
    status: str
    failure: str
    evaluations: int
    time_s: float


@dataclass(frozen=True, kw_only=True)
class MapTask:
    index: int
    anatomy: AnatomySpec
    articular: ArticularParameters
    pose: Pose
    what_ifs: tuple[WhatIf, ...]
    methods: tuple[str, ...]
    directions_T: tuple[tuple[float, float, float], ...]
    max_load_N: float
    tol_N: float
    margin: float


def _feasible(ctx, anatomy, paths, pose: Pose, w: WhatIf, method: str, u, magnitude: float, margin: float):
    from ..forces import ForceProblem
    from .sweep_run import case_forces

    load = LoadCase(kind="hand", magnitude_N=magnitude, direction_T=u).load_at(pose)
    prob = ForceProblem.from_paths(anatomy, paths, load, disable=w.disable, glenoid=ctx.socket)
    sol, _, _, _, beyond = case_forces(ctx, prob, method, "ratio", margin)
    ok = bool(sol.balanced) and bool(sol.stable) and not beyond
    return ok, ("feasible" if ok else (sol.status if not sol.balanced else
                                       "beyond_table" if beyond else "unstable"))


def capacity(ctx, anatomy, paths, pose: Pose, w: WhatIf, method: str, u, *, max_load_N: float, tol_N: float,
             margin: float) -> tuple[float, float, str, str, int]:
    """(capacity N, first infeasible N, status, failure, evaluations) of one direction (module docstring)."""
    n = 1
    ok, why = _feasible(ctx, anatomy, paths, pose, w, method, u, 0.0, margin)
    if not ok:
        return 0.0, 0.0, "unstable_unloaded", why, n
    n += 1
    ok, why_hi = _feasible(ctx, anatomy, paths, pose, w, method, u, max_load_N, margin)
    if ok:
        return max_load_N, float("nan"), "above_max", "", n
    lo, hi = 0.0, max_load_N
    while hi - lo > tol_N:
        mid = 0.5 * (lo + hi)
        ok, why = _feasible(ctx, anatomy, paths, pose, w, method, u, mid, margin)
        n += 1
        if ok:
            lo = mid
        else:
            hi, why_hi = mid, why
    return lo, hi, "bracketed", why_hi, n


def run_map_task(task: MapTask) -> list[dict]:
    """Every (what-if, method, direction) at one pose and articular variant (the Dask task function)."""
    from .sweep_run import _anatomy, _contact, _paths

    anatomy = _anatomy(task.anatomy)
    ctx = _contact(task.anatomy, task.articular)
    paths = _paths(task.anatomy, task.pose, task.articular)
    rows = []
    for w in task.what_ifs:
        for m in task.methods:
            for u in task.directions_T:
                t0 = time.perf_counter()
                cap, bad, status, failure, n = capacity(ctx, anatomy, paths, task.pose, w, m, u,
                                                        max_load_N=task.max_load_N, tol_N=task.tol_N,
                                                        margin=task.margin)
                rows.append(asdict(CapacityRow(
                    plane_of_elevation_rad=task.pose.plane_of_elevation, elevation_rad=task.pose.elevation,
                    axial_rotation_rad=task.pose.axial_rotation, what_if=w.name, disable=",".join(w.disable),
                    method=m, direction_T_x=u[0], direction_T_y=u[1], direction_T_z=u[2], capacity_N=cap,
                    first_infeasible_N=bad, status=status, failure=failure, evaluations=n,
                    time_s=time.perf_counter() - t0)))
    return rows


@dataclass(frozen=True, kw_only=True, eq=False)
class StabilityMap:
    """The map as a pandas DataFrame (one :class:`CapacityRow` per row) and what produced it."""

    frame: object
    parameters: dict = field(default_factory=dict)
    wall_s: float = 0.0

    def weakest(self):
        """Per pose, what-if and method: the smallest capacity over the directions and its direction."""
        df = self.frame
        keys = ["plane_of_elevation_rad", "elevation_rad", "axial_rotation_rad", "what_if", "method"]
        idx = df.groupby(keys, sort=True)["capacity_N"].idxmin()
        return df.loc[idx].reset_index(drop=True)


def stability_map(poses, *, what_ifs=(WhatIf(),), methods=("sum-stress2",), directions_T=None,
                  anatomy: AnatomySpec | None = None, max_load_N: float = DEFAULT_MAX_LOAD_N,
                  tol_N: float = DEFAULT_TOL_N, stability_margin: float = 0.95, scheduler=None,
                  n_workers: int | None = None, progress: bool | None = None) -> StabilityMap:
    """Hand-load capacity per pose x direction x what-if x method (module docstring).

    Parameters
    ----------
    poses : sequence of Pose
    what_ifs : WhatIf (segments disabled, articular parameters), e.g. ``WhatIf(name="ssp_tear",
        disable=("SSP1", "SSP2"))``
    methods : force methods (``shoulder_drake.forces.METHODS``)
    directions_T : (n, 3) unit vectors in the thorax frame (default the 26 sphere directions)
    anatomy : AnatomySpec (default the packaged anatomy)
    max_load_N, tol_N : bisection bracket top and tolerance, N
    scheduler, n_workers : as :func:`~.sweep.run_sweep` (``"serial"``, None / ``"local"``, an address, a Client)

    Returns
    -------
    StabilityMap
    """
    from ..forces import METHODS
    from .sweep_store import require_scale

    pd, _ = require_scale("stability_map")
    poses = tuple(poses)
    if not poses or not all(isinstance(p, Pose) for p in poses):
        raise InputError(f"poses must be a non-empty sequence of Pose, given {poses!r:.80}.")
    what_ifs, methods = tuple(what_ifs), tuple(methods)
    if not what_ifs or not all(isinstance(w, WhatIf) for w in what_ifs):
        raise InputError("what_ifs must be a non-empty sequence of WhatIf.")
    bad = [m for m in methods if m not in METHODS]
    if not methods or bad:
        raise InputError(f"methods must be drawn from {list(METHODS)}, given {list(methods)}.")
    dirs = sphere_directions(26) if directions_T is None else np.asarray(directions_T, float)
    if dirs.ndim != 2 or dirs.shape[1] != 3 or not np.all(np.isfinite(dirs)) or \
            np.any(np.linalg.norm(dirs, axis=1) < 1e-9):
        raise InputError(f"directions_T must be (n, 3) finite non-zero vectors, given shape {dirs.shape}.")
    dirs = dirs / np.linalg.norm(dirs, axis=1)[:, None]
    if not (np.isfinite(max_load_N) and max_load_N > 0 and np.isfinite(tol_N) and 0 < tol_N < max_load_N):
        raise InputError(f"need max_load_N > tol_N > 0, given max_load_N={max_load_N!r}, tol_N={tol_N!r}.")
    sweep_dask.check_scheduler(scheduler, n_workers)
    anatomy = anatomy or AnatomySpec()
    by_art: dict[ArticularParameters, list[WhatIf]] = {}
    for w in what_ifs:
        by_art.setdefault(w.articular, []).append(w)
    tasks = [MapTask(index=i, anatomy=anatomy, articular=art, pose=p, what_ifs=tuple(ws), methods=methods,
                     directions_T=tuple(tuple(float(x) for x in u) for u in dirs), max_load_N=float(max_load_N),
                     tol_N=float(tol_N), margin=float(stability_margin))
             for i, (art, ws, p) in enumerate((a, ws, p) for a, ws in by_art.items() for p in poses)]
    t0 = time.perf_counter()
    rows: list[dict] = []
    bar = Bar(len(tasks), desc="stability map", show=True if progress is None else bool(progress), logger=log)
    try:
        with sweep_dask.client_for(scheduler, n_workers) as client:
            link = sweep_dask.dashboard_link(client)
            if link:
                log.info("stability map: Dask dashboard at %s", link)

            def keep(r: list[dict]) -> None:
                rows.extend(r)
                bar.advance()

            sweep_dask.run_tasks(run_map_task, tasks, keep, client=client, key_prefix=f"stability-map-{time.time_ns()}")
    finally:
        bar.close()
    df = pd.DataFrame(rows)
    keys = ["plane_of_elevation_rad", "elevation_rad", "axial_rotation_rad", "what_if", "method", "direction_T_x",
            "direction_T_y", "direction_T_z"]
    df = df.sort_values(keys, kind="stable").reset_index(drop=True)
    params = {"max_load_N": float(max_load_N), "tol_N": float(tol_N), "stability_margin": float(stability_margin),
              "methods": list(methods), "what_ifs": [{"name": w.name, "disable": list(w.disable),
                                                       "articular": asdict(w.articular)} for w in what_ifs],
              "n_directions": len(dirs), "n_poses": len(poses), "anatomy": asdict(anatomy),
              "load": "hand load at 0.6 m along the humerus, direction in the thorax frame, plus the arm weight"}
    return StabilityMap(frame=df, parameters=params, wall_s=time.perf_counter() - t0)


__all__ = ["stability_map", "StabilityMap", "CapacityRow", "capacity", "DEFAULT_MAX_LOAD_N", "DEFAULT_TOL_N",
           "STATUSES"]
