"""Forces stage: ASFE and static-optimisation criteria (OSQP), with stability criteria (no pydrake).

:func:`solve_forces` is the single entry point: it takes a
:class:`ForceProblem` (built from wrapped paths and a :class:`Load`) and a
method name, and always returns a :class:`ForceSolution`.
"""

from __future__ import annotations

from ..errors import InputError
from .asfe import ASFEParameters, solve_asfe
from .criteria import NLP_METHODS, QP_METHODS, solve_qp
from .given import given_solution, parse_forces, read_forces_json
from .loads import Load, PointForce, arm_weight, force_at, tangential_load, thorax_load, torque
from .problem import ForceProblem
from .results import ForceSolution
from .stability import (
    DEFAULT_LIMITS, DIRECTION_NAMES, GeometricCriterion, LoadDependentRatioCriterion, RatioCriterion, StabilityEval,
    make_criterion,
)

METHODS = ("asfe",) + QP_METHODS + NLP_METHODS
#: The default force method (the thesis's algorithm).
DEFAULT_METHOD = "asfe"
#: The default stability criterion of a single force problem (none enforced).
DEFAULT_STABILITY = "none"


def solve_forces(problem: ForceProblem, method: str = DEFAULT_METHOD, stability=DEFAULT_STABILITY,
                 params: ASFEParameters | None = None) -> ForceSolution:
    """Muscle forces by ``method`` (``asfe`` or a QP criterion), optionally stability-constrained.

    ``stability`` may be a criterion object or one of ``"none"``, ``"geometric"``, ``"ratio"``.
    For ASFE it drives the rotator-cuff supplement loop; for the QPs it adds
    the stability cone as constraints.
    """
    if not isinstance(problem, ForceProblem):
        raise InputError(f"problem must be a ForceProblem, given {type(problem).__name__}.")
    if isinstance(stability, str) or stability is None:
        crit = make_criterion(stability)
    elif isinstance(stability, (RatioCriterion, GeometricCriterion, LoadDependentRatioCriterion)):
        crit = stability
    else:
        raise InputError(f"stability must be 'none', 'geometric', 'ratio' or a stability criterion, given "
                         f"{stability!r}.")
    if method == "asfe":
        return solve_asfe(problem, crit, params)
    if method in QP_METHODS or method in NLP_METHODS:
        return solve_qp(problem, method, crit)
    raise InputError(f"method must be one of {list(METHODS)}, given {method!r}.")


__all__ = [
    "solve_forces", "METHODS", "DEFAULT_METHOD", "DEFAULT_STABILITY", "QP_METHODS", "NLP_METHODS", "solve_asfe", "ASFEParameters", "given_solution", "parse_forces",
    "read_forces_json", "LoadDependentRatioCriterion", "solve_qp", "ForceProblem", "ForceSolution",
    "Load", "PointForce", "arm_weight", "force_at", "tangential_load", "thorax_load", "torque",
    "RatioCriterion", "GeometricCriterion", "StabilityEval", "make_criterion", "DEFAULT_LIMITS", "DIRECTION_NAMES",
]
