"""shoulder_drake: glenohumeral joint biomechanics on Drake.

Pipeline: ``anatomy`` -> ``wrapping`` -> ``forces`` -> ``contact`` ->
``studies``.  SI units and radians throughout the Python API.
"""

from __future__ import annotations

from ._version import __version__
from .anatomy import (
    Anatomy, BoneMesh, Glenoid, MotionAxes, MuscleSegment, Pose, Registration, load_anatomy,
    read_muscle_table, rhythm_rotation, thorax_to_joint,
)
from .contact import ArticularParameters
from .errors import InputError, ModelError, RegistrationError, ShoulderDrakeError, SolverError
from .interop import anatomy_from_osim, export_opensim, export_study_vtk
from .forces import (
    METHODS, ASFEParameters, ForceProblem, ForceSolution, Load, RatioCriterion, arm_weight, force_at, solve_forces,
    thorax_load, torque,
)
from .studies import ElevationStudy, StudyRow, Sweep, elevation_study, load_results, stability_map
from .wrapping import MusclePath, MusclePaths, WrapOptions, moment_arm_identity, wrap, wrap_many

__all__ = [
    "__version__", "Anatomy", "BoneMesh", "Glenoid", "MotionAxes", "MuscleSegment", "Pose", "Registration",
    "load_anatomy", "read_muscle_table", "rhythm_rotation", "thorax_to_joint",
    "ShoulderDrakeError", "InputError", "ModelError", "RegistrationError", "SolverError",
    "MusclePath", "MusclePaths", "WrapOptions", "wrap", "wrap_many", "moment_arm_identity",
    "METHODS", "ASFEParameters", "ForceProblem", "ForceSolution", "Load", "RatioCriterion", "arm_weight", "force_at",
    "solve_forces", "thorax_load", "torque", "ArticularParameters", "elevation_study", "ElevationStudy", "StudyRow",
    "Sweep", "load_results", "stability_map", "anatomy_from_osim", "export_opensim", "export_study_vtk",
]
