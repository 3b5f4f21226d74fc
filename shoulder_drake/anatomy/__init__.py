"""Anatomy stage: frames and poses, bones, muscle table, registration, glenoid."""

from .bones import REGION_NAMES, BoneMesh, load_mesh
from .frames import MotionAxes, Pose, rhythm_rotation, thorax_to_joint
from .glenoid import DIRECTION_NAMES, Glenoid
from .model import Anatomy, load_anatomy
from .muscles import SPECIFIC_TENSION_PA, MuscleSegment, read_muscle_table
from .registration import PointResidual, Registration, SphereFit, fit_sphere

__all__ = [
    "Anatomy", "load_anatomy", "BoneMesh", "load_mesh", "REGION_NAMES", "Pose", "MotionAxes",
    "rhythm_rotation", "thorax_to_joint", "Glenoid", "DIRECTION_NAMES", "MuscleSegment", "read_muscle_table",
    "SPECIFIC_TENSION_PA", "Registration", "PointResidual", "SphereFit", "fit_sphere",
]
