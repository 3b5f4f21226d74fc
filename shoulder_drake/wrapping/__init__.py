"""Wrapping stage: shortest muscle paths over the bone meshes (no pydrake).

Each segment is a discretised string pulled taut around signed distance
fields of the humerus and the scapula (without acromion and coracoid).

Modules
-------
types
    :class:`WrapOptions` (discretisation, route control) and the results
    :class:`MusclePath` / :class:`MusclePaths` (with ``to_dict()``).
sweep
    :func:`wrap` (one pose), :func:`wrap_many` (sweeps, blocks shared out to
    a process pool) and the route/contact-change flags.
wrapper
    :class:`Wrapper`, the prepared model of one anatomy (fields, node
    counts, cached rest routes, continuation, exit point and line of
    action, warnings) and :func:`get_wrapper`.
solver
    The batched string solver (:func:`~.solver.solve_strings`,
    :class:`SolverSettings`, :class:`Solved`) and :func:`string_path` for
    fixed obstacles.
distance
    :class:`DistanceField` and :func:`build_field` (cached in the package cache).
validation
    :func:`moment_arm_identity` (moment arm against -dL/dtheta).
reference_checks, bench
    Published roles (T4 table) and the ``bench wrapping`` timings.

Other stages import from this package level only.
"""

from .bands import (
    BandCheck, BandRecord, BicepsCheck, ModelCurve, T8Row, fmax_weighted_mean, moment_arm_bands, read_t8,
)
from .distance import DistanceField, build_field
from .compiled import string_path
from .solver import SolverSettings, Solved
from .sweep import wrap, wrap_many
from .types import MusclePath, MusclePaths, WrapOptions
from .validation import IdentityCheck, moment_arm_identity
from .wrapper import Wrapper, get_wrapper

__all__ = [
    "DistanceField", "build_field", "MusclePath", "MusclePaths", "WrapOptions", "Wrapper",
    "get_wrapper", "string_path", "wrap", "wrap_many", "SolverSettings", "Solved", "IdentityCheck",
    "moment_arm_identity",
    "BandCheck", "BandRecord", "BicepsCheck", "ModelCurve", "T8Row", "fmax_weighted_mean", "moment_arm_bands",
    "read_t8",
]
