"""OpenSim interop (extra ``[opensim]``): an :class:`~shoulder_drake.Anatomy` from a ``.osim`` model,
and lengths, moment arms and forces over a sweep or a study as OpenSim ``.sto`` tables.

:func:`anatomy_from_osim` reads, with the ``opensim`` package itself:

* the bone meshes attached to the humerus and scapula bodies (VTP, STL or
  OBJ, read by Simbody's ``PolygonalMesh``; the geometry's own frame and
  ``scale_factors`` applied), searched in the model's folder, its
  ``Geometry/`` subfolder and ``geometry_dirs``;
* the path points of the mapped muscles (any ``PathActuator``, so every
  ``Muscle``): the first point is the origin, the last the insertion, as in
  OpenSim; each is expressed in the humerus body frame at the model's
  default pose (``coordinates`` sets other values first);
* the glenohumeral centre: the origin of the humerus's joint frame (its
  parent joint's child frame), in the humerus frame.

It then writes a muscle table in our schema (coordinates in J, normalised
by the humerus length, exactly as ``load_anatomy`` defines them; the other
columns from our packaged table for a known segment id, else from the
model: PCSA = max isometric force / 0.8 MPa, the initial direction along
the path's last leg) and the two meshes into the cache, and calls
:func:`~shoulder_drake.anatomy.model.load_anatomy` on them: the same head
fit, registration, quality gate (``RegistrationError``) and snapping as
any subject model.  The mapping back is exact: with ``reg =
anatomy.registration`` and ``R = R_J_mesh``,
``R.T @ (m.p_H_insertion_table / reg.scale) + reg.p_mesh_head_center`` is
the insertion in the humerus body frame and
``R.T @ (m.p_J_origin_table / reg.scale) + reg.p_scapula_mesh_joint_center``
the origin (``tests/test_opensim.py``, 1e-9 m).

:func:`export_opensim` writes ``lengths.sto`` (m), ``moment_arms_<axis>.sto``
(m, on the motion axes elevation, plane, axial; r = -dL/dθ) and, from a
study, ``forces_<method>.sto`` (N) and ``activations_<method>.sto``
(F / Fmax): one row per pose, the time column a pose index (s, a static
sweep has no time), the pose angles as columns ``plane_of_elevation``,
``elevation``, ``axial_rotation`` in radians (``inDegrees=no`` in the
header, as OpenSim's tools read it), then one column per segment.
"""

from __future__ import annotations

import csv
import os
from pathlib import Path
from typing import TYPE_CHECKING, Mapping, Sequence

import numpy as np

from .. import _cache
from .._log import get_logger
from .._outputs import atomic_outputs
from .._version import __version__
from ..errors import InputError
from ._optional import need

if TYPE_CHECKING:
    from ..anatomy.model import Anatomy
    from ..studies.results import ElevationStudy
    from ..wrapping import MusclePaths

log = get_logger("interop.opensim")

#: Pose-angle columns of every exported table, rad.
POSE_COLUMNS = ("plane_of_elevation", "elevation", "axial_rotation")
#: Moment-arm axes (``MusclePath.moment_arms_m`` order) and their file names.
AXES = ("elevation", "plane", "axial")
#: N per m^2: Fmax = this x PCSA (the table's 0.8 N/mm^2), used to read a PCSA from max isometric force.
_SPECIFIC_TENSION_PA = 0.8e6


# -- reading a model ----------------------------------------------------------------------

def _vec(v) -> np.ndarray:
    return np.array([v.get(0), v.get(1), v.get(2)], float)


def _body_to_humerus(osim, state, body, humerus):
    """(R (3, 3), p (3,)): x_H = R @ x_B + p at the current state."""
    p0 = _vec(body.findStationLocationInAnotherFrame(state, osim.Vec3(0, 0, 0), humerus))
    R = np.column_stack([_vec(body.expressVectorInAnotherFrame(state, osim.Vec3(*e), humerus))
                         for e in np.eye(3)])
    return R, p0


def _find_file(name: str, dirs: Sequence[Path]) -> Path:
    p = Path(name)
    if p.is_absolute() and p.is_file():
        return p
    for d in dirs:
        if (d / name).is_file():
            return d / name
    raise InputError(f"geometry file {name!r} not found in {[str(d) for d in dirs]} (pass geometry_dirs=).")


def _read_polygonal(osim, path: Path) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (n, 3), triangles (t, 3)) of a VTP/STL/OBJ file, by Simbody's reader (polygons fanned)."""
    pm = osim.PolygonalMesh()
    try:
        pm.loadFile(str(path))
    except Exception as exc:  # SimTK raises a generic RuntimeError
        raise InputError(f"geometry file {str(path)!r} is not a readable mesh: {exc}") from None
    V = np.array([_vec(pm.getVertexPosition(i)) for i in range(pm.getNumVertices())])
    tris = []
    for f in range(pm.getNumFaces()):
        idx = [pm.getFaceVertex(f, k) for k in range(pm.getNumVerticesForFace(f))]
        tris += [(idx[0], idx[k], idx[k + 1]) for k in range(1, len(idx) - 1)]
    if len(V) < 4 or not tris:
        raise InputError(f"geometry file {str(path)!r} holds no surface ({len(V)} vertices, {len(tris)} triangles).")
    return V, np.array(tris, np.int64)


def _body_meshes(osim, model, state, body_name: str, humerus, dirs: Sequence[Path]):
    """Every Mesh attached to ``body_name`` (or to frames on it), merged, in the humerus frame."""
    Vs, Ts, files, n0 = [], [], [], 0
    meshes = [osim.Mesh.safeDownCast(c) for c in model.getComponentsList() if c.getConcreteClassName() == "Mesh"]
    for g in meshes:
        frame = g.getFrame()
        if frame.findBaseFrame().getName() != body_name:
            continue
        path = _find_file(g.getGeometryFilename(), dirs)
        V, T = _read_polygonal(osim, path)
        V = V * _vec(g.get_scale_factors())
        R, p = _body_to_humerus(osim, state, osim.PhysicalFrame.safeDownCast(frame) or frame, humerus)
        Vs.append(V @ R.T + p)
        Ts.append(T + n0)
        n0 += len(V)
        files.append(str(path))
    if not Vs:
        raise InputError(f"body {body_name!r} has no mesh geometry; anatomy_from_osim needs its bone surface.")
    return np.vstack(Vs), np.vstack(Ts), files


def _joint_center_H(model, humerus_name: str) -> np.ndarray:
    """Origin of the humerus's parent-joint child frame, in the humerus frame (the GH rotation centre)."""
    osim = need("opensim", "opensim")
    js = model.getJointSet()
    for i in range(js.getSize()):
        j = js.get(i)
        child = j.getChildFrame()
        if child.findBaseFrame().getName() == humerus_name:
            X = osim.PhysicalFrame.safeDownCast(child).findTransformInBaseFrame()
            return _vec(X.p())
    raise InputError(f"no joint has the body {humerus_name!r} as its child; name the humerus body (humerus_body=).")


def _path_points(osim, model, state, name: str, humerus, body_labels: Mapping[str, str]):
    """[(our body label, point in H (3,))] along a PathActuator's path, origin first."""
    fs = model.getForceSet()
    if not fs.contains(name):
        known = [fs.get(i).getName() for i in range(fs.getSize())
                 if osim.PathActuator.safeDownCast(fs.get(i)) is not None]
        raise InputError(f"mapping names {name!r}, which is not a path actuator of the model; it has {known}.")
    act = osim.PathActuator.safeDownCast(fs.get(name))
    if act is None:
        raise InputError(f"mapping names {name!r}, a {fs.get(name).getConcreteClassName()}, not a path actuator.")
    gp = osim.GeometryPath.safeDownCast(act.getPath())
    if gp is None:
        raise InputError(f"{name!r} has a {act.getPath().getConcreteClassName()}, not a GeometryPath of points.")
    pps = gp.getPathPointSet()
    out = []
    for k in range(pps.getSize()):
        pp = pps.get(k)
        body = pp.getParentFrame().findBaseFrame()
        label = body_labels.get(body.getName())
        p = _vec(osim.PhysicalFrame.safeDownCast(body).findStationLocationInAnotherFrame(
            state, pp.getParentFrame().findStationLocationInAnotherFrame(state, pp.getLocation(state), body), humerus))
        out.append((label, p, body.getName()))
    if len(out) < 2:
        raise InputError(f"{name!r} has {len(out)} path point(s); an origin and an insertion are needed.")
    force = act.get_optimal_force() if not hasattr(act, "get_max_isometric_force") else act.get_max_isometric_force()
    return out, float(force)


def anatomy_from_osim(path: str | os.PathLike, mapping: Mapping[str, str], *,
                      geometry_dirs: Sequence[str | os.PathLike] = (), humerus_body: str = "humerus",
                      scapula_body: str = "scapula", bodies: Mapping[str, str] | None = None,
                      coordinates: Mapping[str, float] | None = None, R_J_mesh: np.ndarray | None = None,
                      name: str | None = None, allow_poor_registration: bool = False) -> Anatomy:
    """An :class:`~shoulder_drake.Anatomy` in J from an OpenSim model (module docstring).

    Parameters
    ----------
    path : the ``.osim`` file
    mapping : OpenSim muscle (path actuator) name -> our segment id, e.g.
        ``{"SUPSP": "SSP1", "DELT2": "DEL3"}``; one row of the table per entry, in this order.
        A known id (``shoulder_drake/data/muscle_segments.csv``) takes that row's name,
        muscle, group, PCSA and initial direction; another id takes them from the model.
    geometry_dirs : extra folders searched for mesh files (after the model's folder and its
        ``Geometry/``)
    humerus_body, scapula_body : the model's body names
    bodies : model body name -> our body (``humerus``, ``forearm``, ``scapula``, ``clavicle``,
        ``thorax``) for path points on other bodies; default: the two bones, plus ``radius``
        and ``ulna`` as ``forearm`` and ``clavicle``/``thorax`` by name
    coordinates : coordinate name -> value (rad or m) set before reading (default: the model's
        defaults; the arm should hang at the side, the rest pose of frame J)
    R_J_mesh : (3, 3) rotation from the humerus body frame's axes to J (default OpenSim's
        X anterior, Y superior, Z lateral; a right arm)
    name : label of the anatomy (default the model's file stem)
    allow_poor_registration : as :func:`~shoulder_drake.load_anatomy`

    Raises
    ------
    InputError
        Missing files, unknown muscles or bodies, points on unmapped bodies.
    RegistrationError
        The attachments do not fit the bones (the quality gate of every subject model).
    ModelError
        The ``opensim`` package is missing (``pip install 'shoulder_drake[opensim]'``).
    """
    osim = need("opensim", "opensim")
    from ..anatomy.model import load_anatomy
    from ..anatomy.muscles import BODIES, default_muscle_table_path, read_muscle_table
    from ..anatomy.registration import R_J_OPENSIM, fit_humeral_head

    p = Path(path)
    if not p.is_file():
        raise InputError(f"path: OpenSim model file does not exist: {str(p)!r}.")
    if not mapping:
        raise InputError("mapping must name at least one OpenSim muscle -> segment id, given an empty mapping.")
    ids = list(mapping.values())
    if len(set(ids)) != len(ids):
        raise InputError(f"mapping must give each segment id once, given {dict(mapping)!r}.")
    R = R_J_OPENSIM if R_J_mesh is None else np.asarray(R_J_mesh, float)
    labels = {humerus_body: "humerus", scapula_body: "scapula", "radius": "forearm", "ulna": "forearm",
              "clavicle": "clavicle", "thorax": "thorax"}
    labels.update(bodies or {})
    for b, lab in labels.items():
        if lab not in BODIES:
            raise InputError(f"bodies[{b!r}] must be one of {list(BODIES)}, given {lab!r}.")
    try:
        model = osim.Model(str(p))
    except Exception as exc:
        raise InputError(f"path: {str(p)!r} is not a readable OpenSim model: {exc}") from None
    bs = model.getBodySet()
    for arg, b in (("humerus_body", humerus_body), ("scapula_body", scapula_body)):
        if not bs.contains(b):
            raise InputError(f"{arg}: the model has no body {b!r}; its bodies are "
                             f"{[bs.get(i).getName() for i in range(bs.getSize())]}.")
    state = model.initSystem()
    for cname, val in (coordinates or {}).items():
        cs = model.getCoordinateSet()
        if not cs.contains(cname):
            raise InputError(f"coordinates: the model has no coordinate {cname!r}.")
        cs.get(cname).setValue(state, float(val))
    model.realizePosition(state)
    H = bs.get(humerus_body)
    dirs = [p.parent, p.parent / "Geometry"] + [Path(d) for d in geometry_dirs]
    hV, hT, h_files = _body_meshes(osim, model, state, humerus_body, H, dirs)
    sV, sT, s_files = _body_meshes(osim, model, state, scapula_body, H, dirs)
    c_H = _joint_center_H(model, humerus_body)

    # J as load_anatomy defines it: axes R, origin at the head sphere fitted to this humerus mesh
    # (the same function on the same vertices: the same centre), length = the mesh's extent along Z.
    import trimesh

    hm = trimesh.Trimesh(hV, hT, process=False)
    head = fit_humeral_head(hV @ R.T, hm.vertex_normals @ R.T)
    hv_c = hV @ R.T - head.center
    length = float(hv_c[:, 2].max() - hv_c[:, 2].min())

    known = {r.id: r for r in read_muscle_table(default_muscle_table_path())}
    rows = []
    for osim_name, seg in mapping.items():
        pts, fmax = _path_points(osim, model, state, osim_name, H, labels)
        (o_lab, o_p, o_body), (i_lab, i_p, i_body) = pts[0], pts[-1]
        for lab, body, what in ((o_lab, o_body, "origin"), (i_lab, i_body, "insertion")):
            if lab is None:
                raise InputError(f"{osim_name!r}: its {what} lies on body {body!r}, which is not mapped "
                                 f"(bodies={{{body!r}: one of {list(BODIES)}}}).")
        ins_J = R @ i_p - head.center             # humerus side: relative to the fitted head centre
        org_J = R @ (o_p - c_H)                   # scapula side: relative to the joint centre
        k = known.get(seg)
        if k is not None:
            d = k.initial_direction
            meta = dict(name=k.name, muscle=k.muscle, group=k.group, pcsa_mm2=k.pcsa_mm2)
        else:
            leg = R @ (pts[-2][1] - i_p)
            d = leg / max(np.linalg.norm(leg), 1e-12)
            meta = dict(name=osim_name, muscle=osim_name.lower(), group="other",
                        pcsa_mm2=fmax / _SPECIFIC_TENSION_PA * 1e6)
        rows.append(dict(id=seg, **meta, insertion_body=i_lab, origin_body=o_lab, ins=ins_J / length,
                         org=org_J / length, init=d))
    key = _cache.content_key(p.read_bytes(), hV.tobytes(), hT.tobytes(), sV.tobytes(), sT.tobytes(),
                             repr(sorted(mapping.items())), repr(sorted((coordinates or {}).items())),
                             R.tobytes(), humerus_body, scapula_body)
    folder = _cache.write_root() / "osim" / key
    files = {"humerus": folder / "humerus.ply", "scapula": folder / "scapula.ply", "table": folder / "muscles.csv"}
    if not all(f.is_file() for f in files.values()):
        folder.mkdir(parents=True, exist_ok=True)
        _write_ply(files["humerus"], hV, hT)
        _write_ply(files["scapula"], sV, sT)
        _write_table(files["table"], rows)
    log.info("anatomy_from_osim: %s, %d segments, meshes %s + %s", p.name, len(rows), h_files, s_files)
    return load_anatomy(files["humerus"], files["scapula"], files["table"], R_J_mesh=R, scapula_joint_center=c_H,
                        name=name or p.stem, allow_poor_registration=allow_poor_registration)


def _write_ply(path: Path, V: np.ndarray, T: np.ndarray) -> None:
    """A binary PLY (exact float64 vertices), written to a temporary name then moved."""
    import trimesh

    data = trimesh.Trimesh(V, T, process=False).export(file_type="ply", encoding="binary")
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)


def _write_table(path: Path, rows: list[dict]) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with tmp.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(["id", "name", "muscle", "group", "pcsa_mm2", "insertion_body", "origin_body", "ins_x", "ins_y",
                    "ins_z", "org_x", "org_y", "org_z", "init_dir_x", "init_dir_y", "init_dir_z"])
        for r in rows:
            # repr: the shortest text that reads back to the same float (the 1e-9 m round trip)
            w.writerow([r["id"], r["name"], r["muscle"], r["group"], repr(float(r["pcsa_mm2"])), r["insertion_body"],
                        r["origin_body"], *map(repr, map(float, r["ins"])), *map(repr, map(float, r["org"])),
                        *map(repr, map(float, r["init"]))])
    os.replace(tmp, path)


# -- .sto exports -------------------------------------------------------------------------

def _table(osim, poses, columns: Sequence[str], data: np.ndarray, meta: Mapping[str, str]):
    t = osim.TimeSeriesTable()
    labels = list(POSE_COLUMNS) + list(columns)
    t.setColumnLabels(osim.StdVectorString(labels))
    for k, (pose, row) in enumerate(zip(poses, data)):
        vals = [pose.plane_of_elevation, pose.elevation, pose.axial_rotation, *row]
        r = osim.RowVector(len(vals))
        for j, v in enumerate(vals):
            r[j] = float(v)
        t.appendRow(float(k), r)
    t.addTableMetaDataString("inDegrees", "no")
    for k, v in meta.items():
        t.addTableMetaDataString(k, str(v))
    return t


def export_opensim(out: str | os.PathLike, anatomy: Anatomy | None = None, *,
                   paths: Sequence[MusclePaths] | MusclePaths | None = None, study: ElevationStudy | None = None,
                   poses=None) -> list[Path]:
    """Write lengths, moment arms (and a study's forces) as OpenSim ``.sto`` files into ``out``.

    Parameters
    ----------
    out : output folder (written atomically)
    anatomy : the anatomy the numbers belong to (default :func:`~shoulder_drake.load_anatomy`);
        only its identifier is written, and it is wrapped at ``poses`` when neither ``paths``
        nor ``study`` is given
    paths : MusclePaths per pose (or one)
    study : an :class:`~shoulder_drake.ElevationStudy`: its paths, forces and activations
    poses : Pose or sequence of Pose to wrap (when no ``paths``/``study``)

    Returns
    -------
    list of Path : ``lengths.sto``, ``moment_arms_elevation.sto``, ``moment_arms_plane.sto``,
    ``moment_arms_axial.sto`` and, with a study, ``forces_<method>.sto`` and ``activations_<method>.sto``.
    """
    osim = need("opensim", "opensim")
    from ..anatomy import Pose

    if anatomy is None:
        from ..anatomy.model import load_anatomy

        anatomy = load_anatomy()
    if study is not None:
        seq = list(study.paths)
    elif paths is not None:
        seq = [paths] if not isinstance(paths, (list, tuple)) else list(paths)
    else:
        if poses is None:
            raise InputError("export_opensim needs paths=, study= or poses=, given none.")
        pl = [poses] if isinstance(poses, Pose) else list(poses)
        from ..wrapping import wrap_many

        seq = wrap_many(anatomy, pl)
    if not seq:
        raise InputError("export_opensim: no poses to export.")
    ids = list(seq[0].ids)
    pose_list = [mp.pose for mp in seq]
    meta = {"shoulder_drake_version": __version__, "anatomy": anatomy.identifier, "frame": "J (SPEC 1)",
            "pose_columns": "rad: R_JH = Rz(plane) Ry(-elevation) Rz(axial)", "time": "pose index"}
    files = []
    with atomic_outputs(out) as tmp:
        L = np.array([[mp[i].length_m for i in ids] for mp in seq])
        osim.STOFileAdapter.write(_table(osim, pose_list, ids, L, dict(meta, units="m", quantity="length")),
                                  str(tmp / "lengths.sto"))
        files.append("lengths.sto")
        MA = np.array([[mp[i].moment_arms_m for i in ids] for mp in seq])  # (P, K, 3)
        for a, axis in enumerate(AXES):
            osim.STOFileAdapter.write(
                _table(osim, pose_list, ids, MA[:, :, a],
                       dict(meta, units="m", quantity=f"moment arm about the {axis} axis (r = -dL/dtheta)")),
                str(tmp / f"moment_arms_{axis}.sto"))
            files.append(f"moment_arms_{axis}.sto")
        if study is not None:
            fmax = np.asarray(study.fmax_N, float)
            for m in dict.fromkeys(r.method for r in study.rows):
                rows = study.method_rows(m)
                F = np.array([r.forces_N for r in rows])
                A = np.divide(F, fmax, out=np.zeros_like(F), where=fmax > 0)
                mm = dict(meta, method=m, force_status=" ".join(r.force_status for r in rows))
                osim.STOFileAdapter.write(_table(osim, pose_list, study.ids, F, dict(mm, units="N", quantity="force")),
                                          str(tmp / f"forces_{m}.sto"))
                osim.STOFileAdapter.write(_table(osim, pose_list, study.ids, A,
                                                 dict(mm, units="1", quantity="activation F/Fmax")),
                                          str(tmp / f"activations_{m}.sto"))
                files += [f"forces_{m}.sto", f"activations_{m}.sto"]
    return [Path(out) / f for f in files]


def read_sto(path: str | os.PathLike) -> tuple[np.ndarray, dict[str, np.ndarray], dict[str, str]]:
    """(time (n,), {column: (n,)}, metadata) of a ``.sto`` file, read by OpenSim's ``TimeSeriesTable``."""
    osim = need("opensim", "opensim")
    p = Path(path)
    if not p.is_file():
        raise InputError(f"path: .sto file does not exist: {str(p)!r}.")
    t = osim.TimeSeriesTable(str(p))
    M = t.getMatrix().to_numpy()
    cols = {c: M[:, j].copy() for j, c in enumerate(t.getColumnLabels())}
    meta = {k: t.getTableMetaDataString(k) for k in t.getTableMetaDataKeys() if k != "header"}
    return np.array(list(t.getIndependentColumn())), cols, meta


__all__ = ["anatomy_from_osim", "export_opensim", "read_sto", "POSE_COLUMNS", "AXES"]
