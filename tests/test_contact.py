"""Contact stage (in progress): articular meshes and the hydroelastic plant."""

from __future__ import annotations

import numpy as np
import pytest

from shoulder_drake.contact import ArticularParameters, build_articular, foundation_modulus


def test_foundation_modulus():
    assert foundation_modulus(10e6, 0.4) == pytest.approx(10e6 * 0.6 / (1.4 * 0.2))
    assert foundation_modulus(1.0, 0.0) == pytest.approx(1.0)


def test_articular_meshes_are_valid(anatomy):
    m = build_articular(anatomy.glenoid, anatomy.head_radius_m)
    for mesh, t in ((m.cartilage, m.params.cartilage_thickness_m), (m.labrum, m.params.labrum_thickness_m)):
        V, T = mesh.vertices, mesh.tets
        a, b, c, d = (V[T[:, k]] for k in range(4))
        assert (np.einsum("ij,ij->i", np.cross(b - a, c - a), d - a) > 0).all()
        r = np.linalg.norm(V - m.socket_center_m, axis=1)
        assert r.min() == pytest.approx(m.socket_radius_m - (m.params.labrum_height_m if mesh is m.labrum else 0),
                                        abs=1e-9)
        assert r.max() == pytest.approx(m.socket_radius_m + t, abs=1e-9)
        assert len(np.unique(np.round(r, 9))) >= 3  # interior layers exist
    # The articular surface touches the head at the glenoid centre only (conformity mismatch).
    assert np.linalg.norm(m.socket_center_m + m.socket_radius_m * -m.normal) == pytest.approx(anatomy.head_radius_m)


def test_no_labrum_and_defect_remove_material(anatomy):
    full = build_articular(anatomy.glenoid, anatomy.head_radius_m)
    assert build_articular(anatomy.glenoid, anatomy.head_radius_m, ArticularParameters(labrum=False)).labrum is None
    gap = build_articular(anatomy.glenoid, anatomy.head_radius_m, ArticularParameters(labrum_gap_deg=(45, 135)))
    assert len(gap.labrum.tets) < len(full.labrum.tets)
    defect = build_articular(anatomy.glenoid, anatomy.head_radius_m,
                             ArticularParameters(defect_half_width_deg=30, defect_depth_m=4e-3))
    assert len(defect.cartilage.tets) < len(full.cartilage.tets)


def test_plant_contact_force_pushes_the_head_out(anatomy):
    pytest.importorskip("pydrake")
    from shoulder_drake.contact.plant import build_plant

    cp = build_plant(anatomy)
    n = cp.articular.normal
    forces = []
    for depth in (0.02e-3, 0.05e-3, 0.1e-3):
        cp.set_pose(np.eye(3), -depth * n)
        F, _ = cp.contact()
        forces.append(F @ n)
        assert np.linalg.norm(F - (F @ n) * n) < 0.35 * (F @ n)  # mostly along the normal
    assert 0 < forces[0] < forces[1] < forces[2]
    cp.set_pose(np.eye(3), 2e-3 * n)  # pulled off the glenoid
    F, infos = cp.contact()
    assert np.allclose(F, 0.0) and not infos


@pytest.fixture(scope="module")
def plant(anatomy):
    pytest.importorskip("pydrake")
    from shoulder_drake.contact.plant import build_plant

    return build_plant(anatomy)


def test_equilibrium_balances_the_load(plant):
    from shoulder_drake.contact.equilibrium import solve_equilibrium

    n, s = plant.articular.normal, plant.articular.superior
    F = -400 * n + 60 * s
    e = solve_equilibrium(plant, np.eye(3), F)
    assert e.status == "converged"
    assert e.residual_N <= 1e-3 * np.linalg.norm(F) + 1e-9
    assert np.allclose(e.contact_force_J, -F, atol=0.5)
    assert e.translation_mm[0] > 0  # a superior shear moves the head superiorly
    assert e.contact_area_m2 > 0 and e.peak_pressure_Pa >= e.mean_pressure_Pa > 0
    warm = solve_equilibrium(plant, np.eye(3), F * 1.01, p0=e.translation_J, J0=e.jacobian)
    assert warm.status == "converged" and warm.evaluations < e.evaluations


def test_equilibrium_failures_are_explicit(plant):
    from shoulder_drake.contact.equilibrium import solve_equilibrium

    n, a = plant.articular.normal, plant.articular.anterior
    assert solve_equilibrium(plant, np.eye(3), 50 * n).status == "no_contact"  # pulls the head away
    e = solve_equilibrium(plant, np.eye(3), -50 * n + 60 * a)  # shear/compression 1.2: beyond any ratio
    assert e.status in ("dislocated", "not_converged")


def test_stability_ratios_in_the_reference_bands(anatomy, plant):
    from shoulder_drake.contact.articular import ArticularParameters
    from shoulder_drake.contact.plant import build_plant
    from shoulder_drake.contact.stability import stability_ratios

    main4 = (0, 90, 180, 270)  # superior, anterior, inferior, posterior
    r = stability_ratios(plant, angles_deg=main4, processes=2)
    sup, ant, inf, post = r.ratios
    assert 0.30 <= ant <= 0.40 and 0.30 <= post <= 0.40
    assert min(sup, inf) > max(ant, post) and max(sup, inf) <= 0.65
    bare = stability_ratios(build_plant(anatomy, ArticularParameters(labrum=False)), angles_deg=main4,
                            processes=2)
    drop = 1 - bare.ratios / r.ratios
    assert np.all((drop >= 0.14) & (drop <= 0.31)), drop


def test_anterior_defects_lower_anterior_stability(anatomy, plant):
    from shoulder_drake.contact.articular import ArticularParameters
    from shoulder_drake.contact.plant import build_plant
    from shoulder_drake.contact.stability import displacement_ratio

    intact = displacement_ratio(plant, np.pi / 2)[0]
    gap = displacement_ratio(build_plant(anatomy, ArticularParameters(labrum_gap_deg=(45, 135))), np.pi / 2)[0]
    bone = displacement_ratio(build_plant(anatomy, ArticularParameters(defect_half_width_deg=35,
                                                                       defect_depth_m=4e-3)), np.pi / 2)[0]
    assert gap < intact - 0.02 and bone < intact - 0.02


@pytest.mark.slow
def test_force_and_displacement_protocols_agree(plant):
    from shoulder_drake.contact.stability import displacement_ratio, force_ratio

    for angle in (0.0, np.pi / 2):
        assert force_ratio(plant, angle) == pytest.approx(displacement_ratio(plant, angle)[0], abs=0.03)


def test_version_and_inclination_what_ifs(anatomy, plant):
    """Turning the socket under a fixed load: anteversion lowers anterior stability, superior tilt superior."""
    from shoulder_drake.contact.articular import ArticularParameters
    from shoulder_drake.contact.plant import build_plant
    from shoulder_drake.contact.stability import displacement_ratio

    fr = (plant.articular.normal, plant.articular.superior, plant.articular.anterior)
    ant0 = displacement_ratio(plant, np.pi / 2, frame=fr)[0]
    post0 = displacement_ratio(plant, 3 * np.pi / 2, frame=fr)[0]
    ante = build_plant(anatomy, ArticularParameters(version_rad=np.radians(10)))
    assert displacement_ratio(ante, np.pi / 2, frame=fr)[0] < ant0 - 0.05
    assert displacement_ratio(ante, 3 * np.pi / 2, frame=fr)[0] > post0 + 0.05
    sup0 = displacement_ratio(plant, 0.0, frame=fr)[0]
    tilted = build_plant(anatomy, ArticularParameters(inclination_rad=np.radians(10)))
    assert displacement_ratio(tilted, 0.0, frame=fr)[0] < sup0 - 0.05


def test_damped_simulation_stays_at_the_equilibrium(anatomy, plant):
    from pydrake.multibody.math import SpatialForce
    from pydrake.multibody.plant import ExternallyAppliedSpatialForce
    from pydrake.systems.analysis import Simulator

    from shoulder_drake.contact.equilibrium import solve_equilibrium
    from shoulder_drake.contact.plant import build_plant

    n, s = plant.articular.normal, plant.articular.superior
    F = -400 * n + 60 * s
    e = solve_equilibrium(plant, np.eye(3), F)
    dp = build_plant(anatomy, time_step=2e-4, dissipation_s_per_m=50.0)
    f = ExternallyAppliedSpatialForce()
    f.body_index = dp.humerus.index()
    f.p_BoBq_B = np.zeros(3)
    f.F_Bq_W = SpatialForce(np.zeros(3), F)
    dp.plant.get_applied_spatial_force_input_port().FixValue(dp.plant_context, [f])
    dp.set_pose(np.eye(3), e.translation_J)
    sim = Simulator(dp.diagram, dp.context)
    worst = 0.0
    for t in np.linspace(0.005, 0.06, 12):  # ~18 periods of the head on its cartilage
        sim.AdvanceTo(t)
        p = dp.plant.EvalBodyPoseInWorld(dp.plant_context, dp.humerus).translation()
        worst = max(worst, float(np.linalg.norm(p - e.translation_J)))
    assert worst < 5e-5


def test_contact_limits_drive_the_forces_criterion(anatomy, plant):
    import shoulder_drake as sd
    from shoulder_drake.contact.stability import contact_criterion
    from shoulder_drake.forces import ForceProblem, arm_weight, solve_qp

    crit = contact_criterion(plant)
    assert len(crit.limits) == 8 and crit.name.startswith("ratio")
    paths = sd.wrap(anatomy, sd.Pose.from_degrees(0, 40, 0))
    s = solve_qp(ForceProblem.from_paths(anatomy, paths, arm_weight(paths.pose)), "sum-stress2", crit)
    assert s.status == "optimal" and s.stable and s.stability_ratio <= s.stability_limit + 1e-9


def test_free_rotation_equilibrium(anatomy, plant):
    import shoulder_drake as sd
    from shoulder_drake.contact.equilibrium import MuscleMomentModel, solve_equilibrium, solve_equilibrium_free
    from shoulder_drake.forces import ForceProblem, arm_weight, solve_qp

    pose = sd.Pose.from_degrees(0, 20, 0)
    paths = sd.wrap(anatomy, pose)
    load = arm_weight(pose)
    sol = solve_qp(ForceProblem.from_paths(anatomy, paths, load), "sum-stress2")
    model = MuscleMomentModel.from_solution(paths, sol, load, pose)
    assert np.allclose(model.force(np.eye(3)), sol.joint_reaction_J)
    assert np.linalg.norm(model.moment(np.eye(3))) < 1e-6  # balanced by the forces stage
    fixed = solve_equilibrium(plant, pose.R_JH, sol.joint_reaction_J)
    free = solve_equilibrium_free(plant, pose.R_JH, model)
    assert free.status == "converged" and free.residual_moment_Nm < 0.02
    assert np.linalg.norm(free.translation_J - fixed.translation_J) < 1e-4
    assert 0 < np.degrees(np.linalg.norm(free.rotation_rad)) < 3.0
    assert free.contact_area_m2 > 0 and free.peak_pressure_Pa > 0


def test_pressure_surfaces_integrate_to_the_contact_force(plant):
    # Physical identity: the pressure field over the contact surfaces (vertex
    # values averaged per triangle, times the triangle's area vector) is the
    # contact force Drake reports.
    a = plant.articular
    plant.set_pose(np.eye(3), -1.0e-4 * a.normal + 4e-4 * a.superior)
    F, _ = plant.contact()
    surfaces = plant.pressure_surfaces()
    assert {s.name.split("::")[-1] for s in surfaces} == {"glenoid_cartilage", "labrum"}
    total = np.zeros(3)
    for s in surfaces:
        V, T, p = s.vertices_J, s.triangles, s.pressure_Pa
        assert np.all(p >= -1e-6) and T.min() >= 0 and T.max() < len(V)
        area_vectors = 0.5 * np.cross(V[T[:, 1]] - V[T[:, 0]], V[T[:, 2]] - V[T[:, 0]])
        total += (p[T].mean(axis=1)[:, None] * area_vectors).sum(axis=0)
    assert np.linalg.norm(total - F) <= 0.01 * np.linalg.norm(F)


def test_polygon_and_triangle_surfaces_give_the_same_force(anatomy, plant):
    from shoulder_drake.contact.plant import build_plant

    tri = build_plant(anatomy, polygons=False)
    for p in (-1e-4 * plant.articular.normal, -2e-4 * plant.articular.normal + 5e-4 * plant.articular.anterior):
        plant.set_pose(np.eye(3), p)
        tri.set_pose(np.eye(3), p)
        F_poly, _ = plant.contact()
        F_tri, _ = tri.contact()
        assert np.linalg.norm(F_poly - F_tri) <= 1e-6 * np.linalg.norm(F_tri)


def test_stability_table_is_cached_and_reproducible(plant, tmp_path):
    import dataclasses

    from shoulder_drake.contact.stability import stability_ratios, stability_table

    cp = dataclasses.replace(plant, cache_folder=tmp_path)
    a = plant.articular
    frame = (a.normal, a.superior, a.anterior)
    first = stability_table(cp, [60.0, 300.0], angles_deg=(0, 90), frame=frame)
    assert len(list(tmp_path.glob("stability_*.json"))) == 2
    again = stability_table(cp, [300.0, 60.0], angles_deg=(0, 90), frame=frame)
    assert all(r.wall_time_s == 0.0 for r in again)
    assert np.array_equal(again[1].ratios, first[0].ratios) and np.array_equal(again[0].ratios, first[1].ratios)
    # Same numbers as the uncached call in the model's own frame, and the ratio falls with compression.
    assert np.array_equal(stability_ratios(plant, 60.0, angles_deg=(0, 90)).ratios, first[0].ratios)
    assert np.all(first[1].ratios < first[0].ratios)
    with pytest.raises(ValueError, match="compressions_N"):
        stability_table(cp, [0.0])
