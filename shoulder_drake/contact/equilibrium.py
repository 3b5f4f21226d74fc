"""Static equilibrium of the free humeral head against the glenoid (rotations fixed).

Unknown: the head-centre translation p (3,) in J; the humerus keeps the
pose's orientation (for a spherical head the contact moment about its
centre is negligible).  Residual r(p) = F_contact(p) + F_applied, with
F_applied the force of the muscles and the external load on the humerus
(the forces stage's joint reaction).  Muscle lines of action are kept
fixed over these sub-millimetre translations.

Solver: Newton with a finite-difference Jacobian on the first iteration and
Broyden updates after it (each contact evaluation costs ~10 ms), a 0.25 mm
step limit and backtracking on |r|; a step that fails on the Broyden
Jacobian is retried on a fresh finite-difference one before it is halved,
and two fresh steps in a row that each lower |r| by less than 1 % end the
solve (stuck where no seat is: classified as below).  Warm starts reuse the
previous solution and Jacobian.  ``StaticEquilibriumProblem`` cannot be used: it
does not support hydroelastic contact.

With ``solve_equilibrium_free`` the humerus also rotates about its head
centre: the applied moment then comes from :class:`MuscleMomentModel` (the
muscles' lines re-aim at fixed points of their free spans as the humerus
turns, which gives the joint its rotational stiffness; a rigid sphere's
contact moment about its centre is zero, so contact alone would leave the
rotation undetermined).

Status: ``converged`` (|r| <= max(1e-3 |F_applied|, 0.01 N), r finite): the
head is seated.  Every other status means it is not, and the result then
carries NaN for the translation (``translation_mm``), the contact force,
area, pressures and centre of pressure, so a row that did not seat cannot
be read or plotted as if it had; ``translation_J_m`` and ``residual_N`` stay
as diagnostics (where the solver stopped, what was left unbalanced there).
``no_contact``: the applied force does not press the head into the glenoid,
so no seat exists (nothing is evaluated).  ``dislocated``: the head left the
socket (moved more than ``max_translation_m``, or contact was lost while the
load presses in), or no seat was found and the unbalanced force points along
the applied shear while lying closer to the glenoid plane than to its
normal, or lifting the head out of the socket (the load exceeds the
socket's peak resistance: the head rides over the rim).  ``not_converged``:
none of these.  A non-finite applied force, or one whose magnitude
overflows, is refused (``InputError``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .._checks import finite_array, positive, readonly
from .._json import jsonable
from .._repr import summary_repr
from ..errors import InputError
from ._newton import Backtrack, newton_broyden
from .plant import ContactPlant

#: The status of a seated head; every other status carries NaN contact numbers.
SEATED = "converged"
#: Every status :func:`solve_equilibrium` and :func:`solve_equilibrium_free` report.
STATUSES = ("converged", "no_contact", "dislocated", "not_converged")

_NAN3 = (float("nan"),) * 3

#: The seat's line search: a fresh forward-difference Jacobian before any halving (a warm start's
#: Broyden Jacobian from another load sent the hardest seats through runs of halvings; a fifth fewer
#: evaluations over the main job's 54 seats, 422 -> 340, the seats within 1 um), and a stop after two
#: fresh-Jacobian steps that each gain < 1 % (a head riding the rim, with no seat to find).
_BACKTRACK = Backtrack(refresh=True, stall_steps=2)


@dataclass(frozen=True, kw_only=True, eq=False, repr=False)
class Equilibrium:
    """Result of :func:`solve_equilibrium` (SI units; ``translation_mm`` for reports).

    translation_J_m : (3,) m, head centre relative to the reference seat (J origin);
        when not seated, where the solver stopped (a diagnostic, not a seat)
    translation_mm : (superior, anterior, lateral) in the glenoid frame, mm (NaN when not seated)
    contact_force_J_N : (3,) N on the humerus; contact_force_N its magnitude (NaN when not seated)
    contact_area_m2 : m^2; mean_pressure_Pa, peak_pressure_Pa : Pa
        (NaN when not seated or when ``details`` was off)
    center_of_pressure_J_m : (3,) m, area-weighted centroid of the contact surfaces (NaN likewise)
    residual_N : N, the unbalanced force at ``translation_J_m``
    iterations, evaluations : Newton steps; contact evaluations
    status : one of :data:`STATUSES` (module docstring); wall_time_s : s
    jacobian : (3, 3) N/m, the Broyden Jacobian at the end (for warm starts), or None
    rotation_rad : (3,) rotation vector of the humerus relative to the given pose
        (zero unless rotations were free; NaN when a free solve did not seat)
    residual_moment_Nm : N m, likewise
    """

    translation_J_m: np.ndarray
    translation_mm: tuple[float, float, float]
    contact_force_J_N: np.ndarray
    contact_force_N: float
    contact_area_m2: float
    mean_pressure_Pa: float
    peak_pressure_Pa: float
    center_of_pressure_J_m: np.ndarray
    residual_N: float
    iterations: int
    evaluations: int
    status: str
    wall_time_s: float
    jacobian: np.ndarray | None = None
    rotation_rad: np.ndarray = field(default_factory=lambda: readonly(np.zeros(3)))
    residual_moment_Nm: float = 0.0

    __repr__ = summary_repr

    @property
    def seated(self) -> bool:
        """The head found its seat (status ``converged``)."""
        return self.status == SEATED

    def to_dict(self) -> dict:
        """The ``equilibrium --json`` fields of this result (mm, MPa, degrees; strict JSON: NaN -> None)."""
        return jsonable({
            "translation_mm": dict(zip(("superior", "anterior", "lateral"), self.translation_mm)),
            "contact_force_N": self.contact_force_N, "contact_area_mm2": self.contact_area_m2 * 1e6,
            "mean_pressure_MPa": self.mean_pressure_Pa * 1e-6, "peak_pressure_MPa": self.peak_pressure_Pa * 1e-6,
            "center_of_pressure_m": np.asarray(self.center_of_pressure_J_m, float), "residual_N": self.residual_N,
            "status": self.status, "iterations": self.iterations,
            "rotation_deg": np.degrees(np.asarray(self.rotation_rad, float)),
            "residual_moment_Nm": self.residual_moment_Nm,
        })


def _surface_stats(infos) -> tuple[float, float, np.ndarray]:
    area, peak, cop = 0.0, 0.0, np.zeros(3)
    for info in infos:
        cs = info.contact_surface()
        a = cs.total_area()
        area += a
        cop += a * np.asarray(cs.centroid())
        e_field = cs.tri_e_MN() if cs.is_triangle() else cs.poly_e_MN()
        peak = max(peak, max(e_field.EvaluateAtVertex(v) for v in range(cs.num_vertices())))
    return area, peak, (cop / area if area > 0 else cop)


def _result(cp: ContactPlant, p: np.ndarray, F: np.ndarray, infos, *, status: str, residual_N: float,
            iterations: int, evaluations: int, t0: float, jacobian=None, details: bool = True,
            rotation_rad=None, residual_moment_Nm: float = 0.0) -> Equilibrium:
    """The reported numbers of a solve; NaN contact numbers unless the head is seated."""
    nan = float("nan")
    if status == SEATED:
        if not details:
            area, peak, cop = nan, nan, np.full(3, nan)
        else:
            area, peak, cop = _surface_stats(infos) if infos else (0.0, 0.0, np.zeros(3))
        frame = cp.articular.glenoid_frame()
        tr = tuple(float(v) * 1e3 for v in (frame[1] @ p, frame[2] @ p, frame[0] @ p))
        fn = float(np.linalg.norm(F))
        mean = fn / area if area > 0 else (nan if np.isnan(area) else 0.0)
    else:
        tr, F, fn, area, mean, peak, cop = _NAN3, np.full(3, nan), nan, nan, nan, nan, np.full(3, nan)
        if rotation_rad is not None:
            rotation_rad = np.full(3, nan)
    return Equilibrium(translation_J_m=readonly(p), translation_mm=tr, contact_force_J_N=readonly(F), contact_force_N=fn,
                       contact_area_m2=area, mean_pressure_Pa=mean, peak_pressure_Pa=peak,
                       center_of_pressure_J_m=readonly(cop), residual_N=float(residual_N), iterations=int(iterations),
                       evaluations=int(evaluations), status=status, wall_time_s=time.perf_counter() - t0,
                       jacobian=None if jacobian is None else readonly(jacobian),
                       rotation_rad=readonly(np.zeros(3) if rotation_rad is None else rotation_rad),
                       residual_moment_Nm=float(residual_moment_Nm))


def _applied_force(F_applied_J) -> np.ndarray:
    F = finite_array("F_applied_J", F_applied_J, (3,))
    with np.errstate(over="ignore"):
        size = np.linalg.norm(F)
    if not np.isfinite(size):  # the tolerance 1e-3 |F| would be infinite: anything would "converge"
        raise InputError(f"F_applied_J must have a finite magnitude (its norm overflows), given {F.tolist()!r}.")
    return F


def _unseated(r: np.ndarray, F_app: np.ndarray, n: np.ndarray) -> str:
    """Status of a solve that found no seat: ``dislocated`` or ``not_converged`` (module docstring)."""
    r_n = r @ n
    r_t = r - r_n * n
    shear = F_app - (F_app @ n) * n
    if (r_t @ shear) > 0:
        # What is left pushes the head along the shear: mostly in the glenoid
        # plane (the socket's resistance peaked and the head keeps sliding), or
        # lifting it out of the socket (it is riding over the rim, stuck where
        # |r| is least; more than a near miss: 1 % of the load, 10x the tolerance).
        if np.linalg.norm(r_t) > abs(r_n) or r_n > 0.01 * np.linalg.norm(F_app):
            return "dislocated"
    return "not_converged"


def solve_equilibrium(cp: ContactPlant, R_JH: np.ndarray, F_applied_J: np.ndarray, *, p0: np.ndarray | None = None,
                      J0: np.ndarray | None = None, max_iterations: int = 40, max_translation_m: float = 8e-3,
                      fd_step_m: float = 5e-6, max_step_m: float = 2.5e-4, details: bool = True,
                      rtol: float = 1e-3, contact0_J_N: np.ndarray | None = None) -> Equilibrium:
    """Find the head translation at which contact balances ``F_applied_J``.

    Parameters
    ----------
    cp : ContactPlant
    R_JH : (3, 3) humerus orientation (kept)
    F_applied_J : (3,) N, the applied force on the humerus in J (finite)
    p0, J0 : (3,) m and (3, 3) N/m, warm start (a previous solution and its ``jacobian``)
    max_iterations : Newton steps at the most
    max_translation_m : m, farther from the reference seat is ``dislocated``
    fd_step_m : m, forward-difference step of the start Jacobian (when no ``J0``) and of the
        line search's fresh ones
    max_step_m : m, longest Newton step
    details : compute the contact area, pressures and centre of pressure (else NaN)
    rtol : converged when the unbalanced force is at most ``rtol`` x |F_applied| (or 0.01 N)
    contact0_J_N : (3,) N, the contact force on the humerus at ``p0`` with this ``R_JH`` (the
        ``contact_force_J_N`` of the solve ``p0`` came from), if known: it saves evaluating the start

    Returns
    -------
    Equilibrium
    """
    t0 = time.perf_counter()
    R_JH = finite_array("R_JH", R_JH, (3, 3))
    F_app = _applied_force(F_applied_J)
    n = cp.articular.normal
    scale = max(float(np.linalg.norm(F_app)), 1.0)
    tol = max(positive("rtol", rtol) * np.linalg.norm(F_app), 0.01)

    if F_app @ n >= 0:  # nothing presses the head into the glenoid: no seat, nothing to evaluate
        p = np.zeros(3) if p0 is None else finite_array("p0", p0, (3,))
        return _result(cp, p, np.zeros(3), [], status="no_contact", residual_N=float(np.linalg.norm(F_app)),
                       iterations=0, evaluations=0, t0=t0, jacobian=J0)

    if contact0_J_N is not None and p0 is None:
        raise InputError("contact0_J_N is the contact force at the warm start p0, which was not given; pass "
                         "both (from the Equilibrium p0 came from) or neither.")

    def residual(p: np.ndarray):
        cp.set_pose(R_JH, p)
        F, infos = cp.contact()
        return F + F_app, (F, infos)

    def left_socket(p: np.ndarray, aux) -> str | None:
        return "dislocated" if np.linalg.norm(p) > max_translation_m or not aux[1] else None

    res = newton_broyden(
        residual, (-1e-5 * n) if p0 is None else finite_array("p0", p0, (3,)),
        converged=lambda r: np.linalg.norm(r) <= tol, max_iterations=max_iterations,
        jacobian=None if J0 is None else finite_array("J0", J0, (3, 3)), fd_steps=(fd_step_m,) * 3,
        step_limits=max_step_m, singular_step=lambda r: -r / scale * 1e-4, backtrack=_BACKTRACK,
        stop=left_socket, check_last=True,
        r0=None if contact0_J_N is None else finite_array("contact0_J_N", contact0_J_N, (3,)) + F_app)
    F, infos = res.aux
    if res.converged:
        status = SEATED
    elif res.why == "dislocated":
        status = "dislocated"
    else:
        status = _unseated(res.r, F_app, n)
    return _result(cp, res.x, F, infos, status=status, residual_N=float(np.linalg.norm(F + F_app)),
                   iterations=res.iterations, evaluations=res.evaluations, t0=t0, jacobian=res.J, details=details)


@dataclass(frozen=True, kw_only=True, eq=False)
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
    exit_points_J_m: np.ndarray
    anchors_J_m: np.ndarray
    load_points_J_m: np.ndarray
    load_forces_J_N: np.ndarray
    torque_J_Nm: np.ndarray

    @classmethod
    def from_solution(cls, paths, solution, load, pose) -> "MuscleMomentModel":
        r = paths.points_of_application_m
        u = paths.lines_of_action
        pts = np.array([pose.R_JH @ f.p_H for f in load.forces]).reshape(-1, 3)
        fs = np.array([f.force_J_N for f in load.forces]).reshape(-1, 3)
        return cls(forces_N=np.asarray(solution.forces_N, float), exit_points_J_m=r, anchors_J_m=r + 0.05 * u,
                   load_points_J_m=pts, load_forces_J_N=fs, torque_J_Nm=np.asarray(load.torque_J_Nm, float))

    def _lines(self, dR: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        r = self.exit_points_J_m @ dR.T  # relative to the head centre, which is at p
        u = self.anchors_J_m - (p + r)
        return r, u / np.linalg.norm(u, axis=1)[:, None]

    def force(self, dR: np.ndarray, p: np.ndarray | None = None) -> np.ndarray:
        """(3,) applied force on the humerus, N, humerus turned by dR and moved by p."""
        _, u = self._lines(dR, np.zeros(3) if p is None else p)
        return self.forces_N @ u + self.load_forces_J_N.sum(0)

    def moment(self, dR: np.ndarray, p: np.ndarray | None = None) -> np.ndarray:
        """(3,) applied moment about the (moved) head centre, N m."""
        r, u = self._lines(dR, np.zeros(3) if p is None else p)
        m = (self.forces_N[:, None] * np.cross(r, u)).sum(0) + self.torque_J_Nm
        if len(self.load_points_J_m):
            m = m + np.cross(self.load_points_J_m @ dR.T, self.load_forces_J_N).sum(0)
        return m


def solve_equilibrium_free(cp: ContactPlant, R_JH: np.ndarray, model: MuscleMomentModel, *,
                           max_iterations: int = 40, max_translation_m: float = 8e-3,
                           max_rotation_step_rad: float = np.radians(0.5)) -> Equilibrium:
    """Equilibrium with the humerus free to rotate about its head centre as well as translate.

    Unknowns: translation p and a rotation vector theta (humerus pose
    exp(theta) R_JH); residuals: net force and net moment about the head
    centre, the applied ones from :class:`MuscleMomentModel`, the contact
    moment from Drake's contact wrench (about the contact-surface centroid,
    moved to the head centre).  Starts from the fixed-rotation solution (and
    returns it when that does not seat).  Steps are limited to 0.25 mm and
    ``max_rotation_step_rad``; no backtracking.

    Returns
    -------
    Equilibrium
        With ``rotation_rad`` and ``residual_moment_Nm``; ``iterations``
        counts the final convergence test as an iteration when it passes.
    """
    from scipy.spatial.transform import Rotation

    t0 = time.perf_counter()
    R_JH = finite_array("R_JH", R_JH, (3, 3))
    fixed = solve_equilibrium(cp, R_JH, model.force(np.eye(3)), details=False)
    if fixed.status != SEATED:
        return fixed
    scale_F = max(float(np.linalg.norm(model.force(np.eye(3)))), 1.0)
    tol_F = max(1e-3 * scale_F, 0.01)
    tol_M = 1e-3 * scale_F * 0.02  # 0.1 % of the load times a 20 mm lever

    def residual(x: np.ndarray):
        dR = Rotation.from_rotvec(x[3:]).as_matrix()
        p = x[:3]
        cp.set_pose(dR @ R_JH, p)
        results = cp.plant.get_contact_results_output_port().Eval(cp.plant_context)
        F = np.zeros(3)
        M = np.zeros(3)
        for i in range(results.num_hydroelastic_contacts()):
            info = results.hydroelastic_contact_info(i)
            sgn = cp.force_sign(info)
            f = sgn * np.asarray(info.F_Ac_W().translational())
            tau = sgn * np.asarray(info.F_Ac_W().rotational())
            c = np.asarray(info.contact_surface().centroid())
            F += f
            M += tau + np.cross(c - p, f)
        return np.r_[F + model.force(dR, p), M + model.moment(dR, p)], F

    res = newton_broyden(
        residual, np.r_[fixed.translation_J_m, np.zeros(3)],
        converged=lambda r: np.linalg.norm(r[:3]) <= tol_F and np.linalg.norm(r[3:]) <= tol_M,
        max_iterations=max_iterations, fd_steps=np.r_[np.full(3, 5e-6), np.full(3, 1e-4)],
        step_limits=((slice(0, 3), 2.5e-4), (slice(3, 6), max_rotation_step_rad)), linear="lstsq",
        stop=lambda x, _: "dislocated" if np.linalg.norm(x[:3]) > max_translation_m else None, check_last=False)
    x, r, F = res.x, res.r, res.aux
    status = SEATED if res.converged else ("dislocated" if res.why == "dislocated" else "not_converged")
    # This solver has always counted the pass whose convergence test succeeds as an iteration.
    iterations = res.iterations + 1 if res.converged else res.iterations
    infos = []
    if status == SEATED:
        cp.set_pose(Rotation.from_rotvec(x[3:]).as_matrix() @ R_JH, x[:3])
        _, infos = cp.contact()
    return _result(cp, x[:3], F, infos, status=status, residual_N=float(np.linalg.norm(r[:3])),
                   iterations=iterations, evaluations=fixed.evaluations + res.evaluations, t0=t0,
                   rotation_rad=x[3:], residual_moment_Nm=float(np.linalg.norm(r[3:])))


__all__ = ["Equilibrium", "solve_equilibrium", "solve_equilibrium_free", "MuscleMomentModel", "SEATED", "STATUSES"]
