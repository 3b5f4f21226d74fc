"""Interoperability with the field's tools: VTK files for ParaView (:mod:`.vtk`, extra ``[vtk]``)
and OpenSim models and ``.sto`` tables (:mod:`.opensim`, extra ``[opensim]``).

Both optional libraries (meshio, opensim) are imported only when a function
that needs them is called; a missing one raises
:class:`~shoulder_drake.errors.ModelError` naming the extra to install.
"""

from __future__ import annotations

from .opensim import anatomy_from_osim, export_opensim, read_sto
from .vtk import VtkFrame, export_study_vtk, pose_frame, write_frame, write_pvd

__all__ = ["anatomy_from_osim", "export_opensim", "read_sto", "VtkFrame", "pose_frame", "write_frame", "write_pvd",
           "export_study_vtk"]
