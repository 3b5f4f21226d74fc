"""VTK files of a pose or a study for ParaView (and any VTK reader), written by meshio.

Everything is in frame J, in metres (SPEC §1: origin at the head centre,
X lateral, Y anterior, Z superior).  One pose gives up to four
UnstructuredGrid (``.vtu``) files:

``scapula.vtu``
    the scapula's triangles (fixed in J);
``humerus*.vtu``
    the humerus's triangles at the pose (its orientation and the head's
    equilibrium translation);
``muscles*.vtu``
    every segment's wrapped path as a polyline (VTK line cells between
    consecutive string nodes), with point data ``force_N`` (N),
    ``activation`` (F / Fmax; 0 for a disabled segment) and ``segment``
    (index into ``segments.csv``), and cell data ``segment``;
``contact*.vtu``
    the hydroelastic contact surfaces (Drake's, triangulated) with point
    data ``pressure_Pa`` (Pa) and cell data ``surface`` (0 cartilage,
    1 labrum); absent when the head does not touch.

A study gives one folder per force method with these files per pose and a
``<method>.pvd`` collection that ParaView plays as a time series; the
collection's time is the elevation in degrees (a display unit, as in
figures), and its parts are the four files above.  ``segments.csv`` maps
the ``segment`` index to the ids and their Fmax.  The ``.pvd`` file is a
three-line XML index of the ``.vtu`` files (no data of its own), written
with :mod:`xml.etree`; the data files are meshio's.
"""

from __future__ import annotations

import csv
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Sequence

import numpy as np

from .._outputs import atomic_outputs
from .._repr import summary_repr
from ..errors import InputError
from ._optional import need

if TYPE_CHECKING:
    from ..anatomy.model import Anatomy
    from ..contact.plant import PressureSurface
    from ..studies.results import ElevationStudy
    from ..wrapping import MusclePaths

#: The parts of a frame, in the order of a ``.pvd`` collection's ``part`` attribute.
PARTS = ("scapula", "humerus", "muscles", "contact")
#: Contact-surface index in ``surface`` cell data, by the glenoid part's geometry name.
SURFACE_INDEX = {"glenoid_cartilage": 0, "labrum": 1}


@dataclass(frozen=True, kw_only=True, eq=False, repr=False)
class VtkFrame:
    """What one pose's VTK files hold (frame J, SI).

    Attributes
    ----------
    ids : (K,) segment ids (the ``segment`` index order)
    points : K arrays (n_k, 3) float, m, the wrapped paths in J
    forces_N : (K,) float, N, or None (paths only: no force data written)
    fmax_N : (K,) float, N (0 for a disabled segment)
    R_JH : (3, 3) humerus orientation; p_J_m : (3,) head-centre translation, m
    surfaces : contact surfaces at the pose (may be empty)
    elevation_rad : float, rad (the ``.pvd`` time, written in degrees)
    """

    ids: tuple[str, ...]
    points: tuple[np.ndarray, ...]
    forces_N: np.ndarray | None
    fmax_N: np.ndarray
    R_JH: np.ndarray
    p_J_m: np.ndarray
    surfaces: tuple[PressureSurface, ...]
    elevation_rad: float

    __repr__ = summary_repr

    @property
    def activation(self) -> np.ndarray | None:
        """(K,) F / Fmax (0 where Fmax is 0), or None without forces."""
        if self.forces_N is None:
            return None
        return np.divide(self.forces_N, self.fmax_N, out=np.zeros(len(self.ids)), where=self.fmax_N > 0)


def pose_frame(anatomy: Anatomy, paths: MusclePaths, *, forces_N=None, fmax_N=None, translation_J_m=None,
               surfaces: Sequence[PressureSurface] = ()) -> VtkFrame:
    """A :class:`VtkFrame` from wrapped paths, optional forces (N) and the head translation (m, J).

    ``fmax_N`` defaults to the anatomy's Fmax of the paths' segments; pass a
    force problem's (``ForceProblem.fmax_N``, 0 for disabled segments) to
    get their activation right.
    """
    ids = tuple(paths.ids)
    K = len(ids)
    fmax = np.array([anatomy.muscle(i).fmax_N for i in ids]) if fmax_N is None else np.asarray(fmax_N, float)
    F = None if forces_N is None else np.asarray(forces_N, float)
    for name, v in (("forces_N", F), ("fmax_N", fmax)):
        if v is not None and (v.shape != (K,) or not np.all(np.isfinite(v))):
            raise InputError(f"{name} must be {K} finite numbers (one per segment), given shape {v.shape}.")
    p = np.zeros(3) if translation_J_m is None else np.asarray(translation_J_m, float)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        p = np.zeros(3)  # an unseated head (NaN translation) is drawn at the reference seat
    return VtkFrame(ids=ids, points=tuple(np.asarray(q.points, float) for q in paths.paths), forces_N=F,
                    fmax_N=fmax, R_JH=np.asarray(paths.pose.R_JH, float), p_J_m=p, surfaces=tuple(surfaces),
                    elevation_rad=float(paths.pose.elevation))


# -- meshes -------------------------------------------------------------------------------

def bone_mesh(vertices_J_m: np.ndarray, faces: np.ndarray):
    """A meshio triangle mesh."""
    meshio = need("meshio", "vtk")
    return meshio.Mesh(np.asarray(vertices_J_m, float), [("triangle", np.asarray(faces, np.int64))])


def humerus_vertices_J_m(anatomy: Anatomy, R_JH: np.ndarray, p_J_m: np.ndarray) -> np.ndarray:
    """(n, 3) humerus vertices in J at orientation ``R_JH`` and head translation ``p_J_m``."""
    return np.asarray(anatomy.humerus.vertices, float) @ np.asarray(R_JH, float).T + np.asarray(p_J_m, float)


def muscle_mesh(frame: VtkFrame):
    """Polylines of every segment (line cells), force and activation as point data."""
    meshio = need("meshio", "vtk")
    pts, lines, seg_pt, seg_cell = [], [], [], []
    n0 = 0
    for k, P in enumerate(frame.points):
        n = len(P)
        pts.append(P)
        lines.append(np.c_[np.arange(n0, n0 + n - 1), np.arange(n0 + 1, n0 + n)])
        seg_pt.append(np.full(n, k))
        seg_cell.append(np.full(n - 1, k))
        n0 += n
    seg = np.concatenate(seg_pt)
    point_data = {"segment": seg.astype(np.int32)}
    if frame.forces_N is not None:
        point_data["force_N"] = frame.forces_N[seg]
        point_data["activation"] = frame.activation[seg]
    return meshio.Mesh(np.vstack(pts), [("line", np.vstack(lines).astype(np.int64))], point_data=point_data,
                       cell_data={"segment": [np.concatenate(seg_cell).astype(np.int32)]})


def contact_mesh(surfaces: Sequence[PressureSurface]):
    """The contact surfaces as one triangle mesh with ``pressure_Pa`` (None when there are none)."""
    meshio = need("meshio", "vtk")
    if not surfaces:
        return None
    V, T, P, S = [], [], [], []
    n0 = 0
    for s in surfaces:
        V.append(np.asarray(s.vertices_J_m, float))
        T.append(np.asarray(s.triangles, np.int64) + n0)
        P.append(np.asarray(s.pressure_Pa, float))
        S.append(np.full(len(s.triangles), SURFACE_INDEX.get(s.name.split("::")[-1], -1), np.int32))
        n0 += len(s.vertices_J_m)
    return meshio.Mesh(np.vstack(V), [("triangle", np.vstack(T))], point_data={"pressure_Pa": np.concatenate(P)},
                       cell_data={"surface": [np.concatenate(S)]})


# -- files --------------------------------------------------------------------------------

def write_frame(frame: VtkFrame, anatomy: Anatomy, folder: str | os.PathLike, suffix: str = "",
                scapula: bool = True) -> dict[str, Path]:
    """Write one pose's parts into an existing ``folder``; returns {part: path}.

    File names are ``<part><suffix>.vtu`` (``scapula.vtu`` without suffix);
    ``contact`` is missing when there is no contact surface.
    """
    folder = Path(folder)
    out: dict[str, Path] = {}
    if scapula:
        out["scapula"] = folder / "scapula.vtu"
        bone_mesh(anatomy.scapula.vertices, anatomy.scapula.faces).write(out["scapula"])
    out["humerus"] = folder / f"humerus{suffix}.vtu"
    bone_mesh(humerus_vertices_J_m(anatomy, frame.R_JH, frame.p_J_m), anatomy.humerus.faces).write(out["humerus"])
    out["muscles"] = folder / f"muscles{suffix}.vtu"
    muscle_mesh(frame).write(out["muscles"])
    cm = contact_mesh(frame.surfaces)
    if cm is not None:
        out["contact"] = folder / f"contact{suffix}.vtu"
        cm.write(out["contact"])
    _write_segments(folder / "segments.csv", frame)
    out["segments"] = folder / "segments.csv"
    return out


def _write_segments(path: Path, frame: VtkFrame) -> None:
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(["segment", "id", "fmax_N"])
        for k, (i, f) in enumerate(zip(frame.ids, frame.fmax_N)):
            w.writerow([k, i, f"{f:.6g}"])


def write_pvd(path: str | os.PathLike, entries: Sequence[tuple[float, int, str]]) -> Path:
    """A ParaView collection: ``entries`` of (time, part, file relative to ``path``'s folder)."""
    root = ET.Element("VTKFile", type="Collection", version="0.1", byte_order="LittleEndian")
    coll = ET.SubElement(root, "Collection")
    for t, part, file in entries:
        ET.SubElement(coll, "DataSet", timestep=f"{float(t):.9g}", group="", part=str(int(part)), file=str(file))
    ET.indent(root)
    path = Path(path)
    ET.ElementTree(root).write(path, encoding="utf-8", xml_declaration=True)
    return path


def write_frame_folder(frame: VtkFrame, anatomy: Anatomy, out: str | os.PathLike) -> list[Path]:
    """One pose's files into ``out`` (atomically: they appear together); returns their paths."""
    with atomic_outputs(out) as tmp:
        names = [p.name for p in write_frame(frame, anatomy, tmp).values()]
    return [Path(out) / n for n in names]


def study_frames(study: ElevationStudy, anatomy: Anatomy, method: str) -> list[VtkFrame]:
    """One :class:`VtkFrame` per pose of ``method``: forces, equilibrium translation, contact surfaces."""
    rows = [k for k, r in enumerate(study.rows) if r.method == method]
    if not rows:
        raise InputError(f"method {method!r} is not in the study; it has {sorted({r.method for r in study.rows})}.")
    cp = study.contact_plant
    frames = []
    for p_idx, k in enumerate(rows):
        paths, sol, eq = study.paths[p_idx], study.solutions[k], study.equilibria[k]
        seated = eq.seated
        p = np.asarray(eq.translation_J_m, float) if seated else np.zeros(3)
        surfaces: tuple = ()
        if cp is not None and seated:
            cp.set_pose(paths.pose.R_JH, p)
            surfaces = tuple(cp.pressure_surfaces())
        frames.append(pose_frame(anatomy, paths, forces_N=sol.forces_N, fmax_N=_fmax(study, sol),
                                 translation_J_m=p, surfaces=surfaces))
    return frames


def _fmax(study: ElevationStudy, sol) -> np.ndarray:
    """Fmax per segment with the study's disabled segments at 0."""
    off = set(study.parameters.get("disable", ()) or ())
    return np.array([0.0 if i in off else f for i, f in zip(study.ids, study.fmax_N)])


def export_study_vtk(study: ElevationStudy, anatomy: Anatomy, out: str | os.PathLike,
                     methods: Sequence[str] | None = None) -> list[Path]:
    """Every pose of a study as VTK files and one ``<method>.pvd`` time series per method (module docstring).

    Layout of ``out``: ``scapula.vtu``, ``<method>.pvd``, ``<method>/humerus_<k>.vtu``,
    ``<method>/muscles_<k>.vtu``, ``<method>/contact_<k>.vtu`` (k = pose index, 3 digits),
    ``<method>/segments.csv``.  Written atomically.  Returns the ``.pvd`` paths.
    """
    if methods is None:
        methods = list(dict.fromkeys(r.method for r in study.rows))
    written = []
    with atomic_outputs(out) as tmp:
        bone_mesh(anatomy.scapula.vertices, anatomy.scapula.faces).write(tmp / "scapula.vtu")
        for m in methods:
            sub = tmp / m
            sub.mkdir()
            entries = []
            for k, fr in enumerate(study_frames(study, anatomy, m)):
                files = write_frame(fr, anatomy, sub, f"_{k:03d}", scapula=False)
                t = float(np.degrees(fr.elevation_rad))
                entries.append((t, 0, "scapula.vtu"))
                for part in PARTS[1:]:
                    if part in files:
                        entries.append((t, PARTS.index(part), f"{m}/{files[part].name}"))
            write_pvd(tmp / f"{m}.pvd", entries)
            written.append(f"{m}.pvd")
    return [Path(out) / n for n in written]


__all__ = ["VtkFrame", "pose_frame", "bone_mesh", "muscle_mesh", "contact_mesh", "humerus_vertices_J_m",
           "write_frame", "write_frame_folder", "write_pvd", "study_frames", "export_study_vtk", "PARTS"]
