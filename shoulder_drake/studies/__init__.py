"""Studies: the integrated elevation study, clinical what-ifs, figures and the 3-D view (pydrake imported lazily).

:func:`elevation` runs the pipeline through elevation; :mod:`.figures`
draws thesis Figs. 36-40; :mod:`.scene` shows one pose in Meshcat;
:mod:`.bench` times the study.
"""

from .elevation import (
    DEFAULT_BODY_MASS_KG, DEFAULT_STABILITY_MARGIN, EXTENSION_COMPRESSIONS_N, STABILITY_COMPRESSIONS_N, ElevationStudy,
    StudyRow, elevation,
)

__all__ = ["elevation", "ElevationStudy", "StudyRow", "DEFAULT_BODY_MASS_KG", "DEFAULT_STABILITY_MARGIN",
           "STABILITY_COMPRESSIONS_N", "EXTENSION_COMPRESSIONS_N"]
