"""The SDFormat model is the joint (issue 17).

* ``sdf/`` is current: byte-identical to what the generator writes now.
* Plain Drake (no shoulder_drake code between the file and the plant) parses
  it and registers the three contact geometries with hydroelastic proximity
  properties of the expected type and modulus; Drake's ModelVisualizer shows
  them; the README's "own diagram" example runs as printed.
* ``shoulder-drake export-sdf`` writes a package that parses (``--no-labrum``:
  with no labrum in it).
* The plant parsed from the model gives the code-assembled plant's contact
  force, area and centre of pressure at the main job's poses and its
  stability ratios (the old assembly is kept below, for this test only).
"""

from __future__ import annotations

import csv
import re
from pathlib import Path

import numpy as np
import pytest
from pydrake.geometry import (
    AddCompliantHydroelasticProperties, AddContactMaterial, AddRigidHydroelasticProperties,
    HydroelasticContactRepresentation, Mesh, ProximityProperties, Role, Sphere,
)
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, ContactModel, CoulombFriction
from pydrake.systems.framework import DiagramBuilder

from shoulder_drake.anatomy import sdf_model
from shoulder_drake.anatomy.articular import ArticularParameters, build_articular, foundation_modulus
from shoulder_drake.anatomy.frames import Pose, rot_z
from shoulder_drake.cli import main
from shoulder_drake.contact.equilibrium import solve_equilibrium
from shoulder_drake.contact.plant import ContactPlant, build_plant
from shoulder_drake.contact.stability import stability_ratios

ROOT = Path(__file__).resolve().parent.parent
SDF = ROOT / "sdf"  # the repository's model folder, read directly (not through the package)


def test_committed_package_is_current(anatomy):
    model = sdf_model.model_package(anatomy)
    stale = [rel for rel in model.files if not (SDF / rel).is_file()]
    for rel in model.files:
        if rel not in stale:
            fresh = model.texts[rel] if rel in model.texts else _written(model, rel)
            if (SDF / rel).read_bytes() != fresh:
                stale.append(rel)
    assert not stale, f"sdf/ is stale ({stale}): run python -m shoulder_drake.anatomy.write_sdf"
    assert set(model.files) >= {"package.xml", "shoulder.sdf", "meshes/glenoid_cartilage.vtk", "meshes/labrum.vtk",
                                "meshes/humerus.obj", "meshes/scapula.obj", "meshes/README.md",
                                "meshes/LICENSE-Apache-2.0.txt"}
    # The model file pins each tetrahedral mesh by its SHA-256.
    for name in ("glenoid_cartilage", "labrum"):
        digest = sdf_model._sha256((SDF / "meshes" / f"{name}.vtk").read_bytes())
        assert f"meshes/{name}.vtk: " in model.sdf and digest in model.sdf


def _written(model, rel: str) -> bytes:
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        return model.write_file(rel, Path(tmp) / "f").read_bytes()


def test_staleness_is_detected(anatomy, tmp_path):
    """A package of other parameters differs from sdf/ (so the test above can fail)."""
    other = sdf_model.model_package(anatomy, ArticularParameters(labrum_height_m=1.0e-3))
    assert not other.is_in(SDF) and sdf_model.model_package(anatomy).is_in(SDF)
    assert other.texts["meshes/labrum.vtk"] != (SDF / "meshes" / "labrum.vtk").read_bytes()


def test_every_number_of_the_joint_is_commented():
    """Each contact element's numbers sit under a comment (the house rule for model files)."""
    text = (SDF / "shoulder.sdf").read_text()
    for tag in ("hydroelastic_modulus", "mesh_resolution_hint", "hunt_crossley_dissipation", "mu_dynamic"):
        for m in re.finditer(rf"<drake:{tag}>", text):
            before = text[:m.start()].rstrip()
            assert before.endswith("-->"), f"drake:{tag} at {m.start()} has no comment above it"
    assert "SPEC §5" in text and "T1" in text


def _plain_plant(sdf: Path, time_step: float = 0.0):
    """Plain Drake: a MultibodyPlant and SceneGraph, the file parsed by Parser, nothing else."""
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step)
    Parser(plant).AddModels(str(sdf))
    plant.Finalize()
    diagram = builder.Build()
    return diagram, plant, scene_graph


def _proximity(plant, scene_graph) -> dict:
    inspector = scene_graph.model_inspector()
    out = {}
    for g in inspector.GetAllGeometryIds(Role.kProximity):
        props = inspector.GetProximityProperties(g)
        body = plant.GetBodyFromFrameId(inspector.GetFrameId(g)).name()
        vals = {k: props.GetProperty(grp, k) for grp in props.GetGroupNames() if grp in ("hydroelastic", "material")
                for k in props.GetPropertiesInGroup(grp) if k != "compliance_type"}
        vals["has_compliance_type"] = props.HasProperty("hydroelastic", "compliance_type")
        out[inspector.GetName(g)] = (g, body, inspector.GetShape(g), vals)
    return out


def test_plain_drake_sees_the_hydroelastic_joint(anatomy):
    diagram, plant, scene_graph = _plain_plant(SDF / "shoulder.sdf")
    assert plant.num_positions() == 7 and plant.GetBodyByName("humerus").is_floating_base_body()
    ctx = plant.CreateDefaultContext()
    assert plant.EvalBodyPoseInWorld(ctx, plant.GetBodyByName("humerus")).IsExactlyIdentity()  # H = J at rest
    assert plant.EvalBodyPoseInWorld(ctx, plant.GetBodyByName("scapula")).IsExactlyIdentity()
    geo = _proximity(plant, scene_graph)
    assert set(geo) == {"shoulder::head", "shoulder::glenoid_cartilage", "shoulder::labrum"}
    E_c, E_l = foundation_modulus(10e6, 0.4), foundation_modulus(70e6, 0.4)
    assert E_c == pytest.approx(21.43e6, rel=1e-3) and E_l == pytest.approx(150e6, rel=1e-9)
    _, body, shape, v = geo["shoulder::head"]
    assert body == "humerus" and isinstance(shape, Sphere) and shape.radius() == anatomy.head_radius_m
    assert v["has_compliance_type"] and "hydroelastic_modulus" not in v and v["resolution_hint"] == 2.5e-3
    for name, E in (("shoulder::glenoid_cartilage", E_c), ("shoulder::labrum", E_l)):
        _, body, shape, v = geo[name]
        assert body == "scapula" and isinstance(shape, Mesh) and shape.extension() == ".vtk"
        assert v["has_compliance_type"] and v["hydroelastic_modulus"] == E and v["resolution_hint"] == 2e-3
    for _, _, _, v in geo.values():
        f = v["coulomb_friction"]
        assert f.static_friction() == 0.0 and f.dynamic_friction() == 0.0 and v["hunt_crossley_dissipation"] == 0.0
    # The compliance types (not readable from Python): pressed together, head and cartilage meet in a
    # hydroelastic contact surface whose pressure gradient exists on the compliant side only.
    context = diagram.CreateDefaultContext()
    pc = plant.GetMyMutableContextFromRoot(context)
    n = anatomy.glenoid.normal
    plant.SetFreeBodyPose(pc, plant.GetBodyByName("humerus"), RigidTransform(-1e-4 * n))
    query = plant.get_geometry_query_input_port().Eval(pc)
    surfaces = query.ComputeContactSurfaces(HydroelasticContactRepresentation.kPolygon)
    assert len(surfaces) == 2
    head = geo["shoulder::head"][0]
    for s in surfaces:
        compliant_is_M = s.id_N() == head
        assert {s.id_M(), s.id_N()} & {head}
        assert s.HasGradE_M() == compliant_is_M and s.HasGradE_N() == (not compliant_is_M)


def test_visual_bones_are_the_bones_the_muscles_wrap_over(anatomy):
    """As Drake poses them, the visual meshes are the anatomy's bones: the humerus in H, and the scapula in J
    as the default anatomy warps it (before, the source scapula, up to 13.6 mm from the warped one)."""
    import trimesh

    _, plant, scene_graph = _plain_plant(SDF / "shoulder.sdf")
    inspector = scene_graph.model_inspector()
    assert anatomy.registration.scapula_warp_max_m > 5e-3  # the default warps: the check below means something
    for bone in ("humerus", "scapula"):
        body = plant.GetBodyByName(bone)
        (gid,) = plant.GetVisualGeometriesForBody(body)
        X = inspector.GetPoseInFrame(gid)
        mesh = trimesh.load(SDF / "meshes" / f"{bone}.obj", force="mesh", process=False)
        V = mesh.vertices @ X.rotation().matrix().T + X.translation()
        assert np.abs(V - getattr(anatomy, bone).vertices).max() < 1e-7, bone


def test_model_visualizer_shows_the_proximity_geometry():
    from pydrake.visualization import ModelVisualizer

    viz = ModelVisualizer(browser_new=False)
    scene_graph = viz.parser().scene_graph()
    viz.AddModels(SDF / "shoulder.sdf")  # no package map: the mesh paths are relative
    viz.Finalize()  # builds the diagram and publishes once; no browser, nothing waits
    inspector = scene_graph.model_inspector()
    names = {inspector.GetName(g) for g in inspector.GetAllGeometryIds(Role.kProximity)}
    assert names == {"shoulder::head", "shoulder::glenoid_cartilage", "shoulder::labrum"}
    for g in inspector.GetAllGeometryIds(Role.kProximity):
        props = inspector.GetProximityProperties(g)
        assert props.HasProperty("hydroelastic", "compliance_type")
        assert props.HasProperty("hydroelastic", "hydroelastic_modulus") == ("head" not in inspector.GetName(g))
    meshcat = viz.meshcat()
    # Proximity geometry is drawn on both bodies (the head is the humerus's only one).
    assert meshcat.HasPath("/drake/proximity/shoulder/humerus")
    assert meshcat.HasPath("/drake/proximity/shoulder/scapula")
    viz.Run(loop_once=True)


def _readme_example() -> str:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text[text.index("### Use the model in your own Drake diagram"):]
    return re.search(r"```python\n(.*?)```", section, re.DOTALL).group(1)


def test_readme_own_diagram_example_runs(capsys):
    ns: dict = {}
    exec(compile(_readme_example(), "README.md (own diagram)", "exec"), ns)
    F, n = ns["F_humerus"], ns["X_JG"].rotation().matrix()[:, 0]
    assert F @ n == pytest.approx(200.0, rel=5e-3)  # settled: the contact balances the load
    assert np.linalg.norm(F - (F @ n) * n) < 1.0  # along the glenoid normal (frictionless)
    out = capsys.readouterr().out
    assert "glenoid_cartilage" in out and "labrum" in out and "contact force on the humerus" in out


def test_export_sdf_without_labrum_parses(tmp_path):
    out = tmp_path / "D"
    assert main(["export-sdf", "--out", str(out), "--no-labrum", "--quiet"]) == 0
    assert (out / "package.xml").is_file() and (out / "meshes" / "LICENSE-Apache-2.0.txt").is_file()
    assert not (out / "meshes" / "labrum.vtk").exists() and "labrum.vtk" not in (out / "shoulder.sdf").read_text()
    _, plant, scene_graph = _plain_plant(out / "shoulder.sdf")
    assert set(_proximity(plant, scene_graph)) == {"shoulder::head", "shoulder::glenoid_cartilage"}
    # With the default what-ifs the export is the repository's package.
    full = tmp_path / "E"
    assert main(["export-sdf", "--out", str(full), "--quiet"]) == 0
    written = sorted(p for p in full.rglob("*") if p.is_file() and not p.name.startswith("."))  # not the lock
    assert len(written) == 8
    for f in written:
        assert f.read_bytes() == (SDF / f.relative_to(full)).read_bytes(), f
    # A version what-if turns the socket frame and the meshes.
    turned = tmp_path / "V"
    assert main(["export-sdf", "--out", str(turned), "--glenoid-version-deg", "10", "--quiet"]) == 0
    _, plant, _ = _plain_plant(turned / "shoulder.sdf")
    x = plant.GetFrameByName("glenoid").GetFixedPoseInBodyFrame().rotation().matrix()[:, 0]
    _, plant0, _ = _plain_plant(SDF / "shoulder.sdf")
    x0 = plant0.GetFrameByName("glenoid").GetFixedPoseInBodyFrame().rotation().matrix()[:, 0]
    assert np.allclose(x, rot_z(np.radians(10.0)) @ x0, atol=1e-8)  # version turns the socket about J's z


@pytest.mark.parametrize("argv, match", [(["--out", ""], "--out"), (["--glenoid-version-deg", "60"], "version")])
def test_export_sdf_refuses_bad_input(tmp_path, capsys, argv, match):
    args = ["export-sdf", *argv] if argv[0] == "--out" else ["export-sdf", "--out", str(tmp_path / "D"), *argv]
    assert main(args) == 2
    assert match in capsys.readouterr().err


def test_what_ifs_parse_from_a_cached_package(anatomy, tmp_path, monkeypatch):
    monkeypatch.setenv("SHOULDER_DRAKE_CACHE", str(tmp_path))
    default = build_plant(anatomy)
    assert default.model_dir == SDF.resolve() or default.model_dir == SDF
    gap = build_plant(anatomy, ArticularParameters(labrum_gap_deg=(45.0, 135.0)))
    assert gap.model_dir.parent == tmp_path / "models"
    assert (gap.model_dir / "shoulder.sdf").is_file() and "labrum_gap_deg=(45.0, 135.0)" in \
        (gap.model_dir / "shoulder.sdf").read_text()
    again = build_plant(anatomy, ArticularParameters(labrum_gap_deg=(45.0, 135.0)))
    assert again.model_dir == gap.model_dir
    option = build_plant(anatomy, head_resolution_m=3e-3)  # a build option is a model of its own too
    assert option.model_dir not in (SDF, gap.model_dir) and "0.003" in (option.model_dir / "shoulder.sdf").read_text()


# -- the code-assembled plant, kept only for the comparison below (issue 17) ------------------------------

def _build_plant_in_code(anatomy, folder: Path) -> ContactPlant:
    """The plant as ``build_plant`` assembled it before issue 17: the model's bones and visual meshes
    (its collision elements stripped), then the head sphere, the cartilage and labrum meshes and their
    materials registered in code.  Delete with the test that uses it."""
    art = build_articular(anatomy.glenoid, anatomy.head_radius_m)
    (folder / "meshes").mkdir(parents=True)
    for bone in ("humerus", "scapula"):
        (folder / "meshes" / f"{bone}.obj").write_bytes((SDF / "meshes" / f"{bone}.obj").read_bytes())
    bones_only = re.sub(r"\s*<collision name=.*?</collision>", "", (SDF / "shoulder.sdf").read_text(),
                        flags=re.DOTALL)
    (folder / "shoulder.sdf").write_text(bones_only)
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    Parser(plant).AddModels(str(folder / "shoulder.sdf"))
    scapula, humerus = plant.GetBodyByName("scapula"), plant.GetBodyByName("humerus")
    frictionless = CoulombFriction(0.0, 0.0)
    props = ProximityProperties()
    AddRigidHydroelasticProperties(2.5e-3, props)
    AddContactMaterial(0.0, None, frictionless, props)
    plant.RegisterCollisionGeometry(humerus, RigidTransform(), Sphere(art.head_radius_m), "head", props)
    for mesh, E in ((art.cartilage, art.cartilage_modulus_Pa), (art.labrum, art.labrum_modulus_Pa)):
        cp = ProximityProperties()
        AddCompliantHydroelasticProperties(art.params.spacing_m, E, cp)
        AddContactMaterial(0.0, None, frictionless, cp)
        path = mesh.write_vtk(folder / f"{mesh.name}.vtk")
        plant.RegisterCollisionGeometry(scapula, RigidTransform(), Mesh(str(path)), mesh.name, cp)
    plant.set_contact_model(ContactModel.kHydroelastic)
    plant.set_contact_surface_representation(HydroelasticContactRepresentation.kPolygon)
    plant.mutable_gravity_field().set_gravity_vector(np.zeros(3))
    plant.Finalize()
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    return ContactPlant(anatomy=anatomy, articular=art, diagram=diagram, plant=plant, context=context,
                        plant_context=plant.GetMyContextFromRoot(context), humerus=humerus,
                        inspector=scene_graph.model_inspector(), model_dir=folder, head_resolution_m=2.5e-3,
                        time_step=0.0, dissipation_s_per_m=0.0, polygons=True)


def _main_job_reactions(plant: ContactPlant):
    """(elevation rad, joint reaction in J, N) of the main job's sum-stress2 rows (tests/data reference CSV)."""
    with (ROOT / "tests" / "data" / "main_job_222b331.csv").open(newline="") as fh:
        rows = [r for r in csv.DictReader(line for line in fh if not line.startswith("#"))]
    n, s, a = plant.articular.normal, plant.articular.superior, plant.articular.anterior
    return [(np.radians(float(r["elevation_deg"])),
             -float(r["compression_N"]) * n + float(r["superior_shear_N"]) * s + float(r["anterior_shear_N"]) * a)
            for r in rows if r["method"] == "sum-stress2"]


def _rel(x, y) -> float:
    x, y = np.atleast_1d(np.asarray(x, float)), np.atleast_1d(np.asarray(y, float))
    return float(np.max(np.abs(x - y)) / max(np.max(np.abs(y)), 1e-300))


def test_parsed_plant_matches_the_code_assembled_plant(contact_plant, anatomy, tmp_path):
    old = _build_plant_in_code(anatomy, tmp_path / "old")
    new = contact_plant
    assert new.model_dir.name == "sdf"
    cases = _main_job_reactions(new)
    assert len(cases) == 9
    worst = {"force": 0.0, "area": 0.0, "cop": 0.0}
    for elev, F in cases:
        R = Pose(0.0, elev, 0.0).R_JH
        e_new, e_old = solve_equilibrium(new, R, F), solve_equilibrium(old, R, F)
        assert e_new.status == e_old.status == "converged"
        worst["force"] = max(worst["force"], _rel(e_new.contact_force_J_N, e_old.contact_force_J_N))
        worst["area"] = max(worst["area"], _rel(e_new.contact_area_m2, e_old.contact_area_m2))
        worst["cop"] = max(worst["cop"], _rel(e_new.center_of_pressure_J_m, e_old.center_of_pressure_J_m))
    assert max(worst.values()) <= 1e-6, worst
    # The pressure surfaces at the last seat: same parts, same pressure integral (the force on the humerus).
    integrals = []
    for cp in (new, old):
        cp.set_pose(R, e_new.translation_J_m)
        total = {}
        for ps in cp.pressure_surfaces():
            V, T = ps.vertices_J_m, ps.triangles
            area = 0.5 * np.cross(V[T[:, 1]] - V[T[:, 0]], V[T[:, 2]] - V[T[:, 0]])
            total[ps.name] = (ps.pressure_Pa[T].mean(axis=1)[:, None] * area).sum(axis=0)
        integrals.append(total)
    assert set(integrals[0]) == set(integrals[1]) == {"shoulder::glenoid_cartilage", "shoulder::labrum"}
    for name in integrals[0]:
        worst[f"surface {name}"] = _rel(integrals[0][name], integrals[1][name])
    assert max(worst.values()) <= 1e-6, worst
    r_new, r_old = stability_ratios(new, processes=1), stability_ratios(old, processes=1)
    assert np.max(np.abs(r_new.ratios - r_old.ratios)) <= 1e-4
    print(f"max relative differences {worst}; stability ratios {np.max(np.abs(r_new.ratios - r_old.ratios)):.3g}")


def test_the_comparison_can_fail(contact_plant, anatomy):
    """A plant of another labrum height misses the 1e-6 tolerance at a main-job pose."""
    other = build_plant(anatomy, ArticularParameters(labrum_height_m=1.0e-3))
    elev, F = _main_job_reactions(contact_plant)[5]
    R = Pose(0.0, elev, 0.0).R_JH
    a, b = solve_equilibrium(contact_plant, R, F), solve_equilibrium(other, R, F)
    assert _rel(a.center_of_pressure_J_m, b.center_of_pressure_J_m) > 1e-6 or _rel(a.contact_area_m2,
                                                                                    b.contact_area_m2) > 1e-6
