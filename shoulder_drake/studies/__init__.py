"""Studies: the integrated elevation study and clinical what-ifs (imports pydrake lazily)."""

from .elevation import DEFAULT_BODY_MASS_KG, ElevationStudy, StudyRow, elevation

__all__ = ["elevation", "ElevationStudy", "StudyRow", "DEFAULT_BODY_MASS_KG"]
