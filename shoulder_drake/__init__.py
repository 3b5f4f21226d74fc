"""shoulder_drake: glenohumeral joint biomechanics on Drake.

Pipeline: ``anatomy`` -> ``wrapping`` -> ``forces`` -> ``contact`` ->
``studies``.  SI units and radians throughout the Python API.
"""

from __future__ import annotations

from .anatomy import (
    Anatomy, BoneMesh, Glenoid, MotionAxes, MuscleSegment, Pose, Registration, load_anatomy,
    read_muscle_table, rhythm_rotation, thorax_to_joint,
)
from .errors import InputError, ModelError, ShoulderDrakeError, SolverError
from .wrapping import MusclePath, MusclePaths, WrapOptions, moment_arm_identity, wrap, wrap_many

__version__ = "0.1.0"

__all__ = [
    "__version__", "Anatomy", "BoneMesh", "Glenoid", "MotionAxes", "MuscleSegment", "Pose", "Registration",
    "load_anatomy", "read_muscle_table", "rhythm_rotation", "thorax_to_joint",
    "ShoulderDrakeError", "InputError", "ModelError", "SolverError",
    "MusclePath", "MusclePaths", "WrapOptions", "wrap", "wrap_many", "moment_arm_identity",
]
