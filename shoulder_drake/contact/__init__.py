"""Contact stage (work in progress, issue 5): articular meshes and the hydroelastic plant.

Only this stage and ``studies`` import pydrake.  Done so far: the articular
geometry builder (:mod:`.articular`) and the plant with rigid-head /
compliant-glenoid hydroelastic contact (:mod:`.plant`).  Not yet: static
equilibrium, stability ratios and their calibration, what-ifs, CLI.
"""

from .articular import ArticularModel, ArticularParameters, TetMesh, build_articular, foundation_modulus

__all__ = ["ArticularModel", "ArticularParameters", "TetMesh", "build_articular", "foundation_modulus"]
