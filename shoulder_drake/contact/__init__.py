"""Contact stage: articular meshes, the hydroelastic plant, equilibrium and stability ratios.

Only this stage and ``studies`` import pydrake (lazily: importing this
package does not).  :mod:`.articular` builds the glenoid cartilage and
labrum meshes; :mod:`.plant` the MultibodyPlant; :mod:`.equilibrium` the
static equilibrium of the head; :mod:`.stability` the cadaver-protocol
stability ratios, which :func:`.stability.contact_criterion` turns into the
forces stage's directional limits.
"""

from .articular import ArticularModel, ArticularParameters, TetMesh, build_articular, foundation_modulus

__all__ = ["ArticularModel", "ArticularParameters", "TetMesh", "build_articular", "foundation_modulus"]
