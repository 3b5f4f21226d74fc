"""The SDFormat model of the joint: bones, visual meshes and the hydroelastic contact geometry (no pydrake).

A *model package* is a folder Drake parses as it is::

    package.xml          ROS package "shoulder_drake" (for package:// URLs)
    shoulder.sdf         the model: scapula welded to the world (frame J),
                         humerus free (frame H = J at rest), the socket
                         frame ``glenoid`` (G) and the joint
    meshes/humerus.obj, meshes/scapula.obj
                         visual meshes (the anatomy's meshes as OBJ: the
                         sources, the scapula warped when the anatomy
                         warps it), posed by the registration
    meshes/glenoid_cartilage.vtk, meshes/labrum.vtk
                         the compliant tetrahedral meshes, in J
    meshes/README.md     provenance and licence of the meshes
                         (with meshes/LICENSE-Apache-2.0.txt when the
                         packaged MyoSuite bones are in it)

The joint is three ``<collision>`` elements with Drake's proximity
properties: the head as a rigid hydroelastic sphere (the fitted head
sphere), the glenoid cartilage and the labrum as compliant hydroelastic
meshes with their moduli (SPEC §5, :mod:`.articular`), frictionless, with
the Hunt-Crossley dissipation of the build.  Mesh URIs are relative to the
model file, so any Drake parser loads it without a package map
(``python -m pydrake.visualization.model_visualizer sdf/shoulder.sdf``).

:func:`model_package` generates the package of an anatomy, articular
parameters and build options in memory (the VTK meshes as text, each
pinned by its SHA-256 in the model file, and the visual meshes by their
source's); :meth:`ModelPackage.write` writes it.  The repository's ``sdf/``
is the package of the default anatomy with intact parameters and default
options; ``tests/test_sdf.py`` checks it is current.  Regenerate it with
``python -m shoulder_drake.anatomy.write_sdf`` (:mod:`.write_sdf`);
``shoulder-drake export-sdf`` writes any model's package for users.  The package's other files
(``package.xml``, the meshes' README, the OBJ bones) come from :mod:`.sdf_files`.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from .._checks import finite_scalar, positive
from .._repr import summary_repr
from ..errors import InputError, ModelError
from ..resources import sdf_dir
from .articular import ArticularModel, ArticularParameters, TetMesh, build_articular
from .model import Anatomy, load_anatomy
from .sdf_files import (_BONES, _LICENCE, _MESHES_README, PACKAGE_NAME, _custom_readme, _is_packaged, _obj_bytes,
                        _sha256, _warped, package_xml)

#: Humerus inertial values.  Mass of the MoBL-ARMS humerus body (Holzbaur
#: et al. 2005); centre of mass and inertia of a 0.3 m uniform rod along
#: -Z.  Static analyses run with gravity off, so these only matter for the
#: damped simulation that cross-checks equilibria.
HUMERUS_MASS_KG = 2.0
HUMERUS_COM_M = (0.0, 0.0, -0.15)
HUMERUS_INERTIA_KGM2 = (0.015, 0.015, 0.0013)

#: Name of the model file in the package (the package is :data:`.sdf_files.PACKAGE_NAME`).
MODEL_FILE = "shoulder.sdf"
#: m, default resolution hint of the rigid head sphere's surface mesh (Drake tessellates it): the
#: contact surface is that mesh clipped by the cartilage tetrahedra, so it sets a contact evaluation's cost.
HEAD_RESOLUTION_M = 2.5e-3
#: s/m, default Hunt-Crossley dissipation: none (the static analyses never move the head).
DISSIPATION_S_PER_M = 0.0
#: Geometry names of the joint (Drake scopes them as ``shoulder::<name>``).
HEAD, CARTILAGE, LABRUM = "head", "glenoid_cartilage", "labrum"
#: Name of the socket frame G in the model (on the scapula; x the glenoid normal, y anterior, z superior).
GLENOID_FRAME = "glenoid"

def _pose(R: np.ndarray, p: np.ndarray) -> str:
    # SDFormat <pose> is x y z roll pitch yaw with R = Rz(yaw) Ry(pitch) Rx(roll).
    rpy = Rotation.from_matrix(R).as_euler("xyz")
    return " ".join(f"{v:.9f}" for v in (*p, *rpy))


def _parameters_note(params: ArticularParameters) -> str:
    default = ArticularParameters()
    changed = [f"{f.name}={getattr(params, f.name)!r}" for f in fields(ArticularParameters)
               if getattr(params, f.name) != getattr(default, f.name)]
    if not changed:
        return "the defaults, ArticularParameters() (intact joint)"
    return "the defaults except " + ", ".join(changed)


def _mesh_note(mesh: TetMesh, data: bytes) -> str:
    return (f"meshes/{mesh.name}.vtk: {len(mesh.vertices)} vertices, {len(mesh.tets)} tetrahedra, in J, m; "
            f"SHA-256 {_sha256(data)}")


def _contact_material(dissipation: float, indent: str) -> str:
    why = ("the default: the static analyses never move the head" if dissipation == DISSIPATION_S_PER_M
           else "a build option of this model")
    return f"""{indent}<!-- Hunt-Crossley dissipation, s/m: {dissipation:g} ({why}). -->
{indent}<drake:hunt_crossley_dissipation>{dissipation!r}</drake:hunt_crossley_dissipation>
{indent}<!-- Frictionless (the joint model of shoulder_drake.contact.plant): the contact force on the head
{indent}     sphere passes through its centre. -->
{indent}<drake:mu_dynamic>0.0</drake:mu_dynamic>
{indent}<drake:mu_static>0.0</drake:mu_static>"""


def _compliant(art: ArticularModel, mesh: TetMesh, data: bytes, modulus: float, E: float, what: str,
               dissipation: float) -> str:
    i = " " * 10
    p = art.params
    return f"""      <collision name="{mesh.name}">
        <!-- {what}
             (shoulder_drake.anatomy.articular, SPEC §5).
             {_mesh_note(mesh, data)}. -->
        <geometry><mesh><uri>meshes/{mesh.name}.vtk</uri></mesh></geometry>
        <drake:proximity_properties>
          <drake:compliant_hydroelastic/>
          <!-- Pa: the elastic-foundation (constrained) modulus E (1 - nu) / ((1 + nu)(1 - 2 nu)) of
               E {E / 1e6:g} MPa, nu {p.nu:g}: {modulus / 1e6:.2f} MPa (SPEC §5; the defaults are calibrated on
               the T1 stability ratios, see shoulder_drake.anatomy.articular). -->
          <drake:hydroelastic_modulus>{modulus!r}</drake:hydroelastic_modulus>
          <!-- m: the spacing the mesh was generated with (ArticularParameters.spacing_m); Drake uses the
               tetrahedra of the file as they are. -->
          <drake:mesh_resolution_hint>{p.spacing_m!r}</drake:mesh_resolution_hint>
{_contact_material(dissipation, i)}
        </drake:proximity_properties>
      </collision>
"""


def sdf_text(anatomy: Anatomy, articular: ArticularModel | None = None, *,
             head_resolution_m: float = HEAD_RESOLUTION_M, dissipation_s_per_m: float = DISSIPATION_S_PER_M,
             vtk: dict[str, bytes] | None = None) -> str:
    """SDFormat 1.9 text of the model of an anatomy and its articular geometry.

    Parameters
    ----------
    anatomy : Anatomy
    articular : the articular model (default ``build_articular`` of the anatomy with intact parameters)
    head_resolution_m : m, resolution hint of the rigid head sphere
    dissipation_s_per_m : s/m, Hunt-Crossley dissipation of the three contact geometries
    vtk : {mesh name: VTK file bytes} of the compliant meshes (default: written from ``articular``)

    Returns
    -------
    str
        The model file; its meshes are ``meshes/<name>`` beside it (see the module docstring).
    """
    art = articular or build_articular(anatomy.glenoid, anatomy.head_radius_m)
    vtk = vtk if vtk is not None else _vtk_bytes(art)
    reg = anatomy.registration
    R_h, R_s = reg.R_JH_mesh, reg.R_J_scapula_mesh
    X_H_mesh = _pose(R_h, -R_h @ reg.p_mesh_head_center)
    X_J_mesh = _pose(R_s, -R_s @ reg.p_scapula_mesh_joint_center)
    ix, iy, iz = HUMERUS_INERTIA_KGM2
    p = art.params
    sources = {b: (Path(getattr(anatomy, b).source).name, getattr(anatomy, b).sha256) for b in _BONES}
    warp_note = ("" if not _warped(anatomy) else
                 f",\n             warped as the anatomy warps it (thin-plate spline onto the Table 3 origins and the "
                 f"articular glenoid,\n             shoulder_drake.anatomy.warp; largest vertex displacement "
                 f"{reg.scapula_warp_max_m * 1e3:.2f} mm)")
    socket = _compliant(
        art, art.cartilage, vtk[CARTILAGE], art.cartilage_modulus_Pa, p.cartilage_E_Pa,
        f"Glenoid cartilage: the shell between the socket sphere (head radius + {p.mismatch_m * 1e3:g} mm\n"
        f"             conformity mismatch) and {p.cartilage_thickness_m * 1e3:g} mm behind it, bounded by the "
        f"glenoid rim, {p.layers} layers", dissipation_s_per_m)
    if art.labrum is not None:
        socket += _compliant(
            art, art.labrum, vtk[LABRUM], art.labrum_modulus_Pa, p.labrum_E_Pa,
            f"Labrum: a band {p.labrum_width_m * 1e3:g} mm wide beyond the rim, {p.labrum_thickness_m * 1e3:g} mm "
            f"thick, its face rising\n             {p.labrum_height_m * 1e3:g} mm towards the head at its outer edge",
            dissipation_s_per_m)
    else:
        socket += "      <!-- No labrum (removed in this model's articular parameters). -->\n"
    R_JG = np.column_stack([art.normal, art.anterior, art.superior])
    if not np.allclose(R_JG.T @ R_JG, np.eye(3), atol=1e-9) or np.linalg.det(R_JG) < 0:
        raise ModelError(f"the glenoid frame (normal, anterior, superior) of anatomy {anatomy.identifier} is not a "
                         f"right-handed orthonormal frame: {R_JG.tolist()}.")
    turned = " (turned by this model's version / inclination)" if p.version_rad or p.inclination_rad else ""
    hint = f"{'the default ' if head_resolution_m == HEAD_RESOLUTION_M else ''}{head_resolution_m * 1e3:g} mm"
    i = " " * 10
    return f"""<?xml version="1.0"?>
<!-- Generated by shoulder_drake.anatomy.sdf_model from anatomy {anatomy.identifier}; do not edit by hand.
     Articular parameters: {_parameters_note(p)}.
     The joint is hydroelastic contact (SPEC §5): the humeral head a rigid sphere, the glenoid cartilage
     and the labrum compliant tetrahedral meshes.  Any MultibodyPlant uses it with its default contact
     model; shoulder_drake's own plant sets kHydroelastic, polygonal contact surfaces and gravity off. -->
<sdf version="1.9" xmlns:drake="http://drake.mit.edu">
  <model name="shoulder">
    <!-- Frame J (SPEC §1): origin at the humeral head sphere centre, X lateral, Y anterior, Z superior. -->
    <link name="scapula">
      <!-- Welded, so its inertia never enters the dynamics; a nominal 0.5 kg point mass. -->
      <inertial><mass>0.5</mass><inertia><ixx>1e-4</ixx><iyy>1e-4</iyy><izz>1e-4</izz>
        <ixy>0</ixy><ixz>0</ixz><iyz>0</iyz></inertia></inertial>
      <visual name="scapula_visual">
        <!-- Mesh frame -> J: rotation fitted to the thesis Table 3 origins (scapula RMS
             {reg.scapula_rms_m * 1e3:.2f} mm) about the source model's glenohumeral centre
             {np.array2string(reg.p_scapula_mesh_joint_center, precision=5, separator=', ')} m (MyoArm scapphant).
             meshes/scapula.obj: {sources['scapula'][0]} as OBJ (source SHA-256 {sources['scapula'][1]}){warp_note}. -->
        <pose>{X_J_mesh}</pose>
        <geometry><mesh><uri>meshes/scapula.obj</uri></mesh></geometry>
        <material><diffuse>0.85 0.82 0.75 1</diffuse></material>
      </visual>
{socket}    </link>
    <joint name="scapula_weld" type="fixed">
      <parent>world</parent>
      <child>scapula</child>
    </joint>
    <!-- Frame G, the socket{turned}: origin at the articular centre on the head sphere,
         x the glenoid normal (out of the socket, through the head centre), y anterior, z superior
         (SPEC §5; shoulder_drake.anatomy.glenoid).  A force on the humerus along -x compresses the joint. -->
    <frame name="{GLENOID_FRAME}" attached_to="scapula">
      <pose>{_pose(R_JG, -art.head_radius_m * art.normal)}</pose>
    </frame>
    <!-- No joint: Drake gives the humerus a free 6-DOF (quaternion floating) joint. -->
    <link name="humerus">
      <inertial>
        <!-- {HUMERUS_MASS_KG} kg (MoBL-ARMS humerus, Holzbaur et al. 2005); rod of 0.3 m along -Z. -->
        <pose>{' '.join(str(v) for v in HUMERUS_COM_M)} 0 0 0</pose>
        <mass>{HUMERUS_MASS_KG}</mass>
        <inertia><ixx>{ix}</ixx><iyy>{iy}</iyy><izz>{iz}</izz><ixy>0</ixy><ixz>0</ixz><iyz>0</iyz></inertia>
      </inertial>
      <visual name="humerus_visual">
        <!-- Mesh frame -> H: head centre {np.array2string(reg.p_mesh_head_center, precision=5, separator=', ')} m
             (sphere fit, radius {anatomy.head_radius_m * 1e3:.2f} mm) to the origin, rotation fitted to
             the Table 3 insertions (humerus RMS {reg.humerus_rms_m * 1e3:.2f} mm). Meshes are not scaled;
             the table points are (factor {reg.scale:.4f}).
             meshes/humerus.obj: {sources['humerus'][0]} as OBJ (source SHA-256 {sources['humerus'][1]}). -->
        <pose>{X_H_mesh}</pose>
        <geometry><mesh><uri>meshes/humerus.obj</uri></mesh></geometry>
        <material><diffuse>0.75 0.80 0.88 1</diffuse></material>
      </visual>
      <collision name="{HEAD}">
        <!-- The fitted head sphere (thesis Equ. 3, SPEC §1), radius {art.head_radius_m * 1e3:.2f} mm about H's origin,
             rigid: rigid head against compliant glenoid was within 0.5 % of compliant against compliant
             and twice as fast (shoulder_drake.contact.plant). -->
        <geometry><sphere><radius>{art.head_radius_m!r}</radius></sphere></geometry>
        <drake:proximity_properties>
          <drake:rigid_hydroelastic/>
          <!-- No hydroelastic modulus: a rigid hydroelastic geometry has none. -->
          <!-- m: resolution hint of Drake's tessellation of the sphere, {hint}; the contact
               surface is that mesh clipped by the cartilage, so it sets the cost of a contact evaluation. -->
          <drake:mesh_resolution_hint>{head_resolution_m!r}</drake:mesh_resolution_hint>
{_contact_material(dissipation_s_per_m, i)}
        </drake:proximity_properties>
      </collision>
    </link>
  </model>
</sdf>
"""


def _vtk_bytes(art: ArticularModel) -> dict[str, bytes]:
    meshes = [m for m in (art.cartilage, art.labrum) if m is not None]
    with tempfile.TemporaryDirectory(prefix="shoulder_drake_vtk_") as tmp:
        return {m.name: m.write_vtk(Path(tmp) / f"{m.name}.vtk").read_bytes() for m in meshes}


@dataclass(frozen=True, kw_only=True, eq=False, repr=False)
class ModelPackage:
    """A model package in memory (use :func:`model_package`); :meth:`write` puts it in a folder.

    anatomy, articular : what it was generated from
    head_resolution_m, dissipation_s_per_m : the build options written into it (m; s/m)
    sdf : the model file's text
    key : content key of the package (the model file pins every mesh by a SHA-256)
    texts : {relative path: bytes} of every file but the OBJ meshes (converted when written)
    """
    anatomy: Anatomy
    articular: ArticularModel
    head_resolution_m: float
    dissipation_s_per_m: float
    sdf: str
    key: str
    texts: dict[str, bytes] = field(repr=False)
    __repr__ = summary_repr

    @property
    def files(self) -> tuple[str, ...]:
        """Relative paths of the package's files."""
        return tuple(self.texts) + tuple(f"meshes/{b}.obj" for b in _BONES)

    def write_file(self, relative: str, path: Path) -> Path:
        """Write the package's file ``relative`` (one of :attr:`files`) to ``path``."""
        if relative in self.texts:
            path.write_bytes(self.texts[relative])
            return path
        bone = relative.removeprefix("meshes/").removesuffix(".obj")
        if relative not in self.files or bone not in _BONES:
            raise InputError(f"relative must be one of {list(self.files)}, given {relative!r}.")
        path.write_bytes(_obj_bytes(self.anatomy, bone))
        return path

    def write(self, folder: str | Path) -> list[Path]:
        """Write every file into ``folder`` (created); returns the paths written.

        A file already there with the same content is left as it is (so the
        package of the defaults can be written onto the repository's ``sdf/``,
        whose README and licence are the sources of the copies).
        """
        folder = Path(folder)
        out = []
        for rel in self.files:
            path = folder / rel
            path.parent.mkdir(parents=True, exist_ok=True)
            if rel in self.texts and path.is_file() and path.read_bytes() == self.texts[rel]:
                out.append(path)
                continue
            out.append(self.write_file(rel, path))
        return out

    def is_in(self, folder: str | Path) -> bool:
        """``folder`` holds this package's model file and ``package.xml`` (meshes pinned by the model file)."""
        folder = Path(folder)
        try:
            return all((folder / rel).read_bytes() == self.texts[rel] for rel in (MODEL_FILE, "package.xml"))
        except OSError:
            return False


def model_package(anatomy: Anatomy, params: ArticularParameters | None = None, *,
                  articular: ArticularModel | None = None, head_resolution_m: float = HEAD_RESOLUTION_M,
                  dissipation_s_per_m: float = DISSIPATION_S_PER_M) -> ModelPackage:
    """The model package of an anatomy, articular parameters and build options (in memory).

    Parameters
    ----------
    anatomy : Anatomy
    params : articular geometry and material (default :class:`ArticularParameters`, intact)
    articular : an articular model already built from ``anatomy`` and ``params`` (saves building it again)
    head_resolution_m : m, > 0, resolution hint of the rigid head sphere
    dissipation_s_per_m : s/m, >= 0, Hunt-Crossley dissipation

    Returns
    -------
    ModelPackage
    """
    head_resolution_m = positive("head_resolution_m", head_resolution_m)
    dissipation_s_per_m = finite_scalar("dissipation_s_per_m", dissipation_s_per_m)
    if dissipation_s_per_m < 0:
        raise InputError(f"dissipation_s_per_m must be >= 0, given {dissipation_s_per_m:g}.")
    art = articular if articular is not None else build_articular(anatomy.glenoid, anatomy.head_radius_m, params)
    if params is not None and art.params != params:
        raise InputError(f"articular was built from {art.params!r}, not from params {params!r}.")
    vtk = _vtk_bytes(art)
    sdf = sdf_text(anatomy, art, head_resolution_m=head_resolution_m, dissipation_s_per_m=dissipation_s_per_m,
                   vtk=vtk)
    packaged = {b: _is_packaged(anatomy, b) for b in _BONES}
    texts = {"package.xml": package_xml().encode(), MODEL_FILE: sdf.encode()}
    texts.update({f"meshes/{name}.vtk": data for name, data in vtk.items()})
    if all(packaged.values()):
        texts[_MESHES_README] = (sdf_dir() / _MESHES_README).read_bytes()
    else:
        texts[_MESHES_README] = _custom_readme(anatomy, packaged).encode()
    if any(packaged.values()):
        texts[_LICENCE] = (sdf_dir() / _LICENCE).read_bytes()
    from .._cache import content_key

    key = content_key("model-package", *(f"{k}:{_sha256(v)}" for k, v in sorted(texts.items())))
    return ModelPackage(anatomy=anatomy, articular=art, head_resolution_m=head_resolution_m,
                        dissipation_s_per_m=dissipation_s_per_m, sdf=sdf, key=key, texts=texts)


def write_model(folder: str | Path | None = None) -> list[Path]:
    """Write the package of the default anatomy with intact parameters (default: the repository's ``sdf/``)."""
    return model_package(load_anatomy()).write(Path(folder) if folder is not None else sdf_dir())


__all__ = ["ModelPackage", "model_package", "sdf_text", "package_xml", "write_model", "PACKAGE_NAME", "MODEL_FILE",
           "HEAD_RESOLUTION_M", "DISSIPATION_S_PER_M", "HEAD", "CARTILAGE", "LABRUM", "GLENOID_FRAME",
           "HUMERUS_MASS_KG", "HUMERUS_COM_M", "HUMERUS_INERTIA_KGM2"]
