"""Our moment arms against the published curves of ``data/reference/T8_moment_arm_curves.csv`` (issue 12).

The rule
--------
For each (plane, muscle, angle) of T8 the *band* is the range of the
published values over the studies at that angle, widened by
``tolerance_m`` (5 mm) on either side::

    lo = min(studies) - tolerance_m,   hi = max(studies) + tolerance_m

and the model is *in band* when ``lo <= model <= hi`` (the edges are in).
The model's value for a muscle is the Fmax-weighted mean of its segments'
moment arms, sum_i Fmax_i r_i / sum_i Fmax_i: the moment arm of the
segments' summed force when every segment pulls in proportion to its
Fmax (:func:`fmax_weighted_mean`).

A separate *sign* verdict: ``sign_ok`` is False only where every study
agrees on the sign, every study value is at least ``sign_threshold_m``
(5 mm) in magnitude, and the model has the other sign (a model value of
exactly 0 has no sign and is not counted wrong).

Planes and signs (the conventions of the T8 README)
---------------------------------------------------
``scaption``
    Scapular-plane elevation with the scapula fixed (the cadaver
    convention: T8's ``gh_elevation_deg`` is the glenohumeral angle),
    pose ``Pose(0, elevation, 0)``; component 0 of
    :attr:`~.types.MusclePath.moment_arms_m` (elevation axis, + abducts).
``rotation``
    Axial rotation with the arm at the side, pose ``Pose(0, 0, axial)``,
    + internal rotation (T8's ``axial_rotation_deg`` and moment arms are
    already in that convention); component 2 (axial axis, + rotates
    internally).

Muscles are the thesis's segment groups (:data:`MUSCLE_GROUPS`); the
deltoid is split as in the thesis: DEL1 anterior, DEL2-4 middle, DEL5-6
posterior.

Also checked, apart from the T8 fraction: the thesis's statement that the
long head of the biceps (BICL) abducts in the scapular plane from 0 to 60
deg (elevation moment arm > 0 at 0, 15, 30, 45 and 60 deg).

Sources of T8 (values digitised at 15 deg steps from the re-plots in Hik &
Ackland 2019, J Anat): Kuechle et al. 1997 (J Shoulder Elbow Surg
6:429-439), Liu et al. 1997 (Clin Biomech 12:32-38) and Hughes et al. 1998
for scapular-plane elevation, 15-90 deg; Kuechle et al. 2000 (Clin Biomech
15:322-329) for axial rotation at the side, -60..60 deg.  See
``data/reference/README.md``.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass, replace
from importlib import resources
from typing import Any, Callable, Iterable, Mapping, Sequence

import numpy as np

from .._checks import finite_scalar, positive, positive_int, readonly
from .._json import jsonable
from .._log import get_logger
from .._repr import summary_repr
from ..anatomy.frames import Pose
from ..anatomy.model import Anatomy
from ..errors import InputError, ModelError
from .sweep import wrap_many
from .types import WrapOptions

log = get_logger(__name__)

#: File name of the packaged table (in ``shoulder_drake/data/reference``).
T8_FILE = "T8_moment_arm_curves.csv"
#: Columns of the packaged table, in file order.
T8_COLUMNS = ("plane", "study", "muscle", "axis", "gh_elevation_deg", "axial_rotation_deg", "moment_arm_mm",
              "source")

#: Plane -> (T8 axis name, T8 angle column, index into ``moment_arms_m``).
PLANES: dict[str, tuple[str, str, int]] = {
    "scaption": ("elevation", "gh_elevation_deg", 0),
    "rotation": ("axial_rotation", "axial_rotation_deg", 2),
}

#: T8 muscle name -> segment ids (thesis groups; deltoid split DEL1 / DEL2-4 / DEL5-6).
MUSCLE_GROUPS: dict[str, tuple[str, ...]] = {
    "supraspinatus": ("SSP1", "SSP2"),
    "subscapularis": ("SSC1", "SSC2", "SSC3"),
    "infraspinatus": ("ISP1", "ISP2", "ISP3"),
    "teres minor": ("TMIN1", "TMIN2"),
    "anterior deltoid": ("DEL1",),
    "middle deltoid": ("DEL2", "DEL3", "DEL4"),
    "posterior deltoid": ("DEL5", "DEL6"),
    "pectoralis major": ("PEC1", "PEC2", "PEC3"),
    "latissimus dorsi": ("LAT1", "LAT2", "LAT3"),
    "teres major": ("TMAJ",),
}

#: Half-width added on either side of the range of the studies, m.
DEFAULT_TOLERANCE_M = 5e-3
#: Smallest |study value| for which the sign verdict applies, m.
DEFAULT_SIGN_THRESHOLD_M = 5e-3
#: The biceps long head segment and the scapular-plane elevations of its check, rad.
BICEPS_ID = "BICL"
BICEPS_ANGLES_RAD = tuple(math.radians(d) for d in (0.0, 15.0, 30.0, 45.0, 60.0))

#: Angles closer than this are the same sweep pose, rad.
_ANGLE_EPS = 1e-9
#: Round-off allowance of the band edges, m (1 nm; far below the 1 um of "5.001 mm").
_EDGE_EPS_M = 1e-9


# ----------------------------------------------------------------------------------------------------------- T8 rows
@dataclass(frozen=True, kw_only=True, eq=False, repr=False)
class T8Row:
    """One published value of T8.

    Attributes
    ----------
    plane : str
        ``"scaption"`` or ``"rotation"`` (see :data:`PLANES`).
    study : str
        Short study key, e.g. ``"kuechle1997"``.
    muscle : str
        Whole-muscle name, a key of :data:`MUSCLE_GROUPS`.
    axis : str
        ``"elevation"`` (scaption) or ``"axial_rotation"`` (rotation).
    angle_rad : float, rad
        Glenohumeral elevation (scaption) or axial rotation, + internal (rotation).
    moment_arm_m : float, m
        + abducts (scaption) or + rotates internally (rotation).
    source : str
        Citation of the primary study.
    """

    plane: str
    study: str
    muscle: str
    axis: str
    angle_rad: float
    moment_arm_m: float
    source: str

    __repr__ = summary_repr


def _t8_text() -> str:
    path = resources.files("shoulder_drake") / "data" / "reference" / T8_FILE
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ModelError(f"packaged reference table {T8_FILE!r} is missing (expected at {path}); "
                         f"reinstall the package.") from None


def read_t8() -> tuple[T8Row, ...]:
    """The packaged T8 rows (``data/reference/T8_moment_arm_curves.csv``), in file order, SI units.

    Returns
    -------
    tuple of T8Row, length 105 (60 scaption, 45 rotation)

    Raises
    ------
    ModelError
        The packaged file is missing or malformed (unknown plane, axis not
        the plane's, a non-numeric value, an empty source).
    """
    return parse_t8(_t8_text(), where=T8_FILE)


def parse_t8(text: str, where: str = "T8 table") -> tuple[T8Row, ...]:
    """T8 rows from the CSV text (the format of the packaged file; see :func:`read_t8`)."""
    reader = csv.DictReader(io.StringIO(text, newline=""))
    if tuple(reader.fieldnames or ()) != T8_COLUMNS:
        raise ModelError(f"{where}: columns must be {list(T8_COLUMNS)}, found {reader.fieldnames}.")
    out: list[T8Row] = []
    for line, r in enumerate(reader, start=2):
        plane = r["plane"].strip()
        if plane not in PLANES:
            raise ModelError(f"{where} line {line}: plane must be one of {list(PLANES)}, found {plane!r}.")
        axis, angle_col, _ = PLANES[plane]
        if r["axis"].strip() != axis:
            raise ModelError(f"{where} line {line}: a {plane} row must have axis {axis!r}, found {r['axis']!r}.")
        muscle = r["muscle"].strip()
        if muscle not in MUSCLE_GROUPS:
            raise ModelError(f"{where} line {line}: unknown muscle {muscle!r}; known: {list(MUSCLE_GROUPS)}.")
        try:
            angle_deg = float(r[angle_col])
            ma_mm = float(r["moment_arm_mm"])
        except (TypeError, ValueError):
            raise ModelError(f"{where} line {line}: {angle_col} and moment_arm_mm must be numbers, found "
                             f"{r[angle_col]!r} and {r['moment_arm_mm']!r}.") from None
        if not (math.isfinite(angle_deg) and math.isfinite(ma_mm)):
            raise ModelError(f"{where} line {line}: non-finite value ({angle_deg!r}, {ma_mm!r}).")
        source = (r["source"] or "").strip()
        if not source:
            raise ModelError(f"{where} line {line}: the source is empty (every value keeps its citation).")
        out.append(T8Row(plane=plane, study=r["study"].strip(), muscle=muscle, axis=axis,
                         angle_rad=math.radians(angle_deg), moment_arm_m=ma_mm * 1e-3, source=source))
    return tuple(out)


# ----------------------------------------------------------------------------------------------------------- rules
def fmax_weighted_mean(moment_arms_m: Sequence[float] | np.ndarray, fmax_N: Sequence[float] | np.ndarray) -> float:
    """Moment arm of a muscle from its segments': sum_i Fmax_i r_i / sum_i Fmax_i.

    Parameters
    ----------
    moment_arms_m : (k,) float, m
        The segments' moment arms on one axis.
    fmax_N : (k,) float, N
        Their maximum forces (all > 0).

    Returns
    -------
    float, m
        The moment arm of the summed force Fmax_i along each segment's line
        of action (equal to each r_i when they agree).
    """
    r = np.asarray(moment_arms_m, dtype=float)
    f = np.asarray(fmax_N, dtype=float)
    if r.ndim != 1 or r.size == 0:
        raise InputError(f"moment_arms_m must be a non-empty (k,) array, given shape {r.shape}.")
    if f.shape != r.shape:
        raise InputError(f"fmax_N must have the shape of moment_arms_m {r.shape}, given shape {f.shape}.")
    if not (np.all(np.isfinite(f)) and np.all(f > 0)):
        raise InputError(f"fmax_N must be finite and positive, given {f.tolist()!r}.")
    return float(np.dot(f, r) / f.sum())


def band(study_values_m: Sequence[float], tolerance_m: float = DEFAULT_TOLERANCE_M) -> tuple[float, float]:
    """``(lo, hi)``, m: the range of the study values widened by ``tolerance_m`` on either side."""
    v = np.asarray(study_values_m, dtype=float)
    if v.ndim != 1 or v.size == 0 or not np.all(np.isfinite(v)):
        raise InputError(f"study_values_m must be one or more finite numbers, given {v.tolist()!r}.")
    tol = _tolerance("tolerance_m", tolerance_m)
    return float(v.min()) - tol, float(v.max()) + tol


def in_band(model_m: float, study_values_m: Sequence[float], tolerance_m: float = DEFAULT_TOLERANCE_M) -> bool:
    """Whether ``model_m`` lies in :func:`band` (edges included, to 1 nm of round-off)."""
    lo, hi = band(study_values_m, tolerance_m)
    x = finite_scalar("model_m", model_m)
    return lo - _EDGE_EPS_M <= x <= hi + _EDGE_EPS_M


def sign_ok(model_m: float, study_values_m: Sequence[float],
            threshold_m: float = DEFAULT_SIGN_THRESHOLD_M) -> bool:
    """False only if every study has the same sign, each at least ``threshold_m`` in magnitude, and the model
    the opposite one (a model value of exactly 0 has no sign: True)."""
    v = np.asarray(study_values_m, dtype=float)
    if v.ndim != 1 or v.size == 0 or not np.all(np.isfinite(v)):
        raise InputError(f"study_values_m must be one or more finite numbers, given {v.tolist()!r}.")
    thr = _tolerance("threshold_m", threshold_m)
    x = finite_scalar("model_m", model_m)
    if not np.all(np.abs(v) >= thr - _EDGE_EPS_M):
        return True
    s = np.sign(v)
    if not (np.all(s > 0) or np.all(s < 0)):
        return True
    return bool(np.sign(x) != -s[0])


def _tolerance(name: str, value: object) -> float:
    x = finite_scalar(name, value)
    if x < 0:
        raise InputError(f"{name} must be >= 0 (m), given {x:g}.")
    return x


# ----------------------------------------------------------------------------------------------------------- results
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
def _angle_key(angle_rad: float) -> int:
    return round(angle_rad / _ANGLE_EPS)


def band_records(rows: Iterable[T8Row], model_m: Callable[[str, str, float], float],
                 tolerance_m: float = DEFAULT_TOLERANCE_M, sign_threshold_m: float = DEFAULT_SIGN_THRESHOLD_M,
                 segments: Mapping[str, Sequence[str]] | None = None) -> tuple[BandRecord, ...]:
    """Apply the band and sign rules to T8-like rows.

    Parameters
    ----------
    rows : iterable of T8Row
        Grouped by (plane, muscle, angle); one row per study there.
    model_m : callable (plane, muscle, angle_rad) -> float, m
        The model's value at each group.
    tolerance_m, sign_threshold_m : float, m
    segments : mapping muscle -> segment ids, optional
        Recorded in each record (default :data:`MUSCLE_GROUPS`).

    Returns
    -------
    tuple of BandRecord
        Planes in :data:`PLANES` order, muscles in order of first
        appearance, angles increasing.
    """
    tol = _tolerance("tolerance_m", tolerance_m)
    thr = _tolerance("sign_threshold_m", sign_threshold_m)
    segs = MUSCLE_GROUPS if segments is None else segments
    groups: dict[tuple[str, str, int], list[T8Row]] = {}
    muscle_order: dict[str, int] = {}
    for r in rows:
        if not isinstance(r, T8Row):
            raise InputError(f"rows must hold T8Row records, given {type(r).__name__}.")
        if r.plane not in PLANES:
            raise InputError(f"row plane must be one of {list(PLANES)}, given {r.plane!r}.")
        muscle_order.setdefault(r.muscle, len(muscle_order))
        group = groups.setdefault((r.plane, r.muscle, _angle_key(r.angle_rad)), [])
        if any(g.study == r.study for g in group):
            raise InputError(f"rows hold study {r.study!r} twice for {r.plane} {r.muscle} at "
                             f"{math.degrees(r.angle_rad):g} deg.")
        group.append(r)
    plane_order = {p: i for i, p in enumerate(PLANES)}
    out: list[BandRecord] = []
    for key in sorted(groups, key=lambda k: (plane_order[k[0]], muscle_order[k[1]], k[2])):
        g = groups[key]
        plane, muscle, angle = g[0].plane, g[0].muscle, g[0].angle_rad
        values = tuple(x.moment_arm_m for x in g)
        m = finite_scalar(f"model_m({plane!r}, {muscle!r}, {angle:.6g})", model_m(plane, muscle, angle))
        lo, hi = band(values, tol)
        out.append(BandRecord(plane=plane, muscle=muscle, angle_rad=angle, segments=tuple(segs.get(muscle, ())),
                              model_m=m, studies=tuple(x.study for x in g), study_values_m=values, band_lo_m=lo,
                              band_hi_m=hi, in_band=in_band(m, values, tol), sign_ok=sign_ok(m, values, thr)))
    return tuple(out)


def _sweep_angles(t8_angles: Iterable[float], extra: Iterable[float], step_rad: float | None) -> np.ndarray:
    a = sorted(set(t8_angles) | set(extra))
    if step_rad is not None:
        lo, hi = a[0], a[-1]
        n = math.floor((hi - lo) / step_rad + 1e-9)
        a = sorted(set(a) | {lo + i * step_rad for i in range(n + 1)})
    out: list[float] = []
    for x in a:  # merge angles within _ANGLE_EPS
        if not out or x - out[-1] > _ANGLE_EPS:
            out.append(x)
    return np.array(out)


def _pose(plane: str, angle_rad: float) -> Pose:
    return Pose(0.0, angle_rad, 0.0) if plane == "scaption" else Pose(0.0, 0.0, angle_rad)


def moment_arm_bands(anatomy: Anatomy, options: WrapOptions | None = None, tolerance_m: float = DEFAULT_TOLERANCE_M,
                     processes: int = 1, *, step_rad: float | None = None,
                     sign_threshold_m: float = DEFAULT_SIGN_THRESHOLD_M, biceps: bool = True) -> BandCheck:
    """Wrap the T8 poses and check every (plane, muscle, angle) against its band.

    One sweep per plane (:func:`~.sweep.wrap_many`, poses in increasing
    angle order, only the segments needed): scapular-plane elevation at the
    T8 angles, 15-90 deg (and 0 deg for the biceps check), axial rotation
    at the side at the T8 angles, -60..60 deg.

    Parameters
    ----------
    anatomy : Anatomy
    options : WrapOptions, optional
    tolerance_m : float, m
        Half-width added to the range of the studies (default 5 mm).
    processes : int
        Worker processes of the sweeps (results do not depend on it).
    step_rad : float, rad, optional
        Also sweep each plane's range every ``step_rad`` (e.g. 5 deg) for
        :attr:`BandCheck.curves` (figures).  This is a second sweep: the
        verdicts always come from the sweep at the T8 angles, because a
        warm-started path can take another route when the sweep is sampled
        differently; :meth:`BandCheck.curve_differences` lists where the
        two disagree.  Default: the curves are the verdict sweep.
    sign_threshold_m : float, m
        Smallest |study value| for which a sign disagreement counts (5 mm).
    biceps : bool
        Also check the BICL statement (:attr:`BandCheck.biceps`).

    Returns
    -------
    BandCheck
    """
    if not isinstance(anatomy, Anatomy):
        raise InputError(f"anatomy must be a shoulder_drake.Anatomy, given {type(anatomy).__name__}.")
    if options is not None and not isinstance(options, WrapOptions):
        raise InputError(f"options must be a WrapOptions or None, given {type(options).__name__}.")
    tol = _tolerance("tolerance_m", tolerance_m)
    thr = _tolerance("sign_threshold_m", sign_threshold_m)
    processes = positive_int("processes", processes)
    if step_rad is not None:
        step_rad = positive("step_rad", step_rad)
    rows = read_t8()
    fmax = {s: anatomy.muscle(s).fmax_N for segs in MUSCLE_GROUPS.values() for s in segs}
    values: dict[tuple[str, str, int], tuple[float, bool]] = {}
    curves: list[ModelCurve] = []
    bic: list[BicepsCheck] = []
    warnings: list[str] = []

    def group_curves(plane: str, muscles: Sequence[str], sweep, j: int) -> list[tuple[str, np.ndarray, list[bool]]]:
        out = []
        for m in muscles:
            ids = MUSCLE_GROUPS[m]
            f = [fmax[s] for s in ids]
            out.append((m, np.array([fmax_weighted_mean([mp[s].moment_arms_m[j] for s in ids], f) for mp in sweep]),
                        [all(mp[s].converged for s in ids) for mp in sweep]))
        return out

    def run(plane: str, angles: np.ndarray, segs: Sequence[str], what: str):
        sweep = wrap_many(anatomy, [_pose(plane, a) for a in angles], muscles=segs, options=options,
                          processes=processes, progress=len(angles) > 20)
        for a, mp in zip(angles, sweep):
            warnings.extend(f"{what} sweep, {plane} {math.degrees(a):g} deg: {w}" for w in mp.warnings)
        return sweep

    for plane, (_, _, j) in PLANES.items():
        prow = [r for r in rows if r.plane == plane]
        if not prow:
            continue
        muscles = list(dict.fromkeys(r.muscle for r in prow))
        segs = [s for m in muscles for s in MUSCLE_GROUPS[m]]
        extra: tuple[float, ...] = ()
        if plane == "scaption" and biceps:
            segs.append(BICEPS_ID)
            extra = BICEPS_ANGLES_RAD
        # The verdicts come from the sweep at the T8 angles only, whatever step_rad is: the paths are
        # warm-started along a sweep, and a segment can settle on a different route when the sweep
        # is sampled differently (see BandCheck.curve_differences).
        angles = _sweep_angles((r.angle_rad for r in prow), extra, None)
        sweep = run(plane, angles, segs, "verdict")
        for m, curve, ok in group_curves(plane, muscles, sweep, j):
            for a, v, c in zip(angles, curve, ok):
                values[(plane, m, _angle_key(a))] = (float(v), c)
            if step_rad is None:
                curves.append(ModelCurve(plane=plane, muscle=m, angles_rad=readonly(angles),
                                         moment_arm_m=readonly(curve), converged=readonly(ok, bool)))
        if plane == "scaption" and biceps:
            keys = [_angle_key(a) for a in angles]
            for a in BICEPS_ANGLES_RAD:
                mp = sweep[keys.index(_angle_key(a))]
                v = float(mp[BICEPS_ID].moment_arms_m[0])
                bic.append(BicepsCheck(angle_rad=a, moment_arm_m=v, abducts=v > 0, converged=mp[BICEPS_ID].converged))
        if step_rad is not None:
            fine = _sweep_angles(angles, (), step_rad)
            fine_sweep = run(plane, fine, [s for m in muscles for s in MUSCLE_GROUPS[m]], "curve")
            curves += [ModelCurve(plane=plane, muscle=m, angles_rad=readonly(fine), moment_arm_m=readonly(curve),
                                  converged=readonly(ok, bool))
                       for m, curve, ok in group_curves(plane, muscles, fine_sweep, j)]
    recs = band_records(rows, lambda p, m, a: values[(p, m, _angle_key(a))][0], tol, thr)
    recs = tuple(replace(r, converged=values[(r.plane, r.muscle, _angle_key(r.angle_rad))][1]) for r in recs)
    out = BandCheck(anatomy_id=anatomy.identifier, tolerance_m=tol, sign_threshold_m=thr, records=recs,
                    biceps=tuple(bic), curves=tuple(curves), warnings=tuple(dict.fromkeys(warnings)))
    fr = out.fractions
    log.info("moment arms in the T8 bands: %s", ", ".join(f"{k} {v:.0%}" for k, v in fr.items()))
    return out


__all__ = [
    "T8Row", "read_t8", "parse_t8", "fmax_weighted_mean", "band", "in_band", "sign_ok", "band_records",
    "BandRecord", "BicepsCheck", "ModelCurve", "BandCheck", "moment_arm_bands", "MUSCLE_GROUPS", "PLANES",
    "ROW_COLUMNS", "T8_FILE",
]
