"""The :class:`Anatomy` and its loader :func:`load_anatomy`."""

from __future__ import annotations

import dataclasses
import functools
import hashlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._checks import finite_array, lock_arrays, readonly
from .._log import get_logger
from .._repr import summary_repr
from ..errors import InputError, ModelError, RegistrationError
from ..resources import find_resource
from .articular import HeadCap
from .sheaths import Sheath, bicipital_groove
from .bones import BoneMesh, file_sha256, load_mesh
from .glenoid import Glenoid, detect_glenoid, label_scapula_regions
from .muscles import SPECIFIC_TENSION_PA, MuscleSegment, read_muscle_table, default_muscle_table_path
from .registration import (
    DEFAULT_SCAPULA_JOINT_CENTER, R_J_OPENSIM, PointResidual, Registration, epicondyle_midpoint,
    fit_humeral_head, fit_rotations, registration_problems,
)

_log = get_logger(__name__)


@dataclass(frozen=True, kw_only=True, eq=False, repr=False)
class Anatomy:
    """A complete shoulder model in the joint frame J (SI units).

    Attributes
    ----------
    identifier : str
        ``name@hash``: a short content hash of the meshes, table and options,
        so results can say which anatomy produced them.
    humerus : BoneMesh
        In the humerus frame H (= J at rest; origin at the head centre).
    scapula : BoneMesh
        In J, with acromion and coracoid labelled.
    head_center_m : (3,) float, m
        Humeral head sphere centre in J (the origin, by construction).
    head_radius_m : float, m
    glenoid : Glenoid
    muscles : tuple of MuscleSegment
    registration : Registration
    head_cap : HeadCap
        The cartilage-covered head: the fitted sphere clipped to its
        articular cap, in H (:class:`~.articular.HeadCap`).
    sheaths : tuple of Sheath
        Tunnels that hold tendons (:mod:`.sheaths`): the bicipital groove for BICL.
    """

    identifier: str
    humerus: BoneMesh
    scapula: BoneMesh
    head_center_m: np.ndarray
    head_radius_m: float
    glenoid: Glenoid
    muscles: tuple[MuscleSegment, ...]
    registration: Registration
    head_cap: HeadCap | None = None
    sheaths: tuple[Sheath, ...] = ()

    __repr__ = summary_repr

    @property
    def muscle_ids(self) -> tuple[str, ...]:
        return tuple(m.id for m in self.muscles)

    def muscle(self, muscle_id: str) -> MuscleSegment:
        """The segment with this id; InputError naming the known ids otherwise."""
        for m in self.muscles:
            if m.id == muscle_id:
                return m
        raise InputError(f"unknown muscle id {muscle_id!r}; known ids are {list(self.muscle_ids)}.")

    def select(self, muscle_ids) -> tuple[MuscleSegment, ...]:
        """Segments for an iterable of ids (or a comma-separated string), in the given order.

        A muscle name (``"supraspinatus"``) or group (``"rotator_cuff"``) from the
        table stands for all its segments.

        Blanks are ignored and a repeated id is returned once.
        """
        from .._muscle_names import expand_muscle_names  # muscle and group names too (issue 16)

        ids = expand_muscle_names("muscle_ids", muscle_ids, self.muscles)
        if not ids:
            raise InputError("muscle_ids must name at least one segment, given an empty selection.")
        return tuple(self.muscle(i) for i in ids)

    @property
    def fmax_N(self) -> np.ndarray:
        """(27,) maximum forces, N, in muscle order."""
        return np.array([m.fmax_N for m in self.muscles])

    @property
    def pcsa_m2(self) -> np.ndarray:
        return np.array([m.pcsa_m2 for m in self.muscles])

    def to_dict(self) -> dict:
        """JSON-ready summary (the ``anatomy --json`` schema): head, registration, glenoid, muscles."""
        from .._json import jsonable
        from .._version import __version__

        from .snaps import large_snaps

        reg, g = self.registration, self.glenoid
        return jsonable({
            "version": __version__,
            "anatomy": self.identifier,
            "head_center_m": self.head_center_m,
            "head_radius_m": self.head_radius_m,
            "humerus_length_m": reg.humerus_length_m,
            "registration": {
                "humerus_rms_m": reg.humerus_rms_m, "scapula_rms_m": reg.scapula_rms_m, "scale": reg.scale,
                "humerus_axis_tilt_rad": reg.humerus_axis_tilt_rad, "problems": list(reg.problems),
                "gate_skipped": reg.gate_skipped, "scapula_warp_max_m": reg.scapula_warp_max_m,
                "scapula_warp_min_jacobian": reg.scapula_warp_min_jacobian,
                "points": [{"id": r.id, "kind": r.kind, "body": r.body, "distance_m": r.distance_m}
                           for r in reg.residuals],
            },
            "glenoid": {
                "center_m": g.center_m, "normal": g.normal, "superior": g.superior, "anterior": g.anterior,
                "height_m": g.height_m, "width_m": g.width_m, "bone_center_m": g.bone_center_m,
                "mesh_center_m": g.mesh_center_m, "mesh_offset_m": g.mesh_offset_m, "clearance_m": g.clearance_m,
                "version_rad": g.version_rad, "inclination_rad": g.inclination_rad,
                "rim_outline_m": g.rim_outline_m,
            },
            "muscles": [
                {"id": m.id, "name": m.name, "muscle": m.muscle, "group": m.group, "pcsa_m2": m.pcsa_m2,
                 "fmax_N": m.fmax_N, "origin_m": m.p_J_origin, "insertion_m": m.p_H_insertion,
                 "origin_body": m.origin_body, "insertion_body": m.insertion_body,
                 "snap_distance_m": m.snap_distance_m, "origin_snap_m": m.origin_snap_m,
                 "insertion_snap_m": m.insertion_snap_m, "initial_direction": m.initial_direction}
                for m in self.muscles
            ],
            "snaps_over_3mm": [dataclasses.asdict(n) for n in large_snaps(self)],
        })


def default_mesh_path(bone: str) -> Path:
    """Path of a packaged default bone mesh (``humerus`` or ``scapula``)."""
    return find_resource(f"meshes/{bone}.stl")


_CACHE: dict[tuple, Anatomy] = {}


def load_anatomy(
    humerus_mesh: str | Path | None = None,
    scapula_mesh: str | Path | None = None,
    muscle_table: str | Path | None = None,
    *,
    R_J_mesh: np.ndarray | None = None,
    scapula_joint_center: np.ndarray | None = None,
    name: str | None = None,
    allow_poor_registration: bool = False,
    warp_scapula: bool | None = None,
) -> Anatomy:
    """Load the default anatomy or a subject-specific one.

    Parameters
    ----------
    humerus_mesh, scapula_mesh : path, optional
        Right-side bone meshes in metres, each in a body frame whose axes
        relate to J by ``R_J_mesh`` at the rest pose (default: the packaged
        MoBL-ARMS/MyoSuite meshes).
    muscle_table : path, optional
        CSV in the schema of the packaged thesis table (normalised
        coordinates in J, see ``shoulder_drake/data/README.md``).
    R_J_mesh : (3, 3) float, optional
        Rotation taking mesh-frame vectors to J axes (default OpenSim's
        X anterior, Y superior, Z lateral).
    scapula_joint_center : (3,) float, m, optional
        Glenohumeral rotation centre in the scapula mesh frame (default
        the source model's value; required in spirit for user meshes).
    name : str, optional
        Label for the identifier (default ``default`` or ``custom``).
    allow_poor_registration : bool
        Skip the registration quality gate (scale in
        :data:`~.registration.SCALE_RANGE`, RMS distances within
        :data:`~.registration.HUMERUS_RMS_LIMIT_M` and
        :data:`~.registration.SCAPULA_RMS_LIMIT_M`).  The result records it
        in ``registration.gate_skipped``; the problems found stay in
        ``registration.problems`` and are logged as a warning.
    warp_scapula : bool, optional
        Warp the scapula mesh smoothly onto the muscle table's origins and
        the articular glenoid position (:mod:`.warp`), so snapping keeps every
        origin where the table puts it.  Default: on for the packaged scapula
        with the packaged table (the MoBL-ARMS bone is not the thesis's: the
        rigid fit leaves origins up to 12 mm off it), off for a scapula mesh
        or a muscle table of your own, whose bone keeps its shape.

    Returns
    -------
    Anatomy
        Cached per argument set: repeated calls return the same object.  A
        new process reads the built anatomy back from the disk cache (keyed
        by the files' content and paths, the options and the anatomy code;
        ~10 ms instead of ~1.4 s); a damaged entry is rebuilt.

    Raises
    ------
    InputError
        Missing or unreadable files, a bad muscle table, bad axes or centre.
    RegistrationError
        The bones do not fit the table (see ``allow_poor_registration``);
        the message names the worst points.
    """
    if not isinstance(allow_poor_registration, (bool, np.bool_)):
        raise InputError(f"allow_poor_registration must be True or False, given {allow_poor_registration!r}.")
    allow = bool(allow_poor_registration)
    if warp_scapula is not None and not isinstance(warp_scapula, (bool, np.bool_)):
        raise InputError(f"warp_scapula must be True, False or None (automatic), given {warp_scapula!r}.")
    warp_scapula = (scapula_mesh is None and muscle_table is None) if warp_scapula is None else bool(warp_scapula)
    h_path = Path(humerus_mesh) if humerus_mesh is not None else default_mesh_path("humerus")
    s_path = Path(scapula_mesh) if scapula_mesh is not None else default_mesh_path("scapula")
    t_path = Path(muscle_table) if muscle_table is not None else default_muscle_table_path()
    R = R_J_OPENSIM if R_J_mesh is None else finite_array("R_J_mesh", R_J_mesh, (3, 3))
    if not np.allclose(R @ R.T, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
        raise InputError(f"R_J_mesh must be a proper rotation matrix, given {R.tolist()}.")
    c_s = (DEFAULT_SCAPULA_JOINT_CENTER if scapula_joint_center is None
           else finite_array("scapula_joint_center", scapula_joint_center, (3,)))
    for arg, p in (("humerus_mesh", h_path), ("scapula_mesh", s_path), ("muscle_table", t_path)):
        if not p.is_file():
            raise InputError(f"{arg} file does not exist: {str(p)!r}.")
    is_default = humerus_mesh is None and scapula_mesh is None and muscle_table is None
    label = name or ("default" if is_default and R_J_mesh is None and scapula_joint_center is None
                     else "custom")
    hashes = (file_sha256(h_path), file_sha256(s_path), file_sha256(t_path))
    key = (hashes, R.tobytes(), np.asarray(c_s).tobytes(), label, allow, bool(warp_scapula))
    if key in _CACHE:
        return _CACHE[key]
    anatomy = _cached_build(h_path, s_path, t_path, R, np.asarray(c_s, float), hashes, label, bool(warp_scapula))
    problems = anatomy.registration.problems
    if problems and not allow:
        raise RegistrationError(
            f"poor registration of the bones to muscle_table {str(t_path)!r}: " + "; ".join(problems)
            + ". Check the table's units (normalised by humerus length), axes (J) and rows, the meshes' "
            "R_J_mesh and scapula_joint_center; pass allow_poor_registration=True to use it anyway.")
    if allow:
        if problems:
            _log.warning("anatomy %s: registration quality gate skipped: %s", anatomy.identifier,
                         "; ".join(problems))
        anatomy = dataclasses.replace(
            anatomy, registration=dataclasses.replace(anatomy.registration, gate_skipped=True))
    _CACHE[key] = anatomy
    return anatomy


#: Format of the built anatomies kept on disk (bump to ignore older entries).  Each entry's key also
#: holds the source of the code that builds it and the versions of the libraries it builds with, so
#: a change to either never reads an old build.
ANATOMY_CACHE_VERSION = 1


@functools.lru_cache(maxsize=None)
def _build_digest() -> str:
    """The anatomy package's and ``_checks``'s source, the package, Python and library versions (read once
    per process: they do not change under a running program)."""
    import sys
    from importlib import metadata

    from .._version import __version__

    here = Path(__file__).parent
    h = hashlib.sha256(f"{__version__} {sys.version_info[:2]}".encode())
    for p in sorted(here.glob("*.py")) + [here.parent / "_checks.py"]:
        h.update(p.name.encode() + b"\0" + (p.read_bytes() if p.is_file() else b"(no source)"))
    for dist in ("numpy", "scipy", "trimesh", "libigl"):
        try:
            h.update(f"{dist}={metadata.version(dist)}".encode())
        except metadata.PackageNotFoundError:
            h.update(f"{dist}=?".encode())
    return h.hexdigest()


def _cached_build(h_path: Path, s_path: Path, t_path: Path, R: np.ndarray, c_s: np.ndarray,
                  hashes: tuple[str, str, str], label: str, warp_scapula: bool) -> Anatomy:
    """:func:`_build`, or the same anatomy read back from the disk cache (a new process skips the
    meshes' loading, refinement, registration and snapping, and the trimesh and libigl imports)."""
    from .. import _cache

    key = _cache.content_key(ANATOMY_CACHE_VERSION, _build_digest(), str(h_path), str(s_path), str(t_path),
                             R, c_s, hashes, label, warp_scapula)
    rel = f"anatomy/{key}.pkl"
    anatomy = _cache.load_pickle(rel, check=_check_cached(hashes, label))
    if anatomy is not None:
        if any(m.id == "BICL" for m in anatomy.muscles) and not anatomy.sheaths:  # as the build warned
            _log.warning("anatomy %s has no bicipital groove; the biceps long head is not held in one",
                         anatomy.identifier)
        return lock_arrays(anatomy)
    anatomy = _build(h_path, s_path, t_path, R, c_s, hashes, label, warp_scapula)
    _cache.save_pickle(rel, anatomy)
    return anatomy


def _check_cached(hashes: tuple[str, str, str], label: str):
    def check(obj) -> None:
        if not isinstance(obj, Anatomy) or (obj.humerus.sha256, obj.scapula.sha256) != hashes[:2] \
                or not obj.identifier.startswith(f"{label}@"):
            raise ValueError("not the anatomy of this key")
    return check


def _scapula_warp(scapula: BoneMesh, glenoid: Glenoid, rows, length: float, head_radius: float):
    """The thin-plate-spline warp of the rigidly registered scapula (module :mod:`.warp`)."""
    from .warp import FOSSA_LANDMARKS, fit_warp

    si = [k for k, r in enumerate(rows) if r.origin_body == "scapula"]
    table = np.array([rows[k].origin for k in si]).reshape(-1, 3) * length
    near = scapula.closest(table)[0] if len(si) else np.zeros((0, 3))
    src, disp, labels = [], [], []
    for k, p, q in zip(si, near, table):
        if any(np.linalg.norm(p - s_) < 1e-6 for s_ in src):  # shared origins (TMIN1/TMIN2): one landmark
            continue
        src.append(p)
        disp.append(q - p)
        labels.append(rows[k].id)
    fossa = np.unique(scapula.refined_faces[glenoid.face_mask].ravel())
    fossa = fossa[np.linspace(0, len(fossa) - 1, min(FOSSA_LANDMARKS, len(fossa))).astype(int)]
    shift = (glenoid.mesh_offset_m - (head_radius + glenoid.clearance_m)) * glenoid.normal
    for v in scapula.refined_vertices[fossa]:
        src.append(v)
        disp.append(shift)
        labels.append("glenoid")
    return fit_warp(np.array(src), np.array(disp), labels, scapula.vertices, name="scapula")


def _build(h_path: Path, s_path: Path, t_path: Path, R: np.ndarray, c_s: np.ndarray,
           hashes: tuple[str, str, str], label: str, warp_scapula: bool = True) -> Anatomy:
    rows = read_muscle_table(t_path)
    h_raw = load_mesh(h_path, "humerus_mesh")
    s_raw = load_mesh(s_path, "scapula_mesh")

    # 1. Head sphere in J axes; its centre is J's origin.
    hv_axes = h_raw.vertices @ R.T
    head = fit_humeral_head(hv_axes, h_raw.vertex_normals @ R.T)
    hv_c = hv_axes - head.center
    sv_c = (s_raw.vertices - c_s) @ R.T
    humerus_length = float(hv_c[:, 2].max() - hv_c[:, 2].min())

    # Refined (wrapping) surfaces before the fitted rotation.
    h0 = BoneMesh.build("humerus", hv_c, h_raw.faces, str(h_path), hashes[0])
    s0 = BoneMesh.build("scapula", sv_c, s_raw.faces, str(s_path), hashes[1])

    # 2-4. Rotations and scale.
    on_h = [r for r in rows if r.insertion_body == "humerus"]
    on_s = [r for r in rows if r.origin_body == "scapula"]
    scale, R_h, R_s, dist = fit_rotations(
        lambda q: h0.closest(q)[1], lambda q: s0.closest(q)[1],
        np.array([r.insertion for r in on_h]).reshape(-1, 3), np.array([r.origin for r in on_s]).reshape(-1, 3),
        humerus_length, epicondyle_midpoint(hv_c))
    humerus = BoneMesh.build("humerus", hv_c @ R_h.T, h_raw.faces, str(h_path), hashes[0])
    head_cap = HeadCap.from_mesh(head.radius, humerus.refined_vertices, humerus.trimesh.vertex_normals)
    sheaths: tuple[Sheath, ...] = ()
    if any(r.id == "BICL" for r in rows):
        try:
            sheaths = (bicipital_groove(humerus.refined_vertices, humerus.refined_faces, head_radius_m=head.radius),)
        except ModelError as exc:  # a mesh without a recognisable groove: BICL runs free, and we say so
            _log.warning("%s; the biceps long head is not held in a groove", exc)
    scapula = BoneMesh.build("scapula", sv_c @ R_s.T, s_raw.faces, str(s_path), hashes[1])
    elbow = R_h @ epicondyle_midpoint(hv_c)
    tilt = float(np.arctan2(np.hypot(elbow[0], elbow[1]), -elbow[2]))

    glenoid = detect_glenoid(scapula, head.radius)
    length = scale * humerus_length
    warp = None
    if warp_scapula:
        # 5. Warp the scapula so it carries the table's origins and a glenoid congruent with the head.
        warp = _scapula_warp(scapula, glenoid, rows, length, head.radius)
        scapula = BoneMesh.build("scapula", warp(scapula.vertices), s_raw.faces, str(s_path), hashes[1])
        # The fossa moved (nearly rigidly) onto the articular position: its frame and rim, which the
        # contact model is built on, are kept as measured before the warp; only the measured bony
        # centre follows the mesh (same faces: the refinement keeps the face order).
        V, F = scapula.refined_vertices, scapula.refined_faces[glenoid.face_mask]
        area = 0.5 * np.linalg.norm(np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]), axis=1)
        centre = (V[F].mean(1) * area[:, None]).sum(0) / area.sum()
        glenoid = dataclasses.replace(glenoid, mesh_center_m=readonly(centre),
                                      mesh_offset_m=float(np.linalg.norm(centre)))
    scapula = scapula.with_regions(*label_scapula_regions(scapula, glenoid))

    # 6. Snap attachments onto their bones.
    ins_tab = np.array([r.insertion for r in rows]) * length
    org_tab = np.array([r.origin for r in rows]) * length
    ins_snap, ins_d = ins_tab.copy(), np.zeros(len(rows))
    org_snap, org_d = org_tab.copy(), np.zeros(len(rows))
    hi = [k for k, r in enumerate(rows) if r.insertion_body == "humerus"]
    si = [k for k, r in enumerate(rows) if r.origin_body == "scapula"]
    if hi:
        c, d, _ = humerus.closest(ins_tab[hi])
        ins_snap[hi], ins_d[hi] = c, d
    if si:
        c, d, _ = scapula.closest(org_tab[si])
        org_snap[si], org_d[si] = c, d
    muscles = tuple(
        MuscleSegment(
            id=r.id, name=r.name, muscle=r.muscle, group=r.group, pcsa_m2=r.pcsa_mm2 * 1e-6,
            fmax_N=SPECIFIC_TENSION_PA * r.pcsa_mm2 * 1e-6 if r.fmax_N is None else r.fmax_N,
            insertion_body=r.insertion_body,
            origin_body=r.origin_body, p_H_insertion=readonly(ins_snap[k]), p_J_origin=readonly(org_snap[k]),
            p_H_insertion_table=readonly(ins_tab[k]), p_J_origin_table=readonly(org_tab[k]),
            insertion_snap_m=float(ins_d[k]), origin_snap_m=float(org_d[k]),
            initial_direction=readonly(r.initial_direction), table4_label=r.table4_label,
        )
        for k, r in enumerate(rows)
    )
    n_h = len(on_h)
    residuals = tuple(PointResidual(id=r.id, kind="insertion", body="humerus", distance_m=float(dist[k]))
                      for k, r in enumerate(on_h)) + \
        tuple(PointResidual(id=r.id, kind="origin", body="scapula", distance_m=float(dist[n_h + k]))
              for k, r in enumerate(on_s))
    h_rms = float(np.sqrt(np.mean(dist[:n_h] ** 2))) if n_h else 0.0
    s_rms = float(np.sqrt(np.mean(dist[n_h:] ** 2))) if len(on_s) else 0.0
    registration = Registration(
        scale=scale, humerus_length_m=humerus_length, R_JH_mesh=readonly(R_h @ R), R_J_scapula_mesh=readonly(R_s @ R),
        p_mesh_head_center=readonly(head.center @ R), p_scapula_mesh_joint_center=readonly(c_s),
        humerus_rms_m=h_rms, scapula_rms_m=s_rms, humerus_axis_tilt_rad=tilt, residuals=residuals,
        scapula_warp_max_m=0.0 if warp is None else warp.max_displacement_m,
        scapula_warp_min_jacobian=1.0 if warp is None else warp.min_jacobian,
        problems=registration_problems(scale, h_rms, s_rms, residuals))
    digest = hashlib.sha256("".join(hashes).encode() + R.tobytes() + c_s.tobytes()
                            + (b"warp-v1" if warp_scapula else b"")).hexdigest()[:12]
    return Anatomy(
        identifier=f"{label}@{digest}", humerus=humerus, scapula=scapula, head_center_m=readonly(np.zeros(3)),
        head_radius_m=head.radius, glenoid=glenoid, muscles=muscles, registration=registration, head_cap=head_cap,
        sheaths=sheaths)


__all__ = ["Anatomy", "load_anatomy", "default_mesh_path"]
