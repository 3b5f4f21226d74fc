"""Studies: the integrated elevation study, clinical what-ifs, figures and the 3-D view (pydrake imported lazily).

:func:`elevation_study` (module :mod:`.elevation`) runs the pipeline through
elevation and returns an :class:`ElevationStudy` (module :mod:`.results`);
:mod:`.figures` draws thesis Figs. 36-40;
:class:`Sweep` (modules :mod:`.sweep`, ``sweep_*``) runs factorial studies on
Dask into a Parquet dataset (:func:`load_results`), and
:func:`stability_map` finds the hand-load capacity per pose and direction; :mod:`.scene` shows one pose in
Meshcat; :mod:`.bench` times the study.
"""

from .elevation import (
    DEFAULT_BODY_MASS_KG, DEFAULT_PROCESSES, DEFAULT_STABILITY_MARGIN, EXTENSION_COMPRESSIONS_N, MAX_ELEVATION_RAD,
    MAX_POSES, STABILITY_COMPRESSIONS_N, elevation_study,
)
from .results import ElevationStudy, StudyRow
from .stability_map import StabilityMap, stability_map
from .sweep import SweepRun, load_results, run_sweep
from .sweep_spec import AnatomySpec, LoadCase, Sweep, WhatIf, sphere_directions

__all__ = ["elevation_study", "ElevationStudy", "StudyRow", "DEFAULT_BODY_MASS_KG", "DEFAULT_STABILITY_MARGIN",
           "DEFAULT_PROCESSES", "STABILITY_COMPRESSIONS_N", "EXTENSION_COMPRESSIONS_N", "MAX_ELEVATION_RAD",
           "MAX_POSES", "Sweep", "SweepRun", "run_sweep", "load_results", "AnatomySpec", "LoadCase", "WhatIf",
           "sphere_directions", "stability_map", "StabilityMap"]
