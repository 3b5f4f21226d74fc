"""Forces stage: ASFE and static-optimisation criteria (OSQP), with stability criteria (no pydrake).

:func:`solve_forces` is the single entry point: it takes a
:class:`ForceProblem` (built from wrapped paths and a :class:`Load`) and a
method name, and always returns a :class:`ForceSolution`.
"""

from __future__ import annotations

from ..errors import InputError
from .asfe import ASFEParameters, asfe
from .criteria import QP_METHODS, solve_qp
from .loads import Load, PointForce, arm_weight, force_at, tangential_load, thorax_load, torque
from .problem import ForceProblem
from .results import ForceSolution
from .stability import (
    DEFAULT_LIMITS, DIRECTION_NAMES, GeometricCriterion, RatioCriterion, StabilityEval, make_criterion,
)

METHODS = ("asfe",) + QP_METHODS


def solve_forces(problem: ForceProblem, method: str = "asfe", stability=None,
                 params: ASFEParameters | None = None) -> ForceSolution:
    """Muscle forces by ``method`` (``asfe`` or a QP criterion), optionally stability-constrained.

    ``stability`` may be a criterion object or one of ``"none"``, ``"geometric"``, ``"ratio"``.
    For ASFE it drives the rotator-cuff supplement loop; for the QPs it adds
    the stability cone as constraints.
    """
    crit = make_criterion(stability) if isinstance(stability, str) or stability is None else stability
    if method == "asfe":
        return asfe(problem, crit, params)
    if method in QP_METHODS:
        return solve_qp(problem, method, crit)
    raise InputError(f"method must be one of {list(METHODS)}, given {method!r}.")


__all__ = [
    "solve_forces", "METHODS", "QP_METHODS", "asfe", "ASFEParameters", "solve_qp", "ForceProblem", "ForceSolution",
    "Load", "PointForce", "arm_weight", "force_at", "tangential_load", "thorax_load", "torque",
    "RatioCriterion", "GeometricCriterion", "StabilityEval", "make_criterion", "DEFAULT_LIMITS", "DIRECTION_NAMES",
]
