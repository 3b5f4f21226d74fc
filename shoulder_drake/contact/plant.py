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
from ..wrapping.distance import cache_dir
from .articular import ArticularModel, ArticularParameters, build_articular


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

    def _sign(self, info) -> float:
        frame_M = self._inspector.GetFrameId(info.contact_surface().id_M())
        body_M = self.plant.GetBodyFromFrameId(frame_M)
        return 1.0 if body_M.index() == self.humerus.index() else -1.0


def build_plant(anatomy: Anatomy, params: ArticularParameters | None = None,
                head_resolution_m: float = 2.5e-3, time_step: float = 0.0,
                dissipation_s_per_m: float = 0.0) -> ContactPlant:
    """Build the contact plant for an anatomy and articular parameters (meshes cached on disk).

    ``head_resolution_m`` is the resolution hint of the rigid head sphere's
    surface mesh (Drake tessellates it); the contact surface is the head mesh
    clipped by the cartilage tetrahedra, so this sets the cost of a contact
    evaluation.  ``time_step`` > 0 builds a discrete plant (for damped
    time-stepping checks) with Hunt-Crossley ``dissipation_s_per_m``.
    """
    from pydrake.geometry import (
        AddCompliantHydroelasticProperties, AddContactMaterial, AddRigidHydroelasticProperties, Mesh,
        ProximityProperties, Sphere,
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
    plant.mutable_gravity_field().set_gravity_vector(np.zeros(3))
    plant.Finalize()
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyContextFromRoot(context)
    return ContactPlant(anatomy, art, diagram, plant, context, plant_context, humerus, scene_graph.model_inspector())


__all__ = ["ContactPlant", "build_plant"]
