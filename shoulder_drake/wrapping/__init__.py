"""Wrapping stage: shortest muscle paths over the bone meshes (no pydrake).

Each segment is a discretised string pulled taut around signed distance
fields of the humerus and the scapula (without acromion and coracoid); see
:mod:`.paths` for route control and the moment-arm definition, :mod:`.solver`
for the numerical method and :mod:`.distance` for the fields.
"""

from .distance import DistanceField, build_field, cache_dir
from .paths import MusclePath, MusclePaths, WrapOptions, Wrapper, get_wrapper, string_path, wrap, wrap_many
from .solver import SolverSettings
from .validation import IdentityCheck, moment_arm_identity

__all__ = [
    "DistanceField", "build_field", "cache_dir", "MusclePath", "MusclePaths", "WrapOptions", "Wrapper",
    "get_wrapper", "string_path", "wrap", "wrap_many", "SolverSettings", "IdentityCheck", "moment_arm_identity",
]
