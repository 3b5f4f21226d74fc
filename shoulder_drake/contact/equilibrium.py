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

With ``solve_equilibrium_free`` the humerus also rotates about its head
centre: the applied moment then comes from :class:`MuscleMomentModel` (the
muscles' lines re-aim at fixed points of their free spans as the humerus
turns, which gives the joint its rotational stiffness; a rigid sphere's
contact moment about its centre is zero, so contact alone would leave the
rotation undetermined).

Status: ``converged`` (|r| <= max(1e-3 |F_applied|, 0.01 N)); ``no_contact``
(the applied force does not press the head into the glenoid: no seat
exists); ``dislocated`` (the head left the socket, i.e. moved more than
``max_translation_m``, or contact was lost while the load presses in, or
no seat was found and the unbalanced force lies closer to the glenoid
plane than to its normal, along the applied shear: the load exceeds the
socket's peak resistance);
``not_converged``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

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
    rotation_rad : (3,) rotation vector of the humerus relative to the given pose
        (zero unless rotations were free); residual_moment_Nm likewise.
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
    rotation_rad: np.ndarray = field(default_factory=lambda: np.zeros(3))
    residual_moment_Nm: float = 0.0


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
    if np.linalg.norm(r) <= tol:
        return result(p, F, infos, "converged", max_iterations, J)
    # No seat found.  If what is left is shear (the socket's resistance peaked and the
    # head keeps sliding), the head is dislocating: say so rather than "not converged".
    r_t = r - (r @ n) * n
    shear = F_app - (F_app @ n) * n
    if np.linalg.norm(r_t) > abs(r @ n) and (r_t @ shear) > 0:
        return result(p, F, infos, "dislocated", max_iterations, J)
    return result(p, F, infos, "not_converged", max_iterations, J)


@dataclass(frozen=True)
class MuscleMomentModel:
    """Applied moment about the head centre as the humerus turns by a small rotation.

    Each muscle keeps its force F_i; its exit point r_i turns with the
    humerus while the far end of its free span, Q_i = r_i + 50 mm u_i, stays
    put, so the line of action re-aims at Q_i.  External point loads turn
    with the humerus and keep their direction; pure torques stay.  This is
    the muscles' rotational stiffness that makes a free-rotation
    equilibrium well posed (a rigid sphere's contact moment about its centre
    is zero).
    """

    forces_N: np.ndarray
    exit_points_J: np.ndarray
    anchors_J: np.ndarray
    load_points_J: np.ndarray
    load_forces_J: np.ndarray
    torque_J: np.ndarray

    @classmethod
    def from_solution(cls, paths, solution, load, pose) -> "MuscleMomentModel":
        r = paths.points_of_application_m
        u = paths.lines_of_action
        pts = np.array([pose.R_JH @ f.p_H for f in load.forces]).reshape(-1, 3)
        fs = np.array([f.force_J for f in load.forces]).reshape(-1, 3)
        return cls(np.asarray(solution.forces_N, float), r, r + 0.05 * u, pts, fs, np.asarray(load.torque_J, float))

    def _lines(self, dR: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        r = self.exit_points_J @ dR.T  # relative to the head centre, which is at p
        u = self.anchors_J - (p + r)
        return r, u / np.linalg.norm(u, axis=1)[:, None]

    def force(self, dR: np.ndarray, p: np.ndarray | None = None) -> np.ndarray:
        """(3,) applied force on the humerus, N, humerus turned by dR and moved by p."""
        _, u = self._lines(dR, np.zeros(3) if p is None else p)
        return self.forces_N @ u + self.load_forces_J.sum(0)

    def moment(self, dR: np.ndarray, p: np.ndarray | None = None) -> np.ndarray:
        """(3,) applied moment about the (moved) head centre, N m."""
        r, u = self._lines(dR, np.zeros(3) if p is None else p)
        m = (self.forces_N[:, None] * np.cross(r, u)).sum(0) + self.torque_J
        if len(self.load_points_J):
            m = m + np.cross(self.load_points_J @ dR.T, self.load_forces_J).sum(0)
        return m


def solve_equilibrium_free(cp: ContactPlant, R_JH: np.ndarray, model: MuscleMomentModel, *,
                           max_iterations: int = 40, max_translation_m: float = 8e-3,
                           max_rotation_step_rad: float = np.radians(0.5)) -> Equilibrium:
    """Equilibrium with the humerus free to rotate about its head centre as well as translate.

    Unknowns: translation p and a rotation vector theta (humerus pose
    exp(theta) R_JH); residuals: net force and net moment about the head
    centre, the applied ones from :class:`MuscleMomentModel`, the contact
    moment from Drake's contact wrench (about the contact-surface centroid,
    moved to the head centre).  Starts from the fixed-rotation solution.
    """
    from scipy.spatial.transform import Rotation

    t0 = time.perf_counter()
    fixed = solve_equilibrium(cp, R_JH, model.force(np.eye(3)), details=False)
    if fixed.status != "converged":
        return fixed
    evals = fixed.evaluations
    scale_F = max(float(np.linalg.norm(model.force(np.eye(3)))), 1.0)
    tol_F = max(1e-3 * scale_F, 0.01)
    tol_M = 1e-3 * scale_F * 0.02  # 0.1 % of the load times a 20 mm lever

    def residual(x: np.ndarray):
        nonlocal evals
        evals += 1
        dR = Rotation.from_rotvec(x[3:]).as_matrix()
        p = x[:3]
        cp.set_pose(dR @ R_JH, p)
        results = cp.plant.get_contact_results_output_port().Eval(cp.plant_context)
        F = np.zeros(3)
        M = np.zeros(3)
        for i in range(results.num_hydroelastic_contacts()):
            info = results.hydroelastic_contact_info(i)
            sgn = cp._sign(info)
            f = sgn * np.asarray(info.F_Ac_W().translational())
            tau = sgn * np.asarray(info.F_Ac_W().rotational())
            c = np.asarray(info.contact_surface().centroid())
            F += f
            M += tau + np.cross(c - p, f)
        r = np.r_[F + model.force(dR, p), M + model.moment(dR, p)]
        return r, F

    x = np.r_[fixed.translation_J, np.zeros(3)]
    r, F = residual(x)
    J = np.empty((6, 6))
    steps = np.r_[np.full(3, 5e-6), np.full(3, 1e-4)]
    for k in range(6):
        e = np.zeros(6)
        e[k] = steps[k]
        J[:, k] = (residual(x + e)[0] - r) / steps[k]
    status = "not_converged"
    it = 0
    for it in range(1, max_iterations + 1):
        if np.linalg.norm(r[:3]) <= tol_F and np.linalg.norm(r[3:]) <= tol_M:
            status = "converged"
            break
        dx = -np.linalg.lstsq(J, r, rcond=None)[0]
        if np.linalg.norm(dx[:3]) > 2.5e-4:
            dx *= 2.5e-4 / np.linalg.norm(dx[:3])
        if np.linalg.norm(dx[3:]) > max_rotation_step_rad:
            dx *= max_rotation_step_rad / np.linalg.norm(dx[3:])
        r_new, F_new = residual(x + dx)
        J = J + np.outer(r_new - r - J @ dx, dx) / (dx @ dx)
        x, r, F = x + dx, r_new, F_new
        if np.linalg.norm(x[:3]) > max_translation_m:
            status = "dislocated"
            break
    p = x[:3]
    frame = cp.articular.glenoid_frame()
    tr = tuple(float(v) * 1e3 for v in (frame[1] @ p, frame[2] @ p, frame[0] @ p))
    fn = float(np.linalg.norm(F))
    cp.set_pose(Rotation.from_rotvec(x[3:]).as_matrix() @ R_JH, p)
    _, infos = cp.contact()
    area, peak, cop = _surface_stats(infos) if infos else (0.0, 0.0, np.zeros(3))
    return Equilibrium(p.copy(), tr, F.copy(), fn, area, fn / area if area > 0 else 0.0, peak, cop,
                       float(np.linalg.norm(r[:3])), it, evals, status, time.perf_counter() - t0, None,
                       x[3:].copy(), float(np.linalg.norm(r[3:])))


__all__ = ["Equilibrium", "solve_equilibrium", "solve_equilibrium_free", "MuscleMomentModel"]
