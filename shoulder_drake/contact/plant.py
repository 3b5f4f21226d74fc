"""The joint-contact MultibodyPlant: ``sdf/shoulder.sdf`` plus generated articular geometry.

Scapula welded (frame J), humerus free (frame H).  Contact pairs: the
humeral head as a rigid hydroelastic sphere (the fitted head sphere) against
the compliant glenoid cartilage and labrum tetrahedral meshes; the
prototype found rigid-head/compliant-glenoid within 0.5 % of
compliant/compliant and twice as fast.  Frictionless, margin 0, gravity
off (static work).  A continuous plant (time step 0): contact forces are
read from the contact-results port at a configuration.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..anatomy.model import Anatomy
from ..resources import find_resource, sdf_dir
from .._cache import write_root as cache_dir
from .articular import ArticularModel, ArticularParameters, build_articular


@dataclass(frozen=True, eq=False)
class PressureSurface:
    """One contact surface: vertices (n, 3) in J, m; triangles (t, 3) int; pressure (n,) Pa; the glenoid part's name."""

    name: str
    vertices_J: np.ndarray
    triangles: np.ndarray
    pressure_Pa: np.ndarray


@dataclass(eq=False)
class ContactPlant:
    """A built plant with its diagram, context and articular model."""

    anatomy: Anatomy
    articular: ArticularModel
    diagram: object
    plant: object
    context: object
    plant_context: object
    humerus: object
    _inspector: object = None
    cache_folder: object = None  # Path of this anatomy x articular model's cached meshes and tables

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
            F += self._sign(info) * np.asarray(info.F_Ac_W().translational())
            infos.append(info)
        return F, infos

    def pressure_surfaces(self) -> list["PressureSurface"]:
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
            name = self._inspector.GetName(cs.id_N() if self._sign(info) > 0 else cs.id_M())
            out.append(PressureSurface(name, V, tris, pr))
        return out

    def _sign(self, info) -> float:
        frame_M = self._inspector.GetFrameId(info.contact_surface().id_M())
        body_M = self.plant.GetBodyFromFrameId(frame_M)
        return 1.0 if body_M.index() == self.humerus.index() else -1.0


def build_plant(anatomy: Anatomy, params: ArticularParameters | None = None,
                head_resolution_m: float = 2.5e-3, time_step: float = 0.0,
                dissipation_s_per_m: float = 0.0, polygons: bool = True) -> ContactPlant:
    """Build the contact plant for an anatomy and articular parameters (meshes cached on disk).

    ``head_resolution_m`` is the resolution hint of the rigid head sphere's
    surface mesh (Drake tessellates it); the contact surface is the head mesh
    clipped by the cartilage tetrahedra, so this sets the cost of a contact
    evaluation.  ``time_step`` > 0 builds a discrete plant (for damped
    time-stepping checks) with Hunt-Crossley ``dissipation_s_per_m``.
    ``polygons`` selects Drake's polygonal contact-surface representation
    (default) over its triangulated one.
    """
    from pydrake.geometry import (
        AddCompliantHydroelasticProperties, AddContactMaterial, AddRigidHydroelasticProperties,
        HydroelasticContactRepresentation, Mesh, ProximityProperties, Sphere,
    )
    from pydrake.math import RigidTransform
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, ContactModel
    from pydrake.systems.framework import DiagramBuilder

    art = build_articular(anatomy.glenoid, anatomy.head_radius_m, params)
    folder = cache_dir() / "articular" / f"{anatomy.identifier.replace('@', '_')}_{art.params.key()}"
    folder.mkdir(parents=True, exist_ok=True)
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step)
    parser = Parser(plant)
    parser.package_map().Add("shoulder_drake", str(sdf_dir()))
    parser.AddModels(str(find_resource("shoulder.sdf")))
    scapula = plant.GetBodyByName("scapula")
    humerus = plant.GetBodyByName("humerus")
    from pydrake.multibody.plant import CoulombFriction

    frictionless = CoulombFriction(0.0, 0.0)
    props = ProximityProperties()
    AddRigidHydroelasticProperties(head_resolution_m, props)
    AddContactMaterial(dissipation_s_per_m, None, frictionless, props)
    plant.RegisterCollisionGeometry(humerus, RigidTransform(), Sphere(art.head_radius_m), "head", props)
    for mesh, E, name in ((art.cartilage, art.cartilage_modulus_Pa, "glenoid_cartilage"),
                          (art.labrum, art.labrum_modulus_Pa, "labrum")):
        if mesh is None:
            continue
        path = mesh.write_vtk(folder / f"{name}.vtk")
        cp = ProximityProperties()
        AddCompliantHydroelasticProperties(art.params.spacing_m, E, cp)
        AddContactMaterial(dissipation_s_per_m, None, frictionless, cp)
        plant.RegisterCollisionGeometry(scapula, RigidTransform(), Mesh(str(path)), name, cp)
    plant.set_contact_model(ContactModel.kHydroelastic)
    # Polygons, not the centroid-split triangles: the same resultant force and
    # area (tested), about 35 % cheaper per evaluation on this surface.
    plant.set_contact_surface_representation(HydroelasticContactRepresentation.kPolygon if polygons
                                             else HydroelasticContactRepresentation.kTriangle)
    plant.mutable_gravity_field().set_gravity_vector(np.zeros(3))
    plant.Finalize()
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyContextFromRoot(context)
    return ContactPlant(anatomy, art, diagram, plant, context, plant_context, humerus, scene_graph.model_inspector(),
                        folder)


__all__ = ["ContactPlant", "PressureSurface", "build_plant"]
