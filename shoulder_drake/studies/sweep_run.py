"""The work of one sweep task: a group of cases that share a pose and an articular variant.

:func:`run_group` is what a Dask worker (or the serial runner) executes.
It needs, per worker process, built once and reused by every task that
asks for the same content (module-level LRU caches, keyed by the frozen
recipes, which hash by content):

* the anatomy (:func:`_anatomy`, from its :class:`~.sweep_spec.AnatomySpec`);
* the contact plant of each articular variant and its stability-table rows
  (:func:`_contact`; rows come from the disk cache, content-keyed, written
  atomically, so workers that need the same row share it safely);
* the wrapped paths of each pose and articular variant (:func:`_paths`:
  the paths wrap over the variant's joint, as the contact model does;
  what-ifs that only disable segments share them).

Per case: the load at the pose, the force problem with the what-if's
disabled segments, judged in the articular variant's socket frame; forces
under the contact model's load-dependent limits (:func:`case_forces`) and
the head's static equilibrium, made into the elevation study's own
:class:`~.results.StudyRow` (by the study's row builder, so the columns
follow ``StudyRow`` whatever its fields).

Design decisions:

* *A case's numbers depend on that case only.*  The wrapping is solved
  from rest at the pose (:func:`~shoulder_drake.wrapping.wrap`), the
  equilibrium starts from the unloaded seat, and the stability table is
  extended for the case's own compression (the elevation study's fixed
  ladder of rows).  So a case gives the same row in any grouping, on any
  worker, serial or distributed, in a full run or a resumed one (tested
  column by column, all but the ``time_*`` columns).  The price is the cold
  equilibrium solve per case (no warm start from a neighbour).
* Bad input found in a case (a disabled id the anatomy lacks, a load its
  methods refuse) is a named error in the case's row (``case_status =
  "error"``, ``error``), not a crash of the run; anything else is a bug and
  stops the run.
"""

from __future__ import annotations

import dataclasses
import functools
import logging
import time
from dataclasses import dataclass, fields

import numpy as np

from .._version import __version__
from ..anatomy.articular import ArticularParameters
from ..anatomy.frames import Pose
from ..errors import ShoulderDrakeError
from .sweep_spec import AnatomySpec, LoadCase, WhatIf

#: Cached per worker process (poses: the paths of 27 segments are ~100 kB each).
PATHS_CACHE_SIZE = 512
PLANTS_CACHE_SIZE = 16
#: Most cases in one task (a pose's group is cut into chunks beyond this; see :func:`group_tasks`).
MAX_TASK_CASES = 64


@dataclass(frozen=True, kw_only=True)
class CaseTask:
    """What varies inside a group: the case's id, what-if, load, method and stability criterion."""

    case_id: int
    what_if: WhatIf
    load: LoadCase
    method: str
    stability: str


@dataclass(frozen=True, kw_only=True)
class GroupTask:
    """One Dask task: the cases at one pose and articular variant (small: it travels to a worker)."""

    index: int
    anatomy: AnatomySpec
    articular: ArticularParameters
    pose: Pose
    cases: tuple[CaseTask, ...]
    stability_margin: float
    body_mass_kg: float


@dataclass(frozen=True, kw_only=True)
class GroupResult:
    """Rows of a group (one dict per case, columns as :func:`case_row`) and the seconds spent computing."""

    index: int
    rows: tuple[dict, ...]
    compute_s: float


@functools.lru_cache(maxsize=8)
def _anatomy(spec: AnatomySpec):
    return spec.load()


@dataclass(eq=False)
class _Contact:
    """A worker's contact plant for one articular variant, its socket and its stability-table rows."""

    cp: object
    socket: object
    frame: tuple
    rows: dict

    def row(self, compression_N: float):
        """Stability ratios at one compression (the disk cache first; computed and stored if missing)."""
        from ..contact.stability import stability_table

        if compression_N not in self.rows:
            self.rows[compression_N] = stability_table(self.cp, [compression_N], processes=1, frame=self.frame,
                                                       cache=True)[0]
        return self.rows[compression_N]


@functools.lru_cache(maxsize=PLANTS_CACHE_SIZE)
def _contact(spec: AnatomySpec, articular: ArticularParameters) -> _Contact:
    from ..contact.plant import build_plant

    cp = build_plant(_anatomy(spec), articular)
    socket = cp.socket_glenoid
    return _Contact(cp=cp, socket=socket, frame=(socket.normal, socket.superior, socket.anterior), rows={})


@functools.lru_cache(maxsize=PATHS_CACHE_SIZE)
def _paths(spec: AnatomySpec, pose: Pose, articular: ArticularParameters):
    """The paths at a pose, wrapped over the articular variant's joint (the contact model's geometry)."""
    from ..wrapping import WrapOptions, wrap

    return wrap(_anatomy(spec), pose, options=WrapOptions(articular=articular))


def case_forces(ctx: _Contact, problem, method: str, stability: str, margin: float):
    """Forces of one case under the load-dependent limits, the table extended for this case's compression.

    The limits at the elevation study's compressions are used first; while
    the solution's compression exceeds the table, the next row of the
    study's fixed ladder (:data:`~.elevation.EXTENSION_COMPRESSIONS_N`) is
    added and the case solved again (the study does the same over all its
    poses at once).  A ladder row the contact model cannot give (a direction
    whose ratio is 0 at that compression: the socket no longer resists
    there) is not used: the limits stay clamped at the last usable row, and
    the case says so (``beyond``).  With ``stability="none"`` the forces are
    unconstrained and judged by the same limits.

    Returns
    -------
    (ForceSolution, seconds of the last solve, criterion, top compression of the table used N,
    beyond: the solution's compression exceeds that top)
    """
    from ..forces import solve_forces
    from .elevation import EXTENSION_COMPRESSIONS_N, STABILITY_COMPRESSIONS_N, _criterion

    comps = list(STABILITY_COMPRESSIONS_N)
    rows = [ctx.row(c) for c in comps]
    while True:
        crit = _criterion(comps, rows, margin)
        t0 = time.perf_counter()
        sol = solve_forces(problem, method, crit if stability == "ratio" else None)
        t_f = time.perf_counter() - t0
        c = sol.compression_N
        beyond = bool(np.isfinite(c) and c > comps[-1])
        ladder = [x for x in EXTENSION_COMPRESSIONS_N if x > comps[-1]]
        if not beyond or not ladder:
            return sol, t_f, crit, comps[-1], beyond
        nxt = next((x for x in ladder if x >= c), ladder[-1])
        row = ctx.row(nxt)
        lim = np.asarray(row.limits, float)
        if not (np.all(np.isfinite(lim)) and np.all(lim > 0)):
            return sol, t_f, crit, comps[-1], beyond
        comps.append(nxt)
        rows.append(row)


@functools.lru_cache(maxsize=64)
def _setup(spec: AnatomySpec, method: str, stability: str, margin: float, body_mass_kg: float):
    """The elevation study's validated setup for one method and criterion (its row builder reads it)."""
    from .elevation import _validate

    return _validate(_anatomy(spec), [0.0], method, load=None, hand_load_N=0.0, disable=(),
                     body_mass_kg=body_mass_kg, articular=None, stability=stability, stability_margin=margin,
                     stability_compressions_N=None, processes=1)


def study_row(spec: AnatomySpec, ctx: _Contact, pose: Pose, method: str, stability: str, margin: float,
              body_mass_kg: float, sol, t_f: float, crit):
    """The elevation study's :class:`StudyRow` for one solved case (its equilibrium solved from the seat)."""
    from .elevation import _rows
    from .elevation import log as study_log

    s = dataclasses.replace(_setup(spec, method, stability, margin, body_mass_kg), poses=(pose,),
                            elevations_rad=np.array([pose.elevation]))
    level = study_log.level
    study_log.setLevel(logging.WARNING)  # the study logs each (one-pose) call: noise at this scale
    try:
        rows, _, equilibria = _rows(ctx.cp, s, {(method, 0): (sol, t_f)}, crit, ctx.socket)
    finally:
        study_log.setLevel(level)
    return rows[0], equilibria[0]


def row_columns(row, ids: tuple[str, ...]) -> dict:
    """A StudyRow as flat columns, generically from its dataclass fields.

    Scalars keep their field name; ``forces_N`` becomes ``force_<id>_N`` (as
    in ``elevation.csv``); any other per-segment tuple ``<field>__<id>``;
    other sequences a text column.
    """
    out: dict = {}
    for f in fields(row):
        v = getattr(row, f.name)
        if isinstance(v, (tuple, list, np.ndarray)):
            v = list(v)
            if len(v) == len(ids) and f.name == "forces_N":
                out.update({f"force_{i}_N": float(x) for i, x in zip(ids, v)})
            elif len(v) == len(ids):
                out.update({f"{f.name}__{i}": x for i, x in zip(ids, v)})
            else:
                out[f.name] = repr(v)
        else:
            out[f.name] = v
    return out


def factor_columns(task: GroupTask, c: CaseTask, anatomy_id: str) -> dict:
    """The case's factors as columns (SI, radians; the articular parameters field by field)."""
    ld = c.load
    d = {"case_id": c.case_id, "group": task.index, "anatomy": task.anatomy.name, "anatomy_id": anatomy_id,
         "plane_of_elevation_rad": task.pose.plane_of_elevation, "elevation_rad": task.pose.elevation,
         "axial_rotation_rad": task.pose.axial_rotation, "what_if": c.what_if.name,
         "disable": ",".join(c.what_if.disable), "load_kind": ld.kind, "load_label": ld.label,
         "arm_weight": ld.arm_weight, "hand_load_N": ld.magnitude_N if ld.kind == "hand" else 0.0,
         "hand_direction_T_x": ld.direction_T[0], "hand_direction_T_y": ld.direction_T[1],
         "hand_direction_T_z": ld.direction_T[2], "torque_J_x_Nm": ld.torque_J_Nm[0],
         "torque_J_y_Nm": ld.torque_J_Nm[1], "torque_J_z_Nm": ld.torque_J_Nm[2], "named_case": ld.name,
         "method": c.method, "stability": c.stability, "stability_margin": task.stability_margin,
         "body_mass_kg": task.body_mass_kg}
    for f in fields(task.articular):
        v = getattr(task.articular, f.name)
        d[f"articular_{f.name}"] = "" if v is None else (repr(v) if isinstance(v, tuple) else v)
    return d


def _case(task: GroupTask, c: CaseTask, anatomy, paths, ctx: _Contact) -> dict:
    from ..forces import ForceProblem

    t0 = time.perf_counter()
    cols = factor_columns(task, c, anatomy.identifier)
    try:
        problem = ForceProblem.from_paths(anatomy, paths, c.load.load_at(task.pose), disable=c.what_if.disable,
                                          glenoid=ctx.socket)
        sol, t_f, crit, top, beyond = case_forces(ctx, problem, c.method, c.stability, task.stability_margin)
        row, eq = study_row(task.anatomy, ctx, task.pose, c.method, c.stability, task.stability_margin,
                            task.body_mass_kg, sol, t_f, crit)
    except ShoulderDrakeError as exc:
        cols.update(case_status="error", error=f"{type(exc).__name__}: {exc}")
    else:
        cols.update(row_columns(row, anatomy.muscle_ids))
        cols.update(stability_table_top_N=top, compression_beyond_table=beyond, case_status="done", error="")
    bad = [p.id for p in paths.paths if not p.converged]
    cols.update(wrapping_status="converged" if not bad else "not_converged", wrapping_not_converged=",".join(bad),
                wrapping_warnings=" | ".join(paths.warnings), shoulder_drake_version=__version__,
                time_case_s=time.perf_counter() - t0)
    return cols


def run_group(task: GroupTask) -> GroupResult:
    """Every case of one group (the Dask task function; also run in-process by the serial runner)."""
    t0 = time.perf_counter()
    try:
        anatomy = _anatomy(task.anatomy)
        ctx = _contact(task.anatomy, task.articular)
        paths = _paths(task.anatomy, task.pose, task.articular)
    except ShoulderDrakeError as exc:  # the whole group cannot start: every case says why
        rows = []
        for c in task.cases:
            cols = factor_columns(task, c, "")
            cols.update(case_status="error", error=f"{type(exc).__name__}: {exc}", shoulder_drake_version=__version__,
                        time_case_s=0.0)
            rows.append(cols)
        return GroupResult(index=task.index, rows=tuple(rows), compute_s=time.perf_counter() - t0)
    rows = [_case(task, c, anatomy, paths, ctx) for c in task.cases]
    return GroupResult(index=task.index, rows=tuple(rows), compute_s=time.perf_counter() - t0)


def group_tasks(sweep, max_cases: int = MAX_TASK_CASES) -> list[GroupTask]:
    """The sweep's tasks: cases grouped by (anatomy, articular variant, pose), in order of their first case.

    A group of more than ``max_cases`` cases (many loads at few poses) is cut
    into chunks of at most that many, so a spec with few poses still keeps
    every worker of a large cluster busy; a chunk that lands on a worker
    which already holds the pose's paths reuses them.  Cases do not depend
    on their grouping, so this changes no number.
    """
    groups: dict[tuple, list] = {}
    for c in sweep.cases():
        k = (c.anatomy, c.what_if.articular, c.pose)
        groups.setdefault(k, []).append(CaseTask(case_id=c.case_id, what_if=c.what_if, load=c.load,
                                                 method=c.method, stability=c.stability))
    chunks = [(k, tuple(cs[i:i + max_cases])) for k, cs in groups.items() for i in range(0, len(cs), max_cases)]
    return [GroupTask(index=i, anatomy=a, articular=art, pose=p, cases=cs,
                      stability_margin=float(sweep.stability_margin), body_mass_kg=float(sweep.body_mass_kg))
            for i, ((a, art, p), cs) in enumerate(chunks)]


__all__ = ["GroupTask", "CaseTask", "GroupResult", "run_group", "group_tasks", "case_forces", "row_columns",
           "factor_columns"]
