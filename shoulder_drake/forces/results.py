"""One result type for every force method: :class:`ForceSolution`."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .._json import jsonable
from .._repr import summary_repr
from ..errors import InputError
from .problem import ForceProblem
from .stability import StabilityEval, glenoid_components

#: The status of a force solution, the same for every method (issue 16):
#:
#: ``solved``
#:     the load is balanced (moments to 0.1 %);
#: ``infeasible``
#:     no forces within 0..Fmax (and the enforced stability cone) balance it
#:     (an LP or OSQP certificate);
#: ``not_converged``
#:     the method failed on a load some forces could balance;
#: ``given``
#:     the forces were given by the user (``forces.given``), not solved.
#:
#: The method's own word (ASFE ``converged``, QP ``optimal``) is kept in
#: ``details["method_status"]``, the solver's (OSQP's) in ``details["solver_status"]``.
SOLVED, INFEASIBLE, NOT_CONVERGED, GIVEN = "solved", "infeasible", "not_converged", "given"
STATUSES = (SOLVED, INFEASIBLE, NOT_CONVERGED, GIVEN)
#: Statuses that mean the load is balanced.
BALANCED = (SOLVED,)
#: The methods' own words for "balanced", mapped onto ``solved`` by :func:`make_solution`.
_METHOD_SOLVED = ("converged", "optimal")


@dataclass(frozen=True, kw_only=True, eq=False, repr=False)
class ForceSolution:
    """Muscle forces and the joint reaction for one problem and method.

    Attributes
    ----------
    method : str
    status : str
        One of :data:`STATUSES`, whatever the method: ``solved`` (balanced),
        ``infeasible``, ``not_converged``, ``given``.  The method's own word
        is ``details["method_status"]``.
    ids : tuple of str
    forces_N : (K,) float, N
    joint_reaction_J_N : (3,) float, N, force of the humerus on the glenoid in J
    compression_N, superior_shear_N, anterior_shear_N : float, N, in the glenoid frame
    joint_reaction_N : float, N, magnitude
    stability_ratio : float, |shear| / compression
    stability_direction_rad : float, shear direction (0 superior, pi/2 anterior)
    stability_limit : float, the criterion's limit in that direction (nan if none / geometric)
    stable : bool or None (None when no glenoid is known)
    stability_criterion : str
        The criterion the result was judged by: the one the method enforced,
        or the default directional ratio limits when none was enforced.
    stability_enforced : bool
    rotator_cuff_supplement_fraction : float, ASFE ground-level cuff force / Fmax
    residual_moment_Nm : (3,) float, remaining imbalance on the motion axes
    external_moment_Nm : (3,) float
    wall_time_s : float
    details : dict-like extras of the method (``method_status``; threshold, loops, stop reason; solver info
        such as ``solver`` and ``solver_status``)
    """

    method: str
    status: str
    ids: tuple[str, ...]
    forces_N: np.ndarray
    joint_reaction_J_N: np.ndarray
    compression_N: float
    superior_shear_N: float
    anterior_shear_N: float
    joint_reaction_N: float
    stability_ratio: float
    stability_direction_rad: float
    stability_limit: float
    stable: bool | None
    stability_criterion: str
    stability_enforced: bool
    rotator_cuff_supplement_fraction: float
    residual_moment_Nm: np.ndarray
    external_moment_Nm: np.ndarray
    wall_time_s: float
    details: tuple[tuple[str, object], ...] = field(default=())

    __repr__ = summary_repr

    @property
    def balanced(self) -> bool:
        return self.status in BALANCED

    def force(self, muscle_id: str) -> float:
        try:
            return float(self.forces_N[self.ids.index(muscle_id)])
        except ValueError:
            raise InputError(f"unknown muscle id {muscle_id!r}; known ids are {list(self.ids)}.") from None

    def detail(self, key: str, default=None):
        return dict(self.details).get(key, default)

    @property
    def active_count(self) -> int:
        """Segments carrying more than 1 N."""
        return int((self.forces_N > 1.0).sum())

    def relative_residual(self) -> float:
        """|residual| / |external moment| (inf when the external moment is zero and the residual is not)."""
        ext = float(np.linalg.norm(self.external_moment_Nm))
        res = float(np.linalg.norm(self.residual_moment_Nm))
        return res / ext if ext > 0 else (0.0 if res == 0 else float("inf"))


    def to_dict(self) -> dict:
        """JSON-ready summary (the ``forces --json`` schema); non-finite numbers become None."""
        return jsonable({
            "method": self.method, "status": self.status,
            "forces_N": dict(zip(self.ids, self.forces_N.tolist())),
            "joint_reaction_N": {"J": self.joint_reaction_J_N, "compression": self.compression_N,
                                 "superior_shear": self.superior_shear_N, "anterior_shear": self.anterior_shear_N},
            "joint_reaction_magnitude_N": self.joint_reaction_N,
            "stability_ratio": self.stability_ratio,
            "stability_direction_deg": float(np.degrees(self.stability_direction_rad)),
            "stability_limit": self.stability_limit, "stable": self.stable,
            "stability_criterion": self.stability_criterion, "stability_enforced": self.stability_enforced,
            "rotator_cuff_supplement_fraction": self.rotator_cuff_supplement_fraction,
            "residual_moment_Nm": self.residual_moment_Nm, "external_moment_Nm": self.external_moment_Nm,
            "details": {k: (v if isinstance(v, (int, float, str, type(None))) else str(v)) for k, v in self.details},
            "wall_time_s": self.wall_time_s,
        })


def make_solution(problem: ForceProblem, method: str, status: str, forces: np.ndarray, criterion,
                  wall_time_s: float, supplement: float = 0.0, **details) -> ForceSolution:
    """Assemble a :class:`ForceSolution` (joint reaction, glenoid components, stability).

    ``status`` may be the method's own word (``converged``, ``optimal``):
    it becomes ``solved`` and is kept as ``details["method_status"]``.
    """
    details.setdefault("method_status", status)
    status = SOLVED if status in _METHOD_SOLVED else status
    if status not in STATUSES:
        raise ValueError(f"status must be one of {STATUSES} (or {_METHOD_SOLVED}), given {status!r}.")
    # Solvers meet their bounds to ~1e-9: tiny negative forces are rounding, clipped here.
    # (Given forces are checked for sign before they get here: forces.given.)
    F = np.clip(np.asarray(forces, float), 0.0, None)
    R = problem.joint_reaction_J_N(F)
    from .stability import RatioCriterion

    judge = criterion if criterion is not None else RatioCriterion()
    if problem.glenoid is not None:
        c, s, a = glenoid_components(problem.glenoid, R)
        ev: StabilityEval = judge.evaluate(problem.glenoid, R)
        shear = float(np.hypot(s, a))
        ratio = shear / c if c > 0 else float("inf")
        direction = float(np.arctan2(a, s) % (2 * np.pi))
        limit = ev.limit
        # Forces that do not balance the load are no solution, so they cannot be "stable".
        stable = bool(ev.stable) and status not in (INFEASIBLE, NOT_CONVERGED)
    else:
        c = s = a = ratio = direction = limit = float("nan")
        stable = None
    return ForceSolution(
        method=method, status=status, ids=problem.ids, forces_N=F, joint_reaction_J_N=R, compression_N=c,
        superior_shear_N=s, anterior_shear_N=a, joint_reaction_N=float(np.linalg.norm(R)), stability_ratio=ratio,
        stability_direction_rad=direction, stability_limit=limit, stable=stable,
        stability_criterion=judge.name, stability_enforced=criterion is not None,
        rotator_cuff_supplement_fraction=float(supplement),
        residual_moment_Nm=problem.residual(F), external_moment_Nm=problem.external_moment_Nm.copy(),
        wall_time_s=float(wall_time_s), details=tuple(details.items()))


__all__ = ["ForceSolution", "make_solution", "BALANCED", "STATUSES", "SOLVED", "INFEASIBLE", "NOT_CONVERGED",
           "GIVEN"]
