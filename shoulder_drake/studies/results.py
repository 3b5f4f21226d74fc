"""Result types of the elevation study: :class:`StudyRow` and :class:`ElevationStudy`, and their files."""

from __future__ import annotations

import csv
import math
import os
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from types import MappingProxyType
from typing import TYPE_CHECKING, Mapping

import numpy as np

from .. import _json
from .._outputs import atomic_outputs
from .._repr import summary_repr

if TYPE_CHECKING:
    from ..contact.equilibrium import Equilibrium
    from ..contact.plant import ContactPlant
    from ..forces import ForceSolution
    from ..wrapping import MusclePaths


@dataclass(frozen=True, kw_only=True, repr=False)
class StudyRow:
    """One method at one pose, in SI units (m, m^2, Pa, N, rad, s).

    Report units are properties, named by their unit: :attr:`elevation_deg`,
    :attr:`translation_superior_mm` (and ``_anterior_mm``, ``_lateral_mm``),
    :attr:`contact_area_mm2`, :attr:`peak_pressure_MPa`,
    :attr:`joint_reaction_bw` (fraction of body weight) and
    :attr:`joint_reaction_percent_bw`.  The CSV (:data:`ROW_COLUMNS`) is
    written in those report units; ``to_dict`` (the JSON rows) in SI.

    Attributes
    ----------
    method : str
        Force method (one of ``shoulder_drake.METHODS``).
    elevation_rad : float, rad
        Humeral elevation of the pose (scapular plane, no axial rotation).
    force_status : str
        Status of the force solution (``solved``, ``infeasible``, ``not_converged``;
        :data:`shoulder_drake.forces.results.STATUSES`).
    forces_N : tuple of K float, N
        Muscle forces in the study's segment order (``ElevationStudy.ids``).
    joint_reaction_N : float, N
        Magnitude of the joint reaction (force of the humerus on the glenoid).
    body_weight_N : float, N
        The subject's weight the ``_bw`` properties divide by.
    compression_N : float, N
        Reaction component into the socket (along the socket normal).
    shear_N, superior_shear_N, anterior_shear_N : float, N
        Shear magnitude and its superior / anterior components in the socket frame.
    stability_ratio : float
        |shear| / compression (dimensionless).
    stability_limit : float
        The contact model's limit in the shear direction, after the margin (dimensionless).
    stable : bool
        Balanced and within the limit.
    rc_supplement_fraction : float
        ASFE's rotator-cuff ground level as a fraction of Fmax (0 for the QPs).
    equilibrium_status : str
        ``converged`` (seated), ``no_contact``, ``dislocated`` or ``not_converged``.
    translation_superior_m, translation_anterior_m, translation_lateral_m : float, m
        Head translation at equilibrium in the socket frame (NaN where not seated).
    contact_area_m2 : float, m^2
        Hydroelastic contact area (NaN where not seated).
    peak_pressure_Pa : float, Pa
        Largest contact pressure (NaN where not seated).
    time_forces_s, time_equilibrium_s : float, s
        Wall time of the force solve and of the equilibrium.
    """

    method: str
    elevation_rad: float
    force_status: str
    forces_N: tuple[float, ...]
    joint_reaction_N: float
    body_weight_N: float
    compression_N: float
    shear_N: float
    superior_shear_N: float
    anterior_shear_N: float
    stability_ratio: float
    stability_limit: float
    stable: bool
    rc_supplement_fraction: float
    equilibrium_status: str
    translation_superior_m: float
    translation_anterior_m: float
    translation_lateral_m: float
    contact_area_m2: float
    peak_pressure_Pa: float
    time_forces_s: float
    time_equilibrium_s: float

    __repr__ = summary_repr

    # -- report units -----------------------------------------------------
    @property
    def elevation_deg(self) -> float:
        """Elevation in degrees, rounded to 1e-9 deg (so 30 deg prints as 30)."""
        return round(math.degrees(self.elevation_rad), 9)

    @property
    def joint_reaction_bw(self) -> float:
        """Joint reaction as a fraction of body weight (1.0 = 100 % BW)."""
        return self.joint_reaction_N / self.body_weight_N

    @property
    def joint_reaction_percent_bw(self) -> float:
        """Joint reaction in % body weight."""
        return 100.0 * self.joint_reaction_bw

    @property
    def translation_superior_mm(self) -> float:
        return 1e3 * self.translation_superior_m

    @property
    def translation_anterior_mm(self) -> float:
        return 1e3 * self.translation_anterior_m

    @property
    def translation_lateral_mm(self) -> float:
        return 1e3 * self.translation_lateral_m

    @property
    def contact_area_mm2(self) -> float:
        return 1e6 * self.contact_area_m2

    @property
    def peak_pressure_MPa(self) -> float:
        return 1e-6 * self.peak_pressure_Pa

    def to_dict(self) -> dict:
        """JSON-ready row in SI (non-finite numbers as None)."""
        return _json.jsonable(asdict(self))


#: CSV columns of a row, in order, in report units named by their suffix (the
#: forces follow as ``force_<id>_N``, then version and anatomy id).  Each is
#: a field or a property of :class:`StudyRow`.
ROW_COLUMNS = (
    "method", "elevation_deg", "force_status", "joint_reaction_N", "joint_reaction_bw", "compression_N", "shear_N",
    "superior_shear_N", "anterior_shear_N", "stability_ratio", "stability_limit", "stable", "rc_supplement_fraction",
    "equilibrium_status", "translation_superior_mm", "translation_anterior_mm", "translation_lateral_mm",
    "contact_area_mm2", "peak_pressure_MPa", "time_forces_s", "time_equilibrium_s")


@dataclass(frozen=True, kw_only=True, eq=False, repr=False)
class ElevationStudy:
    """Result of :func:`~shoulder_drake.studies.elevation.elevation_study`: rows per method x pose.

    Attributes
    ----------
    ids : (K,) segment ids
    rows : StudyRow per method x pose (methods outer)
    parameters : what produced the rows (written to ``elevation.json``)
    stability_limits : the contact model's ratios (before the margin), one row of 8 directions
        per compression in ``parameters["stability_compressions_N"]``
    moment_arms_m : (P, K, 3) float, m, on the motion axes
    timings_s : seconds per stage (contact_build, stability_table, wrapping, forces, equilibrium, total)
    paths : MusclePaths per pose; solutions, equilibria : one per row (not written to files)
    fmax_N : (K,) of the anatomy, N (before any disabling)
    contact_plant : the ContactPlant the equilibria were solved on (not written)
    """

    ids: tuple[str, ...]
    rows: tuple[StudyRow, ...]
    parameters: Mapping[str, object] = field(default_factory=dict)
    stability_limits: tuple[tuple[float, ...], ...] = ()
    moment_arms_m: np.ndarray | None = None
    timings_s: Mapping[str, float] = field(default_factory=dict)
    paths: tuple[MusclePaths, ...] = ()
    solutions: tuple[ForceSolution, ...] = ()
    equilibria: tuple[Equilibrium, ...] = ()
    fmax_N: tuple[float, ...] = ()
    contact_plant: ContactPlant | None = None

    __repr__ = summary_repr

    def __post_init__(self) -> None:
        object.__setattr__(self, "parameters", MappingProxyType(dict(self.parameters)))
        object.__setattr__(self, "timings_s", MappingProxyType(dict(self.timings_s)))

    def __reduce__(self):
        # The read-only mapping views do not pickle (spawned worker processes need the study): send dicts.
        kw = {f.name: getattr(self, f.name) for f in fields(self)}
        kw["parameters"], kw["timings_s"] = dict(self.parameters), dict(self.timings_s)
        return (_study_from_fields, (kw,))

    def method_rows(self, method: str) -> list[StudyRow]:
        return [r for r in self.rows if r.method == method]

    def to_dict(self) -> dict:
        """JSON-ready study (the ``elevation.json`` schema): parameters, limits, timings, ids, Fmax, rows."""
        return _json.jsonable({
            "parameters": dict(self.parameters), "stability_limits": self.stability_limits,
            "timings_s": dict(self.timings_s), "ids": self.ids, "fmax_N": self.fmax_N,
            "rows": [r.to_dict() for r in self.rows]})

    def write_tables(self, folder: str | os.PathLike) -> list[Path]:
        """``elevation.csv`` (plain table, header first, report units) and ``elevation.json`` (SI) into an
        existing folder."""
        folder = Path(folder)
        csv_path = folder / "elevation.csv"
        version = str(self.parameters.get("shoulder_drake_version", ""))
        anatomy = str(self.parameters.get("anatomy", ""))
        with csv_path.open("w", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh)
            w.writerow(list(ROW_COLUMNS) + [f"force_{i}_N" for i in self.ids] + ["shoulder_drake_version", "anatomy"])
            for r in self.rows:
                w.writerow([_fmt(getattr(r, k)) for k in ROW_COLUMNS] + [f"{v:.4f}" for v in r.forces_N] + [version, anatomy])
        json_path = folder / "elevation.json"
        json_path.write_text(_json.dumps(self.to_dict()), encoding="utf-8")
        return [csv_path, json_path]

    def write(self, out: str | os.PathLike, figures: bool = False, processes: int = 1) -> list[Path]:
        """Write the tables (and, with ``figures``, Figs. 36-40) into ``out``, atomically.

        The files are written into a temporary folder and moved into ``out``
        together, so a failed run leaves ``out`` as it was and two runs never
        mix their files.  ``processes`` > 1 draws the figures in two worker
        processes (the same files).  Returns the paths in ``out``.
        """
        with atomic_outputs(out) as tmp:
            names = [p.name for p in self.write_tables(tmp)]
            if figures:
                from .figures import write_figures

                names += [p.name for p in write_figures(self, tmp, processes=processes)]
        return [Path(out) / n for n in names]


def _study_from_fields(kw: dict) -> "ElevationStudy":
    return ElevationStudy(**kw)


def stress_and_activation_coincide(rows) -> bool:
    """True when ``rows`` hold sum-stress2 and sum-activation2 and they gave the same forces.

    They do by construction while every Fmax is 0.8 MPa x PCSA (F/PCSA and
    F/Fmax then differ by a constant); a table with its own ``fmax_given_N``
    column separates them.
    """
    a = [r.forces_N for r in rows if r.method == "sum-stress2"]
    b = [r.forces_N for r in rows if r.method == "sum-activation2"]
    return bool(a) and bool(b) and all(np.allclose(x, y, rtol=1e-6, atol=1e-6) for x, y in zip(a, b))


def _fmt(v) -> str:
    return f"{v:.6g}" if isinstance(v, float) else str(v)


__all__ = ["StudyRow", "ElevationStudy", "ROW_COLUMNS", "stress_and_activation_coincide"]
