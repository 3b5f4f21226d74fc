"""Contact stage: articular meshes, the hydroelastic plant, equilibrium and stability ratios.

Only this stage and ``studies`` import pydrake (lazily: importing this
package does not).  :mod:`.articular` builds the glenoid cartilage and
labrum meshes; :mod:`.plant` the MultibodyPlant; :mod:`.equilibrium` the
static equilibrium of the head; :mod:`.stability` the cadaver-protocol
stability ratios, which :func:`.stability.contact_criterion` turns into the
forces stage's directional limits.  The three solves share one
Newton--Broyden iteration (:mod:`._newton`).
"""

from ..anatomy.articular import ArticularModel, ArticularParameters, TetMesh, build_articular, foundation_modulus
from .equilibrium import STATUSES, Equilibrium, MuscleMomentModel, solve_equilibrium, solve_equilibrium_free
from .plant import ContactPlant, PressureSurface, build_plant
from .stability import (
    ANGLES_DEG, DEFAULT_COMPRESSION_N, StabilityRatios, contact_criterion, displacement_ratio, force_ratio,
    stability_ratios, stability_table,
)

__all__ = ["ArticularModel", "ArticularParameters", "TetMesh", "build_articular", "foundation_modulus",
           "ContactPlant", "PressureSurface", "build_plant",
           "Equilibrium", "MuscleMomentModel", "STATUSES", "solve_equilibrium", "solve_equilibrium_free",
           "StabilityRatios", "stability_ratios", "stability_table", "displacement_ratio", "force_ratio",
           "contact_criterion", "ANGLES_DEG", "DEFAULT_COMPRESSION_N"]
