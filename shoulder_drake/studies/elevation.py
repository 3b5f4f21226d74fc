"""The integrated study: muscle-driven glenohumeral stability through scapular-plane elevation.

For each pose: wrap the muscles (warm-started sweep) -> muscle forces by
each method under the arm weight (and an optional hand load), judged or
constrained by the contact model's own stability ratios -> static
equilibrium of the head on the glenoid (warm-started from the previous
pose) for the head translation, contact area and pressure.  Every stage is
timed.  Thesis chapter 5 (Figs. 36-40).
"""

from __future__ import annotations

import csv
import dataclasses
import json
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

from .. import __version__
from ..anatomy.frames import Pose
from ..anatomy.model import Anatomy
from .._checks import finite_array, finite_scalar, positive
from ..errors import InputError
from ..forces import METHODS, ForceProblem, arm_weight, solve_forces

#: Compressions at which the contact model's stability ratios are tabulated, N
#: (rows are added above the last when a reaction exceeds it).
STABILITY_COMPRESSIONS_N = (50.0, 250.0, 600.0, 1200.0)

#: Rows added, in order, when a reaction's compression exceeds the table (a
#: fixed ladder, so runs with different loads share cached rows), N.
EXTENSION_COMPRESSIONS_N = (1800.0, 2400.0, 3600.0, 4800.0, 7200.0)

#: Fraction of the computed stability ratio that the study enforces.
DEFAULT_STABILITY_MARGIN = 0.95

#: Largest GH elevation the study accepts, rad (120 deg: the wrapping's validated range).
MAX_ELEVATION_RAD = float(np.radians(120.0))

#: Body weight used for %BW figures when none is given, kg.
DEFAULT_BODY_MASS_KG = 75.0


@dataclass(frozen=True)
class StudyRow:
    """One method at one pose (SI units except where the name says otherwise)."""

    method: str
    elevation_deg: float
    force_status: str
    forces_N: tuple[float, ...]
    joint_reaction_N: float
    joint_reaction_bw: float
    compression_N: float
    shear_N: float
    superior_shear_N: float
    anterior_shear_N: float
    stability_ratio: float
    stability_limit: float
    stable: bool
    rc_supplement_fraction: float
    equilibrium_status: str
    translation_superior_mm: float
    translation_anterior_mm: float
    translation_lateral_mm: float
    contact_area_mm2: float
    peak_pressure_MPa: float
    time_forces_s: float
    time_equilibrium_s: float


@dataclass(frozen=True)
class ElevationStudy:
    """Result of :func:`elevation`: rows per method x pose, plus what produced them."""

    ids: tuple[str, ...]
    rows: tuple[StudyRow, ...]
    parameters: dict = field(default_factory=dict)
    # The contact model's ratios (before the margin), one row of 8 directions per
    # compression in parameters["stability_compressions_N"].
    stability_limits: tuple[tuple[float, ...], ...] = ()
    moment_arms_m: np.ndarray | None = None  # (P, K, 3) on the motion axes
    timings_s: dict = field(default_factory=dict)
    # The full objects behind the rows (not written to CSV/JSON): MusclePaths
    # per pose; ForceSolution and Equilibrium per row.
    paths: tuple = ()
    solutions: tuple = ()
    equilibria: tuple = ()
    fmax_N: tuple[float, ...] = ()  # (K,) of the anatomy, N (before any disabling)
    contact_plant: object = None  # the ContactPlant the equilibria were solved on (not written)

    def method_rows(self, method: str) -> list[StudyRow]:
        return [r for r in self.rows if r.method == method]

    def write(self, out: Path) -> list[Path]:
        """CSV and JSON into ``out`` (created)."""
        out.mkdir(parents=True, exist_ok=True)
        header = [k for k in StudyRow.__dataclass_fields__ if k != "forces_N"]
        csv_path = out / "elevation.csv"
        with csv_path.open("w", newline="") as fh:
            fh.write("# " + json.dumps(self.parameters, sort_keys=True) + "\n")
            w = csv.writer(fh)
            w.writerow(header + [f"force_{i}_N" for i in self.ids])
            for r in self.rows:
                d = asdict(r)
                w.writerow([_fmt(d[k]) for k in header] + [f"{v:.4f}" for v in r.forces_N])
        json_path = out / "elevation.json"
        # Strict JSON: a non-finite number (e.g. the ratio of a reaction with
        # no compression) is written as null.
        json_path.write_text(json.dumps(_finite({
            "parameters": self.parameters, "stability_limits": self.stability_limits, "timings_s": self.timings_s,
            "ids": self.ids, "fmax_N": self.fmax_N, "rows": [asdict(r) for r in self.rows]}), indent=1,
            allow_nan=False))
        return [csv_path, json_path]


def _finite(x):
    """``x`` with every non-finite float replaced by None (recursively), numpy scalars as Python numbers."""
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_finite(v) for v in x]
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (float, np.floating)):
        return float(x) if np.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    return x


def _fmt(v) -> str:
    return f"{v:.6g}" if isinstance(v, float) else str(v)


def elevation(anatomy: Anatomy, elevations_rad: Sequence[float], method: str | Sequence[str] = "asfe", *,
              load=None, hand_load_N: float = 0.0, disable: Sequence[str] = (),
              body_mass_kg: float = DEFAULT_BODY_MASS_KG, articular=None, stability: str = "ratio",
              stability_margin: float = DEFAULT_STABILITY_MARGIN, stability_compressions_N=None,
              processes: int = 2, cache: bool = True, progress: bool = True) -> ElevationStudy:
    """Run the integrated study (module docstring) through scapular-plane elevation.

    Parameters
    ----------
    anatomy : Anatomy
    elevations_rad : (P,) GH elevations in the scapular plane, rad, within 0..pi/2 + pi/6
    method : a force method or a sequence of them (``asfe`` and the QP
        criteria of :data:`shoulder_drake.forces.METHODS`)
    load : external load on the humerus: None (arm weight 35 N at 0.3 m with
        the 2:1 rhythm, plus ``hand_load_N`` in the hand), a
        :class:`~shoulder_drake.forces.Load` (the same at every pose), or a
        callable ``Pose -> Load``
    hand_load_N : weight in the hand, N (only with ``load=None``)
    disable : segments that cannot act (e.g. a cuff tear: ``("SSP1", "SSP2")``)
    body_mass_kg : for the joint reaction in body weights, kg
    articular : ArticularParameters (labrum, version, defects); default calibrated
    stability : ``ratio``: the contact model's own stability ratios, tabulated
        over compression (:data:`STABILITY_COMPRESSIONS_N`, extended when a
        reaction exceeds it) and taken at each reaction's compression, times
        ``stability_margin``, enforced by every method; ``none``: forces
        unconstrained, judged by the same limits
    stability_margin : fraction of the computed limit that is enforced, in
        (0, 1].  The ratio is the *peak* of the displacement-controlled
        curve, where the tangential stiffness is zero: a reaction exactly on
        it has no seat to spare, so by default 5 % is kept in hand.
    stability_compressions_N : None (default: :data:`STABILITY_COMPRESSIONS_N`,
        extended by :data:`EXTENSION_COMPRESSIONS_N` when a reaction exceeds
        it; beyond the last, limits are clamped and the parameters say so) or
        increasing compressions, N,
        used as given and clamped at the ends -- ``(50.0,)`` gives the
        thesis's fixed limits measured at the cadaver protocol's 50 N
    processes : worker processes for the wrapping and stability-ratio sweeps
    cache : reuse stability tables cached on disk (same anatomy, articular
        parameters and frame)
    progress : print a line per stage and pose on stderr

    Returns
    -------
    ElevationStudy
        One :class:`StudyRow` per method x pose (methods outer), per-stage
        ``timings_s`` (``contact_build``, ``stability_table``, ``wrapping``,
        ``forces``, ``equilibrium``, ``total``), the parameters.
    """
    from ..contact.articular import ArticularParameters
    from ..contact.equilibrium import solve_equilibrium
    from ..contact.plant import build_plant
    from ..contact.stability import stability_table
    from ..forces.loads import Load
    from ..forces.stability import LoadDependentRatioCriterion
    from ..wrapping import wrap_many

    methods = (method,) if isinstance(method, str) else tuple(method)
    if not methods:
        raise InputError("method must name at least one force method, given an empty sequence.")
    for m in methods:
        if m not in METHODS:
            raise InputError(f"method must be drawn from {list(METHODS)}, given {m!r}.")
    if len(set(methods)) != len(methods):
        raise InputError(f"method lists a method twice: {list(methods)}.")
    if stability not in ("ratio", "none"):
        raise InputError(f"stability must be 'ratio' or 'none', given {stability!r}.")
    margin = finite_scalar("stability_margin", stability_margin)
    if not 0.0 < margin <= 1.0:
        raise InputError(f"stability_margin must be in (0, 1], given {margin!r}.")
    bw = positive("body_mass_kg", body_mass_kg) * 9.81
    elev = finite_array("elevations_rad", elevations_rad, (None,))
    if len(elev) == 0:
        raise InputError("elevations_rad must hold at least one elevation, given none.")
    if np.any(elev < 0) or np.any(elev > MAX_ELEVATION_RAD):
        raise InputError(f"elevations_rad must lie in 0..{MAX_ELEVATION_RAD:.4f} rad "
                         f"(0..{np.degrees(MAX_ELEVATION_RAD):g} deg), given {elev.tolist()}.")
    if load is not None and hand_load_N:
        raise InputError(f"hand_load_N applies to the default arm-weight load only; given load={load!r} "
                         f"and hand_load_N={hand_load_N!r}.")
    if load is None:
        def load_at(pose: Pose) -> Load:
            return arm_weight(pose, hand_load_N=hand_load_N)
        load_label = f"arm weight 35 N at 0.3 m, hand load {hand_load_N:g} N, 2:1 rhythm"
    elif isinstance(load, Load):
        def load_at(pose: Pose) -> Load:
            return load
        load_label = f"{load.label} (fixed in J)"
    elif callable(load):
        load_at = load
        load_label = getattr(load, "__name__", repr(load))
    else:
        raise InputError(f"load must be None, a Load or a callable Pose -> Load, given {type(load).__name__}.")
    try:  # ids or a comma-separated string, as ForceProblem takes them; checked before any work
        disable = tuple(m.id for m in anatomy.select(disable)) if disable else ()
    except InputError as exc:
        raise InputError(f"disable: {exc}") from None
    params = articular or ArticularParameters()
    poses = [Pose(0.0, float(e), 0.0) for e in elev]
    procs = max(1, int(processes))
    timings: dict[str, float] = {}
    t_all = time.perf_counter()

    def say(msg: str) -> None:
        if progress:
            print(f"elevation: {msg}", file=sys.stderr, flush=True)

    t0 = time.perf_counter()
    cp = build_plant(anatomy, params)
    timings["contact_build"] = time.perf_counter() - t0
    say(f"contact model built in {timings['contact_build']:.1f} s")
    # Stability is judged in the socket's own frame: a version or inclination
    # what-if turns it (about the head centre), and the joint reaction is
    # decomposed and limited relative to the turned socket.  (Limits of the
    # turned socket in the intact frame are not centred on zero shear, which
    # direction-wise ratio limits cannot express.)
    g0 = anatomy.glenoid
    R_turn = cp.articular.glenoid_frame().T @ np.array([g0.normal, g0.superior, g0.anterior])
    g = g0 if np.allclose(R_turn, np.eye(3), atol=1e-12) else g0.rotated(R_turn)
    frame = (g.normal, g.superior, g.anterior)
    extend = stability_compressions_N is None
    compressions = list(STABILITY_COMPRESSIONS_N) if extend else \
        [float(c) for c in finite_array("stability_compressions_N", stability_compressions_N, (None,))]
    if not compressions or any(c <= 0 for c in compressions) or np.any(np.diff(compressions) <= 0):
        raise InputError(f"stability_compressions_N must be increasing positive compressions, given {compressions}.")
    t0 = time.perf_counter()
    table = list(stability_table(cp, compressions, processes=procs, frame=frame, cache=cache))
    timings["stability_table"] = time.perf_counter() - t0
    say(f"stability ratios at {len(compressions)} compressions in {timings['stability_table']:.1f} s")
    t0 = time.perf_counter()
    sweep = wrap_many(anatomy, poses, processes=procs, progress=False)
    timings["wrapping"] = time.perf_counter() - t0
    say(f"wrapped {len(poses)} poses in {timings['wrapping']:.1f} s")
    problems = [dataclasses.replace(ForceProblem.from_paths(anatomy, paths, load_at(pose), disable=disable), glenoid=g)
                for pose, paths in zip(poses, sweep)]

    timings["forces"] = 0.0
    while True:
        crit = LoadDependentRatioCriterion(
            tuple(compressions), tuple(tuple(margin * r for r in row.limits) for row in table),
            name=f"ratio (contact model, load-dependent, x{margin:g})")
        t0 = time.perf_counter()
        sols: dict[tuple[str, int], tuple] = {}
        for m in methods:
            for k, prob in enumerate(problems):
                t1 = time.perf_counter()
                sol = solve_forces(prob, m, crit if stability == "ratio" else None)
                sols[m, k] = (sol, time.perf_counter() - t1)
            say(f"forces by {m} at {len(problems)} poses")
        timings["forces"] += time.perf_counter() - t0
        c_max = max((s.compression_N for s, _ in sols.values() if np.isfinite(s.compression_N)), default=0.0)
        ladder = [c for c in EXTENSION_COMPRESSIONS_N if c > compressions[-1]]
        if not extend or c_max <= compressions[-1] or not ladder:
            break
        # A reaction beyond the table would be judged by the last row's (too
        # generous) limits: add the next row of the ladder and solve again.
        c_new = next((c for c in ladder if c >= c_max), ladder[-1])
        say(f"compression {c_max:.0f} N is beyond the table: adding {c_new:g} N")
        t0 = time.perf_counter()
        table += list(stability_table(cp, [c_new], processes=procs, frame=frame, cache=cache))
        compressions.append(c_new)
        timings["stability_table"] += time.perf_counter() - t0

    rows, solutions, equilibria = [], [], []
    t_eq = time.perf_counter()
    for m in methods:
        warm: tuple = (None, None)
        for k, pose in enumerate(poses):
            sol, t_f = sols[m, k]
            if stability == "none":  # judge by the contact model's limits anyway
                ev = crit.evaluate(g, sol.joint_reaction_J)
                stable, limit = bool(ev.stable), float(ev.limit)
            else:
                stable, limit = bool(sol.stable), float(sol.stability_limit)
            t1 = time.perf_counter()
            eq = solve_equilibrium(cp, np.eye(3), sol.joint_reaction_J, p0=warm[0], J0=warm[1])
            if eq.status == "converged":
                warm = (eq.translation_J, eq.jacobian)
            solutions.append(sol)
            equilibria.append(eq)
            rows.append(StudyRow(
                method=m, elevation_deg=_deg(pose.elevation), force_status=sol.status,
                forces_N=tuple(float(f) for f in sol.forces_N), joint_reaction_N=sol.joint_reaction_N,
                joint_reaction_bw=sol.joint_reaction_N / bw, compression_N=sol.compression_N,
                shear_N=float(np.hypot(sol.superior_shear_N, sol.anterior_shear_N)),
                superior_shear_N=sol.superior_shear_N, anterior_shear_N=sol.anterior_shear_N,
                stability_ratio=sol.stability_ratio, stability_limit=limit, stable=stable,
                rc_supplement_fraction=sol.rotator_cuff_supplement_fraction, equilibrium_status=eq.status,
                translation_superior_mm=eq.translation_mm[0], translation_anterior_mm=eq.translation_mm[1],
                translation_lateral_mm=eq.translation_mm[2], contact_area_mm2=eq.contact_area_m2 * 1e6,
                peak_pressure_MPa=eq.peak_pressure_Pa * 1e-6, time_forces_s=t_f,
                time_equilibrium_s=time.perf_counter() - t1))
        say(f"equilibria for {m} at {len(poses)} poses")
    timings["equilibrium"] = time.perf_counter() - t_eq
    timings["total"] = time.perf_counter() - t_all
    say(f"done in {timings['total']:.1f} s")
    parameters = {
        "shoulder_drake_version": __version__, "anatomy": anatomy.identifier, "methods": list(methods),
        "elevations_deg": [_deg(e) for e in elev], "load": load_label, "hand_load_N": float(hand_load_N),
        "disable": list(disable), "body_mass_kg": float(body_mass_kg), "stability": stability,
        "stability_margin": margin,
        "stability_frame": "socket frame (turned by the articular version/inclination)",
        "articular": asdict(params), "stability_compressions_N": [float(c) for c in compressions],
        "stability_table_extended": extend,
        "compression_beyond_table": bool(c_max > compressions[-1]),
    }
    return ElevationStudy(anatomy.muscle_ids, tuple(rows), parameters,
                          tuple(tuple(float(x) for x in row.limits) for row in table),
                          np.array([p.moment_arms_m for p in sweep]), timings, tuple(sweep), tuple(solutions),
                          tuple(equilibria), tuple(float(f) for f in anatomy.fmax_N), cp)


def _deg(rad: float) -> float:
    """Degrees for tables, rounded so 30 deg prints as 30, not 29.999999999999996."""
    return round(float(np.degrees(rad)), 9)


__all__ = ["elevation", "ElevationStudy", "StudyRow", "DEFAULT_BODY_MASS_KG", "DEFAULT_STABILITY_MARGIN",
           "STABILITY_COMPRESSIONS_N", "EXTENSION_COMPRESSIONS_N", "MAX_ELEVATION_RAD"]
