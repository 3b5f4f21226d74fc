"""The T8 table and the band rule of :mod:`.bands`: the published curves, the Fmax-weighted group
mean, band and sign verdicts."""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass
from importlib import resources
from typing import Sequence

import numpy as np

from .._checks import finite_scalar
from .._log import get_logger
from .._repr import summary_repr
from ..errors import InputError, ModelError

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
