"""Stability ratios by the cadaver protocol (concavity-compression; Lippitt et al. 1993).

A compression C (50 N) along -n presses the head into the glenoid; a shear
is applied in one of the glenoid-plane directions (0 = superior, 90 deg =
anterior, ...).  The stability ratio is the peak shear / C.

Displacement-controlled (default): the head centre is moved along the
direction by delta in 0.5 mm steps (the curve is flat at its peak: 0.1 mm
steps change the ratio by < 0.001); at each step the normal and the
perpendicular in-plane positions are solved so the contact force presses
back with C and has no sideways component; the contact force's component
against the direction is the resisting shear.  Its peak over delta is the
ratio; the sweep stops once the curve has fallen 0.02 below its peak at
least 0.5 mm past it (stopping later changed none of 48 ratios checked).

Force-controlled (``method="force"``): bisection on the shear S with full
3-DOF static equilibria under -C n + S d; the largest S that still has an
equilibrium within ``max_translation_m`` is the ratio.  Both agree to a
few hundredths (tested).
"""

from __future__ import annotations

import os
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass

import multiprocessing as mp

import numpy as np

from ..anatomy.glenoid import DIRECTION_NAMES
from .equilibrium import solve_equilibrium
from .plant import ContactPlant

ANGLES_DEG = tuple(float(a) for a in np.arange(0, 360, 45))


@dataclass(frozen=True)
class StabilityRatios:
    """Stability ratios by direction.

    names : tuple of str (the eight protocol directions, or ``dir<deg>``)
    angles_rad : (k,) float, in the glenoid plane from superior towards anterior
    ratios : (k,) float
    peak_translation_m : (k,) float, tangential translation at the peak (displacement method)
    compression_N : float; method : str; wall_time_s : float
    """

    names: tuple[str, ...]
    angles_rad: np.ndarray
    ratios: np.ndarray
    peak_translation_m: np.ndarray
    compression_N: float
    method: str
    wall_time_s: float

    def as_dict(self) -> dict[str, float]:
        return {n: float(r) for n, r in zip(self.names, self.ratios)}

    @property
    def limits(self) -> tuple[float, ...]:
        """The ratios as directional limits for :class:`shoulder_drake.forces.RatioCriterion`."""
        return tuple(float(r) for r in self.ratios)


def _frame(cp: ContactPlant, frame) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    if frame is None:
        return cp.articular.normal, cp.articular.superior, cp.articular.anterior
    n, s, a = (np.asarray(v, float) for v in frame)
    return n, s, a


def _direction(cp: ContactPlant, angle: float, frame=None) -> np.ndarray:
    _, s, a = _frame(cp, frame)
    return np.cos(angle) * s + np.sin(angle) * a


def displacement_ratio(cp: ContactPlant, angle: float, compression_N: float = 50.0, step_m: float = 5e-4,
                       max_translation_m: float = 1.2e-2, frame=None) -> tuple[float, float]:
    """(peak shear / compression, tangential translation at the peak) in one direction.

    At each imposed translation delta along the direction d, the normal
    position z and the perpendicular in-plane position w (e = n x d) are
    solved so that the contact force presses back with C along n and has no
    component along e (the head is free to slide sideways, as in the
    cadaver rigs): Newton on (z, w) with a finite-difference Jacobian at the
    first step and Broyden updates, warm-started from the previous delta.

    ``frame`` = (n, s, a) fixes the compression axis and the shear
    directions (default: the articular model's own glenoid frame).  What-if
    studies of glenoid version or inclination pass the *intact* frame, so
    the load stays put while the socket turns.
    """
    n = _frame(cp, frame)[0]
    d = _direction(cp, angle, frame)
    e = np.cross(n, d)
    C = float(compression_N)

    def g(delta: float, x: np.ndarray):
        cp.set_pose(np.eye(3), delta * d + x[0] * n + x[1] * e)
        F, _ = cp.contact()
        return np.array([F @ n - C, F @ e]), F

    x = np.array([-2e-5, 0.0])
    x_prev = None
    J = None
    best, best_delta, delta = 0.0, 0.0, 0.0
    while delta <= max_translation_m:
        x_last = x.copy()
        if x_prev is not None:  # secant predictor along the path: saves Newton steps
            x = x + (x - x_prev)
        r, F = g(delta, x)
        if J is None:
            J = np.empty((2, 2))
            for k, h in enumerate((5e-6, 5e-6)):
                dx = np.zeros(2)
                dx[k] = h
                J[:, k] = (g(delta, x + dx)[0] - r) / h
        converged = False
        for _ in range(30):
            if abs(r[0]) < 1e-3 * C and abs(r[1]) < 1e-3 * C:
                converged = True
                break
            try:
                dx = -np.linalg.solve(J, r)
            except np.linalg.LinAlgError:
                break
            n_dx = np.linalg.norm(dx)
            if n_dx > 5e-4:
                dx *= 5e-4 / n_dx
            r_new, F_new = g(delta, x + dx)
            J = J + np.outer(r_new - r - J @ dx, dx) / (dx @ dx)
            x, r, F = x + dx, r_new, F_new
        x_prev = x_last
        ratio = -(F @ d) / C
        if converged and ratio > best:
            best, best_delta = ratio, delta
        elif best > 0 and delta > best_delta + 5e-4 and ratio < best - 0.02:
            # Past a peak: the head is riding over the rim.  (Not before one:
            # a turned socket can push the head forwards at first, ratio < 0.)
            break
        delta += step_m
    return best, best_delta


def force_ratio(cp: ContactPlant, angle: float, compression_N: float = 50.0, max_translation_m: float = 6e-3,
                iterations: int = 12) -> float:
    """Largest shear / compression with a static equilibrium (bisection on the shear)."""
    n = cp.articular.normal
    d = _direction(cp, angle)
    C = float(compression_N)
    lo, hi = 0.0, 1.5
    seed = solve_equilibrium(cp, np.eye(3), -C * n, details=False)
    p0, J0 = seed.translation_J, seed.jacobian
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        e = solve_equilibrium(cp, np.eye(3), -C * n + mid * C * d, p0=p0, J0=J0, details=False,
                              max_translation_m=max_translation_m, max_iterations=60)
        if e.status == "converged":
            lo, p0, J0 = mid, e.translation_J, e.jacobian
        else:
            hi = mid
    return lo


_WORKER: ContactPlant | None = None


def _work(args):
    angle, C, method, frame = args
    assert _WORKER is not None
    if method == "displacement":
        return displacement_ratio(_WORKER, angle, C, frame=frame)
    return force_ratio(_WORKER, angle, C), float("nan")


def _names(angles: np.ndarray) -> tuple[str, ...]:
    return tuple(DIRECTION_NAMES[int(round(np.degrees(a) / 45)) % 8] if abs(np.degrees(a) % 45) < 1e-9
                 else f"dir{np.degrees(a):g}" for a in angles)


def _run_jobs(cp: ContactPlant, jobs: list, processes: int) -> list:
    global _WORKER
    _WORKER = cp
    try:
        if processes > 1 and len(jobs) > 1:
            with ProcessPoolExecutor(max_workers=processes, mp_context=mp.get_context("fork")) as ex:
                return list(ex.map(_work, jobs))
        return [_work(j) for j in jobs]
    finally:
        _WORKER = None


def _check_method(method: str) -> None:
    from ..errors import InputError

    if method not in ("displacement", "force"):
        raise InputError(f"method must be 'displacement' or 'force', given {method!r}.")


def stability_ratios(cp: ContactPlant, compression_N: float = 50.0, angles_deg=ANGLES_DEG,
                     method: str = "displacement", processes: int = 1, frame=None) -> StabilityRatios:
    """Stability ratios in the given directions (default the eight protocol directions).

    ``frame`` = (n, s, a): compression axis and shear directions (default the
    articular model's own; see :func:`displacement_ratio`).
    """
    from .._checks import positive

    return stability_table(cp, (positive("compression_N", compression_N),), angles_deg, method, processes, frame,
                           cache=False)[0]


#: Bump when the ratio computation changes, so cached tables are not reused.
TABLE_VERSION = 4


def stability_table(cp: ContactPlant, compressions_N, angles_deg=ANGLES_DEG, method: str = "displacement",
                    processes: int = 1, frame=None, cache: bool = True) -> tuple[StabilityRatios, ...]:
    """Stability ratios at several compressions, all directions in one process pool.

    Parameters
    ----------
    cp : ContactPlant
    compressions_N : (m,) float, N, each > 0
    angles_deg, method, frame : as :func:`stability_ratios`
    processes : worker processes for the m x k sweeps
    cache : reuse / store each row on disk next to the plant's cached meshes
        (keyed by the anatomy, the articular parameters, the frame, the
        compression and :data:`TABLE_VERSION`); rows read from the cache
        report ``wall_time_s`` 0.

    Returns
    -------
    tuple of StabilityRatios, one per compression
    """
    import hashlib
    import json

    from .._checks import positive

    _check_method(method)
    Cs = [positive("compressions_N", c) for c in np.atleast_1d(np.asarray(compressions_N, float))]
    angles = np.radians(np.asarray(angles_deg, float))
    fr = None if frame is None else tuple(tuple(float(x) for x in np.asarray(v, float)) for v in frame)

    def path(c: float):
        if not cache or cp.cache_folder is None:
            return None
        key = hashlib.sha256(repr((TABLE_VERSION, method, c, tuple(np.round(angles, 12)), fr)).encode()).hexdigest()
        return cp.cache_folder / f"stability_{key[:16]}.json"

    rows: dict[float, StabilityRatios] = {}
    for c in Cs:
        p = path(c)
        if p is not None and p.exists():
            d = json.loads(p.read_text())
            rows[c] = StabilityRatios(_names(angles), angles, np.array(d["ratios"]), np.array(d["peak_translation_m"]),
                                      c, method, 0.0)
    todo = [c for c in Cs if c not in rows]
    if todo:
        t0 = time.perf_counter()
        jobs = [(float(a), c, method, fr) for c in todo for a in angles]
        out = _run_jobs(cp, jobs, processes)
        wall = (time.perf_counter() - t0) / len(todo)
        for i, c in enumerate(todo):
            o = out[i * len(angles):(i + 1) * len(angles)]
            r = StabilityRatios(_names(angles), angles, np.array([x[0] for x in o]), np.array([x[1] for x in o]),
                                c, method, wall)
            rows[c] = r
            p = path(c)
            if p is not None:
                tmp = p.with_suffix(f".{os.getpid()}.tmp")
                tmp.write_text(json.dumps({"compression_N": c, "ratios": r.ratios.tolist(),
                                           "peak_translation_m": r.peak_translation_m.tolist()}))
                tmp.replace(p)  # atomic, so a concurrent run never reads half a file
    return tuple(rows[c] for c in Cs)


def contact_criterion(cp: ContactPlant, compression_N: float = 50.0, processes: int = 2):
    """The forces stage's :class:`~shoulder_drake.forces.RatioCriterion` with this model's computed limits."""
    from ..forces.stability import RatioCriterion

    return RatioCriterion(stability_ratios(cp, compression_N, processes=processes).limits, name="ratio (contact model)")


__all__ = ["StabilityRatios", "stability_ratios", "displacement_ratio", "force_ratio", "contact_criterion",
           "ANGLES_DEG"]
