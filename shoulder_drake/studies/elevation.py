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
import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

from .. import __version__
from ..anatomy.frames import Pose
from ..anatomy.model import Anatomy
from ..errors import InputError
from ..forces import METHODS, ForceProblem, arm_weight, solve_forces

#: Compressions at which the contact model's stability ratios are tabulated, N.
STABILITY_COMPRESSIONS_N = (50.0, 200.0, 400.0, 700.0)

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
    stability_limits: tuple[float, ...] = ()
    moment_arms_m: np.ndarray | None = None  # (P, K, 3) on the motion axes
    timings_s: dict = field(default_factory=dict)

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
        json_path.write_text(json.dumps({
            "parameters": self.parameters, "stability_limits": self.stability_limits, "timings_s": self.timings_s,
            "ids": self.ids, "rows": [asdict(r) for r in self.rows]}, indent=1, default=float))
        return [csv_path, json_path]


def _fmt(v) -> str:
    return f"{v:.6g}" if isinstance(v, float) else str(v)


def elevation(anatomy: Anatomy, elevations_rad: Sequence[float], methods: Sequence[str] = ("asfe",), *,
              hand_load_N: float = 0.0, disable: Sequence[str] = (), body_mass_kg: float = DEFAULT_BODY_MASS_KG,
              articular=None, stability: str = "ratio", processes: int = 1, progress: bool = True) -> ElevationStudy:
    """Run the integrated study (module docstring).

    Parameters
    ----------
    anatomy : Anatomy
    elevations_rad : GH elevations in the scapular plane, rad
    methods : force methods (``asfe`` and/or the QP criteria)
    hand_load_N : weight in the hand, N (arm weight 35 N at 0.3 m always)
    disable : segments that cannot act (e.g. a cuff tear: ``("SSP1", "SSP2")``)
    body_mass_kg : for the joint reaction in body weights
    articular : ArticularParameters (labrum, version, defects); default calibrated
    stability : ``ratio`` (the contact model's computed limits, tabulated over
        :data:`STABILITY_COMPRESSIONS_N` and taken at each reaction's own
        compression, enforced), ``none`` (judged by them, not enforced)
    processes : for the wrapping sweep and the stability-ratio sweep
    """
    from ..contact.articular import ArticularParameters
    from ..contact.equilibrium import solve_equilibrium
    from ..contact.plant import build_plant
    from ..contact.stability import stability_ratios
    from ..forces.stability import LoadDependentRatioCriterion
    from ..wrapping import wrap_many

    for m in methods:
        if m not in METHODS:
            raise InputError(f"methods must be drawn from {list(METHODS)}, given {m!r}.")
    if stability not in ("ratio", "none"):
        raise InputError(f"stability must be 'ratio' or 'none', given {stability!r}.")
    t_all = time.perf_counter()
    timings: dict[str, float] = {}
    poses = [Pose(0.0, float(e), 0.0) for e in elevations_rad]
    params = articular or ArticularParameters()

    def say(msg: str) -> None:
        if progress:
            import sys

            print(msg, file=sys.stderr, flush=True)

    t0 = time.perf_counter()
    cp = build_plant(anatomy, params)
    # The model's stability ratio falls with compression, so the limits are
    # tabulated over the compressions the study meets.
    table = tuple(stability_ratios(cp, c, processes=max(1, processes)).limits for c in STABILITY_COMPRESSIONS_N)
    crit = LoadDependentRatioCriterion(STABILITY_COMPRESSIONS_N, table, name="ratio (contact model, load-dependent)")
    limits = table[0]
    timings["contact_build_and_stability_ratios"] = time.perf_counter() - t0
    say(f"study: contact model and stability ratios {timings['contact_build_and_stability_ratios']:.1f} s")
    t0 = time.perf_counter()
    sweep = wrap_many(anatomy, poses, processes=max(1, processes), progress=False)
    timings["wrapping"] = time.perf_counter() - t0
    say(f"study: wrapped {len(poses)} poses in {timings['wrapping']:.1f} s")
    bw = body_mass_kg * 9.81
    rows = []
    timings["forces"] = 0.0
    timings["equilibrium"] = 0.0
    warm: dict[str, tuple] = {}
    for k, (pose, paths) in enumerate(zip(poses, sweep)):
        load = arm_weight(pose, hand_load_N=hand_load_N)
        prob = ForceProblem.from_paths(anatomy, paths, load, disable=disable)
        for method in methods:
            t1 = time.perf_counter()
            sol = solve_forces(prob, method, crit if stability == "ratio" else None)
            if stability == "none":  # judge by the contact model's limits anyway
                ev = crit.evaluate(anatomy.glenoid, sol.joint_reaction_J)
                stable, limit = ev.stable, ev.limit
            else:
                stable, limit = bool(sol.stable), sol.stability_limit
            t2 = time.perf_counter()
            p0, J0 = warm.get(method, (None, None))
            eq = solve_equilibrium(cp, np.eye(3), sol.joint_reaction_J, p0=p0, J0=J0)
            if eq.status == "converged":
                warm[method] = (eq.translation_J, eq.jacobian)
            t3 = time.perf_counter()
            timings["forces"] += t2 - t1
            timings["equilibrium"] += t3 - t2
            rows.append(StudyRow(
                method=method, elevation_deg=float(np.degrees(pose.elevation)), force_status=sol.status,
                forces_N=tuple(float(f) for f in sol.forces_N), joint_reaction_N=sol.joint_reaction_N,
                joint_reaction_bw=sol.joint_reaction_N / bw, compression_N=sol.compression_N,
                superior_shear_N=sol.superior_shear_N, anterior_shear_N=sol.anterior_shear_N,
                stability_ratio=sol.stability_ratio, stability_limit=limit, stable=bool(stable),
                rc_supplement_fraction=sol.rotator_cuff_supplement_fraction, equilibrium_status=eq.status,
                translation_superior_mm=eq.translation_mm[0], translation_anterior_mm=eq.translation_mm[1],
                translation_lateral_mm=eq.translation_mm[2], contact_area_mm2=eq.contact_area_m2 * 1e6,
                peak_pressure_MPa=eq.peak_pressure_Pa * 1e-6, time_forces_s=t2 - t1, time_equilibrium_s=t3 - t2))
        say(f"study: {np.degrees(pose.elevation):5.1f} deg done ({k + 1}/{len(poses)})")
    timings["total"] = time.perf_counter() - t_all
    parameters = {
        "shoulder_drake_version": __version__, "anatomy": anatomy.identifier, "methods": list(methods),
        "elevations_deg": [float(np.degrees(e)) for e in elevations_rad], "hand_load_N": hand_load_N,
        "arm_weight": "35 N at 0.3 m, 2:1 rhythm", "disable": list(disable), "body_mass_kg": body_mass_kg,
        "stability": stability, "articular": asdict(params),
        "stability_compressions_N": list(STABILITY_COMPRESSIONS_N),
    }
    return ElevationStudy(anatomy.muscle_ids, tuple(rows), parameters, tuple(limits),
                          np.array([p.moment_arms_m for p in sweep]), timings)


__all__ = ["elevation", "ElevationStudy", "StudyRow", "DEFAULT_BODY_MASS_KG"]
