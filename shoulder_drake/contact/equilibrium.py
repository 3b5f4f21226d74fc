"""Static equilibrium of the free humeral head against the glenoid (rotations fixed).

Unknown: the head-centre translation p (3,) in J; the humerus keeps the
pose's orientation (for a spherical head the contact moment about its
centre is negligible).  Residual r(p) = F_contact(p) + F_applied, with
F_applied the force of the muscles and the external load on the humerus
(the forces stage's joint reaction).  Muscle lines of action are kept
fixed over these sub-millimetre translations.

Solver: Newton with a finite-difference Jacobian on the first iteration and
Broyden updates after it (each contact evaluation costs ~10 ms), a 0.25 mm
step limit and backtracking on |r|.  Warm starts reuse the previous
solution and Jacobian.  ``StaticEquilibriumProblem`` cannot be used: it
does not support hydroelastic contact.

Status: ``converged`` (|r| <= max(1e-3 |F_applied|, 0.01 N)); ``no_contact``
(the applied force does not press the head into the glenoid: no seat
exists); ``dislocated`` (the head left the socket, i.e. moved more than
``max_translation_m``, or contact was lost while the load presses in);
``not_converged``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from .plant import ContactPlant


@dataclass(frozen=True)
class Equilibrium:
    """Result of :func:`solve_equilibrium` (SI units; ``translation_mm`` for reports).

    translation_J : (3,) m, head centre relative to the reference seat (J origin)
    translation_mm : (superior, anterior, lateral) in the glenoid frame, mm
    contact_force_J : (3,) N on the humerus; contact_force_N its magnitude
    contact_area_m2, mean_pressure_Pa, peak_pressure_Pa
    center_of_pressure_J : (3,) m (area-weighted centroid of the contact surfaces)
    residual_N, iterations, evaluations, status, wall_time_s
    """

    translation_J: np.ndarray
    translation_mm: tuple[float, float, float]
    contact_force_J: np.ndarray
    contact_force_N: float
    contact_area_m2: float
    mean_pressure_Pa: float
    peak_pressure_Pa: float
    center_of_pressure_J: np.ndarray
    residual_N: float
    iterations: int
    evaluations: int
    status: str
    wall_time_s: float
    jacobian: np.ndarray | None = None


def _surface_stats(infos) -> tuple[float, float, np.ndarray]:
    area, peak, cop = 0.0, 0.0, np.zeros(3)
    for info in infos:
        cs = info.contact_surface()
        a = cs.total_area()
        area += a
        cop += a * np.asarray(cs.centroid())
        field = cs.tri_e_MN() if cs.is_triangle() else cs.poly_e_MN()
        peak = max(peak, max(field.EvaluateAtVertex(v) for v in range(cs.num_vertices())))
    return area, peak, (cop / area if area > 0 else cop)


def solve_equilibrium(cp: ContactPlant, R_JH: np.ndarray, F_applied_J: np.ndarray, *, p0: np.ndarray | None = None,
                      J0: np.ndarray | None = None, max_iterations: int = 40, max_translation_m: float = 8e-3,
                      fd_step_m: float = 5e-6, max_step_m: float = 2.5e-4, details: bool = True) -> Equilibrium:
    """Find the head translation at which contact balances ``F_applied_J`` (N, on the humerus, in J)."""
    t0 = time.perf_counter()
    n = cp.articular.normal
    F_app = np.asarray(F_applied_J, float)
    scale = max(float(np.linalg.norm(F_app)), 1.0)
    tol = max(1e-3 * np.linalg.norm(F_app), 0.01)
    evals = 0

    def residual(p: np.ndarray):
        nonlocal evals
        evals += 1
        cp.set_pose(R_JH, p)
        F, infos = cp.contact()
        return F + F_app, F, infos

    def result(p, F, infos, status, it, J):
        area, peak, cop = _surface_stats(infos) if (details and infos) else (0.0, 0.0, np.zeros(3))
        frame = cp.articular.glenoid_frame()
        tr = tuple(float(v) * 1e3 for v in (frame[1] @ p, frame[2] @ p, frame[0] @ p))
        fn = float(np.linalg.norm(F))
        return Equilibrium(p.copy(), tr, F.copy(), fn, area, fn / area if area > 0 else 0.0, peak, cop,
                           float(np.linalg.norm(F + F_app)), it, evals, status, time.perf_counter() - t0, J)

    if F_app @ n >= 0:  # nothing presses the head into the glenoid
        p = np.zeros(3) if p0 is None else np.asarray(p0, float)
        r, F, infos = residual(p)
        return result(p, F, infos, "no_contact", 0, J0)
    p = (-1e-5 * n) if p0 is None else np.asarray(p0, float).copy()
    r, F, infos = residual(p)
    J = None if J0 is None else np.asarray(J0, float).copy()
    if J is None:
        J = np.empty((3, 3))
        for k in range(3):
            e = np.zeros(3)
            e[k] = fd_step_m
            J[:, k] = (residual(p + e)[0] - r) / fd_step_m
    for it in range(1, max_iterations + 1):
        if np.linalg.norm(r) <= tol:
            return result(p, F, infos, "converged", it - 1, J)
        try:
            dp = -np.linalg.solve(J, r)
        except np.linalg.LinAlgError:
            dp = -r / scale * 1e-4
        if np.linalg.norm(dp) > max_step_m:
            dp *= max_step_m / np.linalg.norm(dp)
        lam = 1.0
        for _ in range(8):
            p_new = p + lam * dp
            r_new, F_new, infos_new = residual(p_new)
            if np.linalg.norm(r_new) < np.linalg.norm(r) or lam < 0.02:
                break
            lam *= 0.5
        s = p_new - p
        y = r_new - r
        if s @ s > 0:
            J = J + np.outer(y - J @ s, s) / (s @ s)  # Broyden's good update
        p, r, F, infos = p_new, r_new, F_new, infos_new
        if np.linalg.norm(p) > max_translation_m or not infos:
            return result(p, F, infos, "dislocated", it, J)
    return result(p, F, infos, "converged" if np.linalg.norm(r) <= tol else "not_converged", max_iterations, J)


__all__ = ["Equilibrium", "solve_equilibrium"]
