"""Result types of the elevation study: :class:`StudyRow` and :class:`ElevationStudy`, and their files."""

from __future__ import annotations

import csv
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
    """One method at one pose.

    SI units except where the name says otherwise: ``_deg``, ``_mm``, ``_mm2``,
    ``_MPa`` are report units; ``joint_reaction_bw`` is a fraction of body
    weight (1.0 = 100 % BW).  Translations, contact area and pressure are
    NaN where the head did not seat (``equilibrium_status`` other than
    ``converged``).
    """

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

    __repr__ = summary_repr

    def to_dict(self) -> dict:
        """JSON-ready row (non-finite numbers as None)."""
        return _json.jsonable(asdict(self))


#: CSV columns of a row, in order (the forces follow as ``force_<id>_N``, then version and anatomy id).
ROW_COLUMNS = tuple(f.name for f in fields(StudyRow) if f.name != "forces_N")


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

    def method_rows(self, method: str) -> list[StudyRow]:
        return [r for r in self.rows if r.method == method]

    def to_dict(self) -> dict:
        """JSON-ready study (the ``elevation.json`` schema): parameters, limits, timings, ids, Fmax, rows."""
        return _json.jsonable({
            "parameters": dict(self.parameters), "stability_limits": self.stability_limits,
            "timings_s": dict(self.timings_s), "ids": self.ids, "fmax_N": self.fmax_N,
            "rows": [r.to_dict() for r in self.rows]})

    def write_tables(self, folder: Path) -> list[Path]:
        """``elevation.csv`` (plain table, header first) and ``elevation.json`` into an existing folder."""
        folder = Path(folder)
        csv_path = folder / "elevation.csv"
        version = str(self.parameters.get("shoulder_drake_version", ""))
        anatomy = str(self.parameters.get("anatomy", ""))
        with csv_path.open("w", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh)
            w.writerow(list(ROW_COLUMNS) + [f"force_{i}_N" for i in self.ids] + ["shoulder_drake_version", "anatomy"])
            for r in self.rows:
                d = asdict(r)
                w.writerow([_fmt(d[k]) for k in ROW_COLUMNS] + [f"{v:.4f}" for v in r.forces_N] + [version, anatomy])
        json_path = folder / "elevation.json"
        json_path.write_text(_json.dumps(self.to_dict()), encoding="utf-8")
        return [csv_path, json_path]

    def write(self, out: str | os.PathLike, figures: bool = False) -> list[Path]:
        """Write the tables (and, with ``figures``, Figs. 36-40) into ``out``, atomically.

        The files are written into a temporary folder and moved into ``out``
        together, so a failed run leaves ``out`` as it was and two runs never
        mix their files.  Returns the paths in ``out``.
        """
        with atomic_outputs(out) as tmp:
            names = [p.name for p in self.write_tables(tmp)]
            if figures:
                from .figures import write_figures

                names += [p.name for p in write_figures(self, tmp)]
        return [Path(out) / n for n in names]


def _fmt(v) -> str:
    return f"{v:.6g}" if isinstance(v, float) else str(v)


__all__ = ["StudyRow", "ElevationStudy", "ROW_COLUMNS"]
