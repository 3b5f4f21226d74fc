"""Result types of :mod:`.bands`: one record per (plane, muscle, angle), the biceps check, the curves,
and the whole :class:`BandCheck`."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._json import jsonable
from .._repr import summary_repr
from ..errors import InputError
from .bands_rules import _ANGLE_EPS, PLANES, _tolerance


@dataclass(frozen=True, kw_only=True, eq=False, repr=False)
class BandRecord:
    """The model against T8 at one (plane, muscle, angle).

    Attributes
    ----------
    plane, muscle : str
    angle_rad : float, rad
    segments : tuple of str
        The model segments whose Fmax-weighted mean is ``model_m``.
    model_m : float, m
    studies : tuple of str, length s
    study_values_m : tuple of float, length s, m
        In the order of ``studies``.
    band_lo_m, band_hi_m : float, m
    in_band : bool
    sign_ok : bool
    converged : bool
        Every segment's path converged at this pose (a False verdict from an
        unconverged path says little).
    """

    plane: str
    muscle: str
    angle_rad: float
    segments: tuple[str, ...]
    model_m: float
    studies: tuple[str, ...]
    study_values_m: tuple[float, ...]
    band_lo_m: float
    band_hi_m: float
    in_band: bool
    sign_ok: bool
    converged: bool = True

    __repr__ = summary_repr

    @property
    def outside_m(self) -> float:
        """Distance of the model outside the band, m (0 in band, edges and their round-off included)."""
        if self.in_band:
            return 0.0
        return max(self.band_lo_m - self.model_m, self.model_m - self.band_hi_m, 0.0)

    def study_value_m(self, study: str) -> float:
        """The value of one study, m."""
        if study not in self.studies:
            raise InputError(f"study must be one of {list(self.studies)}, given {study!r}.")
        return self.study_values_m[self.studies.index(study)]

    def to_dict(self) -> dict[str, Any]:
        return jsonable({
            "plane": self.plane, "muscle": self.muscle, "angle_rad": self.angle_rad, "segments": list(self.segments),
            "model_m": self.model_m, "studies_m": dict(zip(self.studies, self.study_values_m)),
            "band_lo_m": self.band_lo_m, "band_hi_m": self.band_hi_m, "outside_m": self.outside_m,
            "in_band": self.in_band, "sign_ok": self.sign_ok, "converged": self.converged,
        })

    def row(self) -> dict[str, Any]:
        """CSV-friendly view: degrees and millimetres, studies as ``key=value`` pairs (mm)."""
        return {
            "plane": self.plane, "muscle": self.muscle, "angle_deg": f"{math.degrees(self.angle_rad):.6g}",
            "model_mm": f"{self.model_m * 1e3:.3f}", "band_lo_mm": f"{self.band_lo_m * 1e3:.3f}",
            "band_hi_mm": f"{self.band_hi_m * 1e3:.3f}",
            "studies": ";".join(f"{s}={v * 1e3:.6g}" for s, v in zip(self.studies, self.study_values_m)),
            "outside_mm": f"{self.outside_m * 1e3:.3f}", "in_band": self.in_band, "sign_ok": self.sign_ok,
            "converged": self.converged, "segments": " ".join(self.segments),
        }


#: Column order of :meth:`BandRecord.row` / :meth:`BandCheck.rows`.
ROW_COLUMNS = ("plane", "muscle", "angle_deg", "model_mm", "band_lo_mm", "band_hi_mm", "studies", "outside_mm",
               "in_band", "sign_ok", "converged", "segments")


@dataclass(frozen=True, kw_only=True, eq=False, repr=False)
class BicepsCheck:
    """The biceps long head at one scapular-plane elevation (thesis: it abducts from 0 to 60 deg).

    Attributes
    ----------
    angle_rad : float, rad
    moment_arm_m : float, m
        Elevation moment arm of BICL, + abducts.
    abducts : bool
        ``moment_arm_m > 0``.
    converged : bool
    """

    angle_rad: float
    moment_arm_m: float
    abducts: bool
    converged: bool = True

    __repr__ = summary_repr

    def to_dict(self) -> dict[str, Any]:
        return jsonable({"angle_rad": self.angle_rad, "moment_arm_m": self.moment_arm_m, "abducts": self.abducts,
                         "converged": self.converged})


@dataclass(frozen=True, kw_only=True, eq=False, repr=False)
class ModelCurve:
    """One muscle's model moment arm over a sweep (for figures).

    Attributes
    ----------
    plane, muscle : str
    angles_rad : (n,) float, rad
        Increasing.
    moment_arm_m : (n,) float, m
        Fmax-weighted mean of the segments (:func:`fmax_weighted_mean`).
    converged : (n,) bool
        Every segment's path converged at that angle.
    """

    plane: str
    muscle: str
    angles_rad: np.ndarray
    moment_arm_m: np.ndarray
    converged: np.ndarray

    __repr__ = summary_repr

    def to_dict(self) -> dict[str, Any]:
        return jsonable({"plane": self.plane, "muscle": self.muscle, "angles_rad": self.angles_rad,
                         "moment_arm_m": self.moment_arm_m, "converged": self.converged})


@dataclass(frozen=True, kw_only=True, eq=False, repr=False)
class BandCheck:
    """Our moment arms against the T8 bands, with the summary (see the module docstring for the rule).

    Attributes
    ----------
    anatomy_id : str
    tolerance_m, sign_threshold_m : float, m
    records : tuple of BandRecord
        One per (plane, muscle, angle) of T8: planes in :data:`PLANES`
        order, muscles in file order, angles increasing.
    biceps : tuple of BicepsCheck
        At :data:`BICEPS_ANGLES_RAD` (empty if not evaluated).
    curves : tuple of ModelCurve
        Each (plane, muscle) over the whole sweep of that plane.
    warnings : tuple of str
        Wrapping warnings met in the sweeps, each prefixed with its sweep
        (``verdict`` or ``curve``) and pose in degrees.
    """

    anatomy_id: str
    tolerance_m: float
    sign_threshold_m: float
    records: tuple[BandRecord, ...]
    biceps: tuple[BicepsCheck, ...] = ()
    curves: tuple[ModelCurve, ...] = ()
    warnings: tuple[str, ...] = ()

    __repr__ = summary_repr

    def __len__(self) -> int:
        return len(self.records)

    @property
    def planes(self) -> tuple[str, ...]:
        return tuple(p for p in PLANES if any(r.plane == p for r in self.records))

    def select(self, plane: str | None = None, muscle: str | None = None) -> tuple[BandRecord, ...]:
        """Records of one plane and/or muscle (None: all)."""
        if plane is not None and plane not in PLANES:
            raise InputError(f"plane must be one of {list(PLANES)} or None, given {plane!r}.")
        return tuple(r for r in self.records if (plane is None or r.plane == plane)
                     and (muscle is None or r.muscle == muscle))

    def count(self, plane: str | None = None, muscle: str | None = None) -> tuple[int, int]:
        """(in band, total) over one plane and/or muscle (None: all)."""
        sel = self.select(plane, muscle)
        return sum(r.in_band for r in sel), len(sel)

    def fraction_in_band(self, plane: str | None = None, muscle: str | None = None) -> float:
        """Share of the records in band (NaN when none are selected)."""
        k, n = self.count(plane, muscle)
        return k / n if n else math.nan

    @property
    def fractions(self) -> dict[str, float]:
        """Fraction in band per plane and ``"overall"``."""
        out = {p: self.fraction_in_band(p) for p in self.planes}
        out["overall"] = self.fraction_in_band()
        return out

    def per_muscle(self) -> dict[str, dict[str, tuple[int, int]]]:
        """{plane: {muscle: (in band, total)}}, muscles in record order."""
        out: dict[str, dict[str, tuple[int, int]]] = {}
        for r in self.records:
            out.setdefault(r.plane, {}).setdefault(r.muscle, self.count(r.plane, r.muscle))
        return out

    @property
    def wrong_sign(self) -> tuple[BandRecord, ...]:
        """Records whose sign verdict fails."""
        return tuple(r for r in self.records if not r.sign_ok)

    @property
    def biceps_abducts(self) -> bool:
        """The thesis's BICL statement holds at every checked angle (False if not evaluated)."""
        return bool(self.biceps) and all(b.abducts for b in self.biceps)

    def curve(self, plane: str, muscle: str) -> ModelCurve:
        for c in self.curves:
            if c.plane == plane and c.muscle == muscle:
                return c
        raise InputError(f"no model curve for plane {plane!r} and muscle {muscle!r}; have "
                         f"{[(c.plane, c.muscle) for c in self.curves]}.")

    def curve_differences(self, threshold_m: float = 1e-4) -> tuple[dict[str, Any], ...]:
        """Where a curve passes through a record's angle with another value (by more than ``threshold_m``).

        Only when the curves come from their own, finer sweep
        (``moment_arm_bands(step_rad=...)``): a difference means a segment
        took another route in that sweep (warm starts follow the sampling).

        Returns
        -------
        tuple of dict
            ``plane, muscle, angle_rad, verdict_m, curve_m`` (m).
        """
        thr = _tolerance("threshold_m", threshold_m)
        out = []
        for r in self.records:
            c = next((c for c in self.curves if c.plane == r.plane and c.muscle == r.muscle), None)
            if c is None:
                continue
            k = np.flatnonzero(np.abs(c.angles_rad - r.angle_rad) <= _ANGLE_EPS)
            if k.size and abs(float(c.moment_arm_m[k[0]]) - r.model_m) > thr:
                out.append({"plane": r.plane, "muscle": r.muscle, "angle_rad": r.angle_rad, "verdict_m": r.model_m,
                            "curve_m": float(c.moment_arm_m[k[0]])})
        return tuple(out)

    def summary(self) -> dict[str, Any]:
        """JSON-ready summary: fractions, counts (per plane and per muscle), wrong-sign cases, BICL check."""
        counts = {p: dict(zip(("in_band", "n"), self.count(p))) for p in self.planes}
        counts["overall"] = dict(zip(("in_band", "n"), self.count()))
        return jsonable({
            "anatomy": self.anatomy_id, "tolerance_m": self.tolerance_m, "sign_threshold_m": self.sign_threshold_m,
            "fraction_in_band": self.fractions, "counts": counts,
            "per_muscle": {p: {m: {"in_band": k, "n": n} for m, (k, n) in ms.items()}
                           for p, ms in self.per_muscle().items()},
            "wrong_sign": [{"plane": r.plane, "muscle": r.muscle, "angle_rad": r.angle_rad, "model_m": r.model_m,
                            "studies_m": dict(zip(r.studies, r.study_values_m))} for r in self.wrong_sign],
            "biceps_long_head": {"statement": "BICL abducts (elevation moment arm > 0) in the scapular plane at "
                                              "0-60 deg", "holds": self.biceps_abducts,
                                 "angles": [b.to_dict() for b in self.biceps]},
            "curve_vs_verdict_over_0.1mm": list(self.curve_differences(1e-4)),
            "not_converged": [{"plane": r.plane, "muscle": r.muscle, "angle_rad": r.angle_rad}
                              for r in self.records if not r.converged],
            "warnings": list(self.warnings),
        })

    def to_dict(self) -> dict[str, Any]:
        """:meth:`summary` plus ``records`` (:meth:`BandRecord.to_dict`) and ``curves``."""
        out = self.summary()
        out["records"] = [r.to_dict() for r in self.records]
        out["curves"] = [c.to_dict() for c in self.curves]
        return out

    def rows(self) -> list[dict[str, Any]]:
        """One dict per record, keys :data:`ROW_COLUMNS` (degrees and mm; for ``csv.DictWriter``)."""
        return [r.row() for r in self.records]


# ----------------------------------------------------------------------------------------------------------- checks
