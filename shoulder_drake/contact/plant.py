"""The joint-contact MultibodyPlant, parsed from the SDFormat model of the joint.

Scapula welded (frame J), humerus free (frame H).  Everything the contact
needs is in the model file (:mod:`shoulder_drake.anatomy.sdf_model`): the
humeral head as a rigid hydroelastic sphere (the fitted head sphere)
against the compliant glenoid cartilage and labrum tetrahedral meshes,
their moduli, resolution hints, friction (none) and dissipation; the
prototype found rigid-head/compliant-glenoid within 0.5 % of
compliant/compliant and twice as fast.  This module registers no geometry:
it parses the model and sets what belongs to the plant, not the model --
hydroelastic contact only, polygonal contact surfaces, gravity off (static
work), margin 0 -- and a continuous plant (time step 0) unless asked:
contact forces are read from the contact-results port at a configuration.

The model parsed is the repository's ``sdf/`` when it is the model asked
for (the default anatomy with intact parameters and default options);
any other (a what-if, another anatomy, other build options) is a complete
model package written once into the cache (``models/<key>/``, the key a
content hash of the package) through :func:`shoulder_drake._cache.ensure_file`:
concurrent runs share it and never see a file half written.  A plant
pickles by its recipe (anatomy, articular parameters, build options) and
is rebuilt on unpickling, which is how it reaches spawned worker processes;
the pose in its context is not kept.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .. import _cache
from .._checks import finite_scalar, positive
from .._log import get_logger
from .._repr import summary_repr
from ..anatomy.articular import ArticularModel, ArticularParameters, build_articular
from ..anatomy.model import Anatomy
from ..anatomy.sdf_model import (
    CARTILAGE, DISSIPATION_S_PER_M, HEAD, HEAD_RESOLUTION_M, LABRUM, MODEL_FILE, PACKAGE_NAME, ModelPackage,
    model_package,
)
from ..errors import InputError, ModelError
from ..resources import sdf_dir

if TYPE_CHECKING:
    from pydrake.geometry import SceneGraphInspector
    from pydrake.multibody.plant import MultibodyPlant
    from pydrake.multibody.tree import RigidBody
    from pydrake.systems.framework import Context, Diagram

    from ..anatomy.glenoid import Glenoid

log = get_logger(__name__)


@dataclass(frozen=True, kw_only=True, eq=False, repr=False)
class PressureSurface:
    """One contact surface at a pose.

    name : the glenoid part's geometry name (``...::glenoid_cartilage`` or ``...::labrum``)
    vertices_J_m : (n, 3) m, in J
    triangles : (t, 3) int, vertex indices, wound so that the pressure times each triangle's area
        vector sums to the force on the humerus
    pressure_Pa : (n,) Pa, the hydroelastic pressure at the vertices
    """

    name: str
    vertices_J_m: np.ndarray
    triangles: np.ndarray
    pressure_Pa: np.ndarray

    __repr__ = summary_repr


@dataclass(frozen=True, kw_only=True, eq=False, repr=False)
class ContactPlant:
    """A built plant with its diagram, context and articular model (use :func:`build_plant`).

    anatomy, articular : what the plant was built from
    diagram, plant, context, plant_context : the Drake system and its (root, plant) contexts
    humerus : the free body; inspector : the scene graph's model inspector (geometry names, frames)
    model_dir : the model package the plant was parsed from (``model_dir / "shoulder.sdf"``)
    head_resolution_m, time_step, dissipation_s_per_m, polygons : the build options
        (see :func:`build_plant`), kept so the plant can be rebuilt (pickling)
    """

    anatomy: Anatomy
    articular: ArticularModel
    diagram: Diagram
    plant: MultibodyPlant
    context: Context
    plant_context: Context
    humerus: RigidBody
    inspector: SceneGraphInspector
    model_dir: Path
    head_resolution_m: float
    time_step: float
    dissipation_s_per_m: float
    polygons: bool

    __repr__ = summary_repr

    def __reduce__(self):
        # Drake's systems and contexts do not pickle: rebuild from the recipe.
        return (_rebuild, (self.anatomy, self.articular.params, self.head_resolution_m, self.time_step,
                           self.dissipation_s_per_m, self.polygons))

    @property
    def cache_key(self) -> str:
        """Content key of what this plant's contact forces depend on (for cached tables built on it)."""
        return _cache.content_key("contact-plant", self.anatomy.identifier, self.articular.params.key(),
                                  self.head_resolution_m, self.time_step, self.dissipation_s_per_m, self.polygons)

    @property
    def socket_glenoid(self) -> Glenoid:
        """The anatomy's glenoid turned with the articular model's socket (version / inclination what-ifs).

        ``anatomy.glenoid`` itself when the socket is not turned; otherwise
        ``anatomy.glenoid.rotated(R)`` with R the rotation (about the head
        centre) that takes the intact glenoid frame to the articular one.
        """
        g0 = self.anatomy.glenoid
        R_turn = self.articular.glenoid_frame().T @ np.array([g0.normal, g0.superior, g0.anterior])
        return g0 if np.allclose(R_turn, np.eye(3), atol=1e-12) else g0.rotated(R_turn)

    def set_pose(self, R_JH: np.ndarray, p_J: np.ndarray) -> None:
        """Humerus orientation (3, 3) and head-centre position (3,) m in J."""
        from pydrake.math import RigidTransform, RotationMatrix

        self.plant.SetFreeBodyPose(self.plant_context, self.humerus,
                                   RigidTransform(RotationMatrix(np.asarray(R_JH, float)), np.asarray(p_J, float)))

    def contact(self):
        """(force on the humerus in J (3,), N; list of hydroelastic contact infos)."""
        results = self.plant.get_contact_results_output_port().Eval(self.plant_context)
        F = np.zeros(3)
        infos = []
        for i in range(results.num_hydroelastic_contacts()):
            info = results.hydroelastic_contact_info(i)
            # F_Ac_W is the force on the body of the surface's geometry M; flip it
            # when M is the scapula so F is always the force on the humerus.
            F += self.force_sign(info) * np.asarray(info.F_Ac_W().translational())
            infos.append(info)
        return F, infos

    def pressure_surfaces(self) -> list[PressureSurface]:
        """The hydroelastic contact surfaces at the current pose, triangulated, with their pressure."""
        from pydrake.geometry import HydroelasticContactRepresentation

        _, infos = self.contact()
        out = []
        for info in infos:
            cs = info.contact_surface()
            if cs.representation() == HydroelasticContactRepresentation.kTriangle:
                mesh, field = cs.tri_mesh_W(), cs.tri_e_MN()
                tris = np.array([[mesh.element(i).vertex(k) for k in range(3)] for i in range(mesh.num_elements())])
            else:
                mesh, field = cs.poly_mesh_W(), cs.poly_e_MN()
                data, tris, i = np.asarray(mesh.face_data(), int), [], 0
                while i < len(data):  # [n, v0 .. v(n-1)] per polygon: fan-triangulate
                    n = data[i]
                    v = data[i + 1:i + 1 + n]
                    tris.extend((v[0], v[k], v[k + 1]) for k in range(1, n - 1))
                    i += n + 1
                tris = np.array(tris, int).reshape(-1, 3)
            V = np.array([np.asarray(mesh.vertex(v)) for v in range(mesh.num_vertices())]).reshape(-1, 3)
            pr = np.array([field.EvaluateAtVertex(v) for v in range(mesh.num_vertices())])
            on_humerus = self.force_sign(info) > 0
            name = self.inspector.GetName(cs.id_N() if on_humerus else cs.id_M())
            if not on_humerus:  # Drake winds the surface for the force on M's body: turn it to the humerus's
                tris = tris[:, [0, 2, 1]]
            out.append(PressureSurface(name=name, vertices_J_m=V, triangles=tris, pressure_Pa=pr))
        return out

    def force_sign(self, info) -> float:
        """+1 when a contact info's geometry M is on the humerus, else -1 (its wrench is on the scapula)."""
        frame_M = self.inspector.GetFrameId(info.contact_surface().id_M())
        body_M = self.plant.GetBodyFromFrameId(frame_M)
        return 1.0 if body_M.index() == self.humerus.index() else -1.0


def _rebuild(anatomy: Anatomy, params: ArticularParameters, head_resolution_m: float, time_step: float,
             dissipation_s_per_m: float, polygons: bool) -> ContactPlant:
    return build_plant(anatomy, params, head_resolution_m=head_resolution_m, time_step=time_step,
                       dissipation_s_per_m=dissipation_s_per_m, polygons=polygons)


def model_folder(model: ModelPackage) -> Path:
    """The folder of a model package, for Drake to parse.

    The repository's ``sdf/`` when it holds this model; otherwise a cache
    folder ``models/<key>/`` written once, file by file, through
    :func:`shoulder_drake._cache.ensure_file` (a valid file is never
    rewritten; a damaged one is rebuilt).
    """
    shipped = sdf_dir()
    if model.is_in(shipped):
        return shipped
    rel = f"models/{model.key}"
    paths = [_cache.ensure_file(f"{rel}/{name}", lambda tmp, name=name: model.write_file(name, tmp))
             for name in model.files]
    folder = paths[0].parent
    if all(p == folder / name for p, name in zip(paths, model.files)):
        return folder
    # Files split between the cache and the private fallback of an unwritable cache: the model's
    # relative mesh paths need them in one folder, so this run gets a whole copy of its own.
    import tempfile

    tmp = Path(tempfile.mkdtemp(prefix=f"shoulder_drake_model_{model.key}_"))
    model.write(tmp)
    log.warning("model package %s is only partly in the cache; using a private copy in %s", model.key, tmp)
    return tmp


def import_drake() -> None:
    """Import pydrake and keep its logger following the package's (importing pydrake resets its level).

    Callers that start worker processes import it first: Ctrl-C inside pydrake's import surfaces as an
    ``ImportError``, not an interrupt.
    """
    import pydrake.multibody.plant  # noqa: F401

    from .._log import follow_drake

    follow_drake()


def build_plant(anatomy: Anatomy, params: ArticularParameters | None = None,
                head_resolution_m: float = HEAD_RESOLUTION_M, time_step: float = 0.0,
                dissipation_s_per_m: float = DISSIPATION_S_PER_M, polygons: bool = True) -> ContactPlant:
    """Build the contact plant for an anatomy and articular parameters, parsed from its SDFormat model.

    Parameters
    ----------
    anatomy : Anatomy
    params : articular geometry and material (default :class:`ArticularParameters`)
    head_resolution_m : m, resolution hint of the rigid head sphere's surface mesh
        (Drake tessellates it); the contact surface is the head mesh clipped by
        the cartilage tetrahedra, so this sets the cost of a contact evaluation
    time_step : s; > 0 builds a discrete plant (for damped time-stepping checks)
    dissipation_s_per_m : s/m, Hunt-Crossley dissipation
    polygons : Drake's polygonal contact-surface representation (default) over its triangulated one

    Returns
    -------
    ContactPlant
        Parsed from ``sdf/`` for the default anatomy, intact parameters and
        default ``head_resolution_m`` / ``dissipation_s_per_m``; from a cached
        model package (:func:`model_folder`) otherwise.

    Raises
    ------
    InputError
        A build option that is not a finite number in its range.
    ModelError
        The parsed model lacks a contact geometry the articular model has.
    """
    from pydrake.geometry import HydroelasticContactRepresentation, Role
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, ContactModel
    from pydrake.systems.framework import DiagramBuilder

    import_drake()

    head_resolution_m = positive("head_resolution_m", head_resolution_m)
    time_step = finite_scalar("time_step", time_step)
    dissipation_s_per_m = finite_scalar("dissipation_s_per_m", dissipation_s_per_m)
    if time_step < 0 or dissipation_s_per_m < 0:
        raise InputError(f"time_step and dissipation_s_per_m must be >= 0, given {time_step!r} and "
                         f"{dissipation_s_per_m!r}.")
    art = build_articular(anatomy.glenoid, anatomy.head_radius_m, params)
    model = model_package(anatomy, art.params, articular=art, head_resolution_m=head_resolution_m,
                          dissipation_s_per_m=dissipation_s_per_m)
    folder = model_folder(model)
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step)
    parser = Parser(plant)
    parser.package_map().Add(PACKAGE_NAME, str(folder))
    parser.AddModels(str(folder / MODEL_FILE))
    humerus = plant.GetBodyByName("humerus")
    inspector = scene_graph.model_inspector()
    found = {inspector.GetName(g).split("::")[-1] for g in inspector.GetAllGeometryIds(Role.kProximity)}
    expected = {HEAD, CARTILAGE} | ({LABRUM} if art.labrum is not None else set())
    if found != expected:
        raise ModelError(f"the model {folder / MODEL_FILE} has contact geometries {sorted(found)}; "
                         f"expected {sorted(expected)}.")
    plant.set_contact_model(ContactModel.kHydroelastic)
    # Polygons, not the centroid-split triangles: the same resultant force and
    # area (tested), about 35 % cheaper per evaluation on this surface.
    plant.set_contact_surface_representation(HydroelasticContactRepresentation.kPolygon if polygons
                                             else HydroelasticContactRepresentation.kTriangle)
    plant.mutable_gravity_field().set_gravity_vector(np.zeros(3))
    plant.Finalize()
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    return ContactPlant(anatomy=anatomy, articular=art, diagram=diagram, plant=plant, context=context,
                        plant_context=plant.GetMyContextFromRoot(context), humerus=humerus,
                        inspector=inspector, model_dir=folder, head_resolution_m=head_resolution_m,
                        time_step=time_step, dissipation_s_per_m=dissipation_s_per_m, polygons=bool(polygons))


__all__ = ["ContactPlant", "PressureSurface", "build_plant", "model_folder"]
