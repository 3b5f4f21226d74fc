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

import math
from dataclasses import replace
from typing import Callable, Iterable, Mapping, Sequence

import numpy as np

from .._checks import finite_scalar, positive, positive_int, readonly
from .._log import get_logger
from ..anatomy.frames import Pose
from ..anatomy.model import Anatomy
from ..errors import InputError
from .sweep import wrap_many
from .types import WrapOptions
from .bands_results import ROW_COLUMNS, BandCheck, BandRecord, BicepsCheck, ModelCurve
from .bands_rules import (
    _ANGLE_EPS, BICEPS_ANGLES_RAD, BICEPS_ID, DEFAULT_SIGN_THRESHOLD_M, DEFAULT_TOLERANCE_M, MUSCLE_GROUPS, PLANES,
    T8_COLUMNS, T8_FILE, T8Row, _tolerance, band, fmax_weighted_mean, in_band, parse_t8, read_t8, sign_ok,
)

log = get_logger(__name__)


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
    "ROW_COLUMNS", "T8_FILE", "T8_COLUMNS",
]

