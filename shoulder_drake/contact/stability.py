"""Stability ratios by the cadaver protocol (concavity-compression; Lippitt et al. 1993).

A compression C (50 N) along -n presses the head into the glenoid; a shear
is applied in one of the glenoid-plane directions (0 = superior, 90 deg =
anterior, ...).  The stability ratio is the peak shear / C.

Displacement-controlled (default): the head centre is moved along the
direction by delta in 0.25 mm steps; at each step the normal and the
perpendicular in-plane positions are solved so the contact force presses
back with C and has no sideways component; the contact force's component
against the direction is the resisting shear.  Its peak over delta (the
curve falls after it) is the ratio.

Force-controlled (``method="force"``): bisection on the shear S with full
3-DOF static equilibria under -C n + S d; the largest S that still has an
equilibrium within ``max_translation_m`` is the ratio.  Both agree to a
few hundredths (tested).
"""

from __future__ import annotations

import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass

import multiprocessing as mp

import numpy as np

from ..forces.stability import DIRECTION_NAMES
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


def displacement_ratio(cp: ContactPlant, angle: float, compression_N: float = 50.0, step_m: float = 2.5e-4,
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
    J = None
    best, best_delta, delta = 0.0, 0.0, 0.0
    while delta <= max_translation_m:
        r, F = g(delta, x)
        if J is None:
            J = np.empty((2, 2))
            for k, h in enumerate((5e-6, 5e-6)):
                dx = np.zeros(2)
                dx[k] = h
                J[:, k] = (g(delta, x + dx)[0] - r) / h
        for _ in range(30):
            if abs(r[0]) < 1e-3 * C and abs(r[1]) < 1e-3 * C:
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
        ratio = -(F @ d) / C
        if ratio > best:
            best, best_delta = ratio, delta
        elif delta > best_delta + 1e-3 and ratio < best - 0.05:
            break  # past the peak: the head is riding over the rim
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
    angle, C, method = args
    assert _WORKER is not None
    if method == "displacement":
        return displacement_ratio(_WORKER, angle, C)
    return force_ratio(_WORKER, angle, C), float("nan")


def stability_ratios(cp: ContactPlant, compression_N: float = 50.0, angles_deg=ANGLES_DEG,
                     method: str = "displacement", processes: int = 1) -> StabilityRatios:
    """Stability ratios in the given directions (default the eight protocol directions)."""
    from ..errors import InputError

    if method not in ("displacement", "force"):
        raise InputError(f"method must be 'displacement' or 'force', given {method!r}.")
    if not compression_N > 0:
        raise InputError(f"compression_N must be positive, given {compression_N!r}.")
    t0 = time.perf_counter()
    angles = np.radians(np.asarray(angles_deg, float))
    jobs = [(float(a), float(compression_N), method) for a in angles]
    global _WORKER
    _WORKER = cp
    try:
        if processes > 1:
            with ProcessPoolExecutor(max_workers=processes, mp_context=mp.get_context("fork")) as ex:
                out = list(ex.map(_work, jobs))
        else:
            out = [_work(j) for j in jobs]
    finally:
        _WORKER = None
    names = tuple(DIRECTION_NAMES[int(round(np.degrees(a) / 45)) % 8] if abs(np.degrees(a) % 45) < 1e-9
                  else f"dir{np.degrees(a):g}" for a in angles)
    return StabilityRatios(names, angles, np.array([o[0] for o in out]), np.array([o[1] for o in out]),
                           float(compression_N), method, time.perf_counter() - t0)


def contact_criterion(cp: ContactPlant, compression_N: float = 50.0, processes: int = 2):
    """The forces stage's :class:`~shoulder_drake.forces.RatioCriterion` with this model's computed limits."""
    from ..forces.stability import RatioCriterion

    return RatioCriterion(stability_ratios(cp, compression_N, processes=processes).limits, name="ratio (contact model)")


__all__ = ["StabilityRatios", "stability_ratios", "displacement_ratio", "force_ratio", "contact_criterion",
           "ANGLES_DEG"]
