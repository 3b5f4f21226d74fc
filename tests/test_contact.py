"""Contact stage: articular meshes, the hydroelastic plant, equilibrium, stability ratios, caches."""

from __future__ import annotations

import json
import logging
import os
import pickle
import shutil
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from shoulder_drake.contact import ArticularParameters, build_articular, foundation_modulus
from shoulder_drake.contact._newton import Backtrack, newton_broyden
from shoulder_drake.contact.equilibrium import STATUSES, solve_equilibrium
from shoulder_drake.contact.plant import build_plant
from shoulder_drake.contact.stability import (
    StabilityRatios, contact_criterion, displacement_ratio, force_ratio, stability_ratios, stability_table,
)
from shoulder_drake.errors import InputError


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


@pytest.fixture(scope="module")
def plant(contact_plant):
    return contact_plant


def test_plant_contact_force_pushes_the_head_out(plant):
    cp = plant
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


def test_equilibrium_balances_the_load(plant):
    n, s = plant.articular.normal, plant.articular.superior
    F = -400 * n + 60 * s
    e = solve_equilibrium(plant, np.eye(3), F)
    assert e.status == "converged"
    assert e.residual_N <= 1e-3 * np.linalg.norm(F) + 1e-9
    assert np.allclose(e.contact_force_J_N, -F, atol=0.5)
    assert e.translation_mm[0] > 0  # a superior shear moves the head superiorly
    assert e.contact_area_m2 > 0 and e.peak_pressure_Pa >= e.mean_pressure_Pa > 0
    warm = solve_equilibrium(plant, np.eye(3), F * 1.01, p0=e.translation_J_m, J0=e.jacobian)
    assert warm.status == "converged" and warm.evaluations < e.evaluations
    # The contact force at the warm start, known from the solve it came from, stands in for evaluating it:
    # the same solve, bit for bit, one evaluation fewer.
    known = solve_equilibrium(plant, np.eye(3), F * 1.01, p0=e.translation_J_m, J0=e.jacobian,
                              contact0_J_N=e.contact_force_J_N)
    assert known.evaluations == warm.evaluations - 1
    for name in ("translation_J_m", "contact_force_J_N", "residual_N", "contact_area_m2", "peak_pressure_Pa"):
        assert np.array_equal(getattr(known, name), getattr(warm, name)), name
    # A start that already balances is still evaluated once (its contact details are the result's).
    again = solve_equilibrium(plant, np.eye(3), F, p0=e.translation_J_m, J0=e.jacobian,
                              contact0_J_N=e.contact_force_J_N)
    assert again.evaluations == 1 and again.contact_area_m2 == e.contact_area_m2


def test_batched_equilibria_balance_reuse_and_ignore_the_process_count(plant):
    from shoulder_drake.contact.batch import RTOL, solve_equilibria

    n, s = plant.articular.normal, plant.articular.superior
    forces = [-300 * n + 20 * s, -300 * n + 20 * s, -310 * n + 25 * s, -600 * n - 40 * s, -620 * n - 30 * s]
    one = solve_equilibria(plant, np.eye(3), forces, processes=1)
    two = solve_equilibria(plant, np.eye(3), forces, processes=2)
    assert len(one) == len(forces) and [e.status for e, _ in one] == ["converged"] * len(forces)
    for (a, _), (b, _) in zip(one, two):  # two chains either way: the same numbers
        assert np.array_equal(a.translation_J_m, b.translation_J_m)
    for (e, _), F in zip(one, forces):
        assert e.residual_N <= RTOL * np.linalg.norm(F) + 1e-9  # tighter than solve_equilibrium's default
    assert one[1][0] is one[0][0]  # the same force is solved once
    assert one[2][0].evaluations < one[0][0].evaluations  # warm-started from its neighbour
    assert solve_equilibria(plant, np.eye(3), []) == []


def _not_seated(e) -> bool:
    """Every contact number of an unseated head is NaN (it cannot be plotted as a seat)."""
    nums = (*e.translation_mm, *e.contact_force_J_N, e.contact_force_N, e.contact_area_m2, e.mean_pressure_Pa,
            e.peak_pressure_Pa, *e.center_of_pressure_J_m)
    return not e.seated and bool(np.all(np.isnan(nums)))


def test_equilibrium_failures_are_explicit(plant):
    n, a = plant.articular.normal, plant.articular.anterior
    off = solve_equilibrium(plant, np.eye(3), 50 * n)  # pulls the head away
    assert off.status == "no_contact" and _not_seated(off) and off.residual_N == pytest.approx(50.0)
    # Even warm-started at a real seat (the head touches there), no_contact reports no contact.
    seat = solve_equilibrium(plant, np.eye(3), -400 * n)
    off = solve_equilibrium(plant, np.eye(3), 50 * n, p0=seat.translation_J_m)
    assert off.status == "no_contact" and _not_seated(off)
    e = solve_equilibrium(plant, np.eye(3), -50 * n + 60 * a)  # shear/compression 1.2: beyond any ratio
    assert e.status == "dislocated" and _not_seated(e)
    assert np.isfinite(e.residual_N) and e.residual_N > 10.0  # what is left unbalanced, as a diagnostic
    short = solve_equilibrium(plant, np.eye(3), -400 * n, max_iterations=1)  # a seat exists, steps ran out
    assert short.status == "not_converged" and _not_seated(short)
    assert {off.status, e.status, short.status, seat.status} == set(STATUSES)


@pytest.mark.parametrize("F", [[np.inf, 0, 0], [np.nan, -1.0, 0], [-1e200, -1e200, 0], [1.0, 2.0]])
def test_non_finite_applied_forces_are_refused(plant, F):
    with pytest.raises(InputError, match="F_applied_J"):
        solve_equilibrium(plant, np.eye(3), F)


def test_an_overflowing_residual_never_converges():
    def huge(x):  # |r| overflows at the start (the tolerance test alone would pass), r itself after a step
        with np.errstate(over="ignore"):
            return np.array([1e308, 1e308]) * (1 + x), None

    res = newton_broyden(huge, np.zeros(2), converged=lambda r: np.linalg.norm(r) <= np.inf, max_iterations=3,
                         jacobian=np.eye(2))
    assert not res.converged and res.why == "non_finite" and np.all(np.isfinite(res.J))


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(-3, 3), min_size=9, max_size=9), st.lists(st.floats(-5, 5), min_size=3, max_size=3))
def test_newton_broyden_solves_linear_systems(entries, b):
    """On r = A x - b the forward-difference Jacobian is A, so one full step lands on A^-1 b."""
    A = np.reshape(entries, (3, 3)) + 4 * np.eye(3)  # diagonally dominant: well conditioned
    b = np.asarray(b)
    assume(np.linalg.cond(A) < 50)
    res = newton_broyden(lambda x: (A @ x - b, None), np.zeros(3), converged=lambda r: np.linalg.norm(r) <= 1e-9,
                         max_iterations=5, fd_steps=(1e-3,) * 3)
    assert res.converged and res.iterations <= 2 and res.evaluations <= 4 + 2
    assert np.allclose(res.x, np.linalg.solve(A, b), atol=1e-8)
    assert np.allclose(res.J, A, atol=1e-6)


@settings(max_examples=30, deadline=None)
@given(st.lists(st.floats(-3, 3), min_size=9, max_size=9), st.lists(st.floats(-5, 5), min_size=3, max_size=3))
def test_a_wrong_warm_jacobian_is_refreshed_before_halving(entries, b):
    """Handed -A for r = A x - b, the full step climbs; the refresh forms A and the next full step is exact.

    Evaluations: the start, the failed step, three forward differences and the exact step.  Without the
    refresh the same start halves and rank-one-updates its way down in many more.
    """
    A = np.reshape(entries, (3, 3)) + 4 * np.eye(3)
    b = np.asarray(b)
    assume(np.linalg.cond(A) < 50 and np.linalg.norm(b) > 1e-3)

    def run(refresh):
        return newton_broyden(lambda x: (A @ x - b, None), np.zeros(3), converged=lambda r: np.linalg.norm(r) <= 1e-9,
                              max_iterations=40, jacobian=-A, fd_steps=(1e-3,) * 3,
                              backtrack=Backtrack(refresh=refresh))

    res = run(True)
    assert res.converged and res.evaluations == 6 and res.iterations == 1
    assert np.allclose(res.x, np.linalg.solve(A, b), atol=1e-8)
    slow = run(False)
    assert slow.evaluations > res.evaluations


def test_a_solve_with_no_root_stops_as_stalled():
    """r = (x^2 + 1, y) has no root: the fresh-Jacobian steps stop gaining and the solve says so, early."""
    def r(x):
        return np.array([x[0] ** 2 + 1.0, x[1]]), None

    res = newton_broyden(r, np.array([0.5, 0.2]), converged=lambda v: np.linalg.norm(v) <= 1e-6, max_iterations=40,
                         fd_steps=(1e-6, 1e-6), backtrack=Backtrack(refresh=True, stall_steps=2))
    assert not res.converged and res.why == "stalled" and res.iterations < 20
    assert abs(res.x[0]) < 0.2  # it stopped near the least |r|, x = 0
    never = newton_broyden(r, np.array([0.5, 0.2]), converged=lambda v: np.linalg.norm(v) <= 1e-6, max_iterations=40,
                           fd_steps=(1e-6, 1e-6), backtrack=Backtrack(refresh=True))
    assert never.why == "max_iterations"


def test_a_refreshing_backtrack_needs_difference_steps():
    with pytest.raises(InputError, match="fd_steps"):
        newton_broyden(lambda x: (x, None), np.ones(2), converged=lambda r: False, max_iterations=2,
                       jacobian=np.eye(2), backtrack=Backtrack(refresh=True))


def test_equilibrium_to_dict_is_the_cli_report(plant):
    n, s = plant.articular.normal, plant.articular.superior
    e = solve_equilibrium(plant, np.eye(3), -400 * n + 60 * s)
    d = e.to_dict()
    assert set(d) == {"translation_mm", "contact_force_N", "contact_area_mm2", "mean_pressure_MPa",
                      "peak_pressure_MPa", "center_of_pressure_m", "residual_N", "status", "iterations",
                      "rotation_deg", "residual_moment_Nm"}
    assert list(d["translation_mm"].values()) == list(e.translation_mm)
    assert d["contact_area_mm2"] == e.contact_area_m2 * 1e6 and d["peak_pressure_MPa"] == e.peak_pressure_Pa * 1e-6
    assert d["status"] == "converged" and d["iterations"] == e.iterations
    off = solve_equilibrium(plant, np.eye(3), 50 * n).to_dict()
    assert json.loads(json.dumps(off, allow_nan=False))["contact_area_mm2"] is None  # strict JSON: NaN -> null


def test_stability_ratios_in_the_reference_bands(anatomy, plant):
    main4 = (0, 90, 180, 270)  # superior, anterior, inferior, posterior
    r = stability_ratios(plant, angles_deg=main4, processes=2)
    sup, ant, inf, post = r.ratios
    assert 0.30 <= ant <= 0.40 and 0.30 <= post <= 0.40
    assert min(sup, inf) > max(ant, post) and max(sup, inf) <= 0.65
    bare = stability_ratios(build_plant(anatomy, ArticularParameters(labrum=False)), angles_deg=main4,
                            processes=2)
    drop = 1 - bare.ratios / r.ratios
    assert np.all((drop >= 0.14) & (drop <= 0.31)), drop


def test_every_direction_has_a_ratio_at_low_compression(plant):
    """At 50 N the antero-superior solve once failed at 0.5 mm and the failure poisoned every later step:
    the row held a ratio of 0 there, and every case whose compression fell below the table's first row
    errored.  Each of the eight directions must find a positive peak, between its neighbours' order of size."""
    r = stability_ratios(plant, 50.0, processes=2).ratios
    assert np.all(r > 0.2) and np.all(r < 0.8), r


class _RimSocket:
    """An analytic stand-in for a contact plant: along d the shear resists C x s(delta), a parabola
    peaking at 0.5 at 1.5 mm; the normal spring gives at most C x 0.9 from 2.3 mm on (the head is
    over the rim: no seat), so the solve at 2.5 mm cannot converge."""

    k = 1e6  # N/m

    def __init__(self, C: float) -> None:
        self.C, self.p = C, np.zeros(3)
        self.articular = SimpleNamespace(normal=np.array([0.0, 0.0, 1.0]))  # where the seat is pressed

    def set_pose(self, R_JH, p_J) -> None:
        self.p = np.asarray(p_J, float)

    def contact(self):
        delta, w, z = self.p  # frame: d = x, e = n x d = y, n = z
        s = 0.5 - 0.2 * ((delta - 1.5e-3) / 1e-3) ** 2
        normal = self.k * -z if delta < 2.3e-3 else min(self.k * -z, 0.9 * self.C)
        return np.array([-s * self.C, -self.k * w, normal]), []


def test_a_sweep_past_its_peak_ends_at_a_failed_solve_that_shows_the_fall(monkeypatch):
    """No retries at 2.5 mm: the failed solve's force already says the ratio fell by more than 0.02."""
    import shoulder_drake.contact._sweeps as S

    calls = []
    real = S.newton_broyden
    monkeypatch.setattr(S, "newton_broyden", lambda *a, **k: calls.append(1) or real(*a, **k))
    C = 100.0
    frame = ([0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])  # n, superior (= d at angle 0), anterior
    ratio, at = displacement_ratio(_RimSocket(C), 0.0, C, frame=frame)
    assert ratio == pytest.approx(0.5, abs=1e-9) and at == pytest.approx(1.5e-3)
    assert len(calls) == 6  # deltas 0, 0.5, ..., 2.5 mm, one solve each


def test_anterior_defects_lower_anterior_stability(anatomy, plant):
    intact = displacement_ratio(plant, np.pi / 2)[0]
    gap = displacement_ratio(build_plant(anatomy, ArticularParameters(labrum_gap_deg=(45, 135))), np.pi / 2)[0]
    bone = displacement_ratio(build_plant(anatomy, ArticularParameters(defect_half_width_deg=35,
                                                                       defect_depth_m=4e-3)), np.pi / 2)[0]
    assert gap < intact - 0.02 and bone < intact - 0.02


@pytest.mark.slow
def test_force_and_displacement_protocols_agree(plant):
    for angle in (0.0, np.pi / 2):
        assert force_ratio(plant, angle) == pytest.approx(displacement_ratio(plant, angle)[0], abs=0.03)


def test_version_and_inclination_what_ifs(anatomy, plant):
    """Turning the socket under a fixed load: anteversion lowers anterior stability, superior tilt superior."""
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


    n, s = plant.articular.normal, plant.articular.superior
    F = -400 * n + 60 * s
    e = solve_equilibrium(plant, np.eye(3), F)
    dp = build_plant(anatomy, time_step=2e-4, dissipation_s_per_m=50.0)
    f = ExternallyAppliedSpatialForce()
    f.body_index = dp.humerus.index()
    f.p_BoBq_B = np.zeros(3)
    f.F_Bq_W = SpatialForce(np.zeros(3), F)
    dp.plant.get_applied_spatial_force_input_port().FixValue(dp.plant_context, [f])
    dp.set_pose(np.eye(3), e.translation_J_m)
    sim = Simulator(dp.diagram, dp.context)
    worst = 0.0
    for t in np.linspace(0.005, 0.06, 12):  # ~18 periods of the head on its cartilage
        sim.AdvanceTo(t)
        p = dp.plant.EvalBodyPoseInWorld(dp.plant_context, dp.humerus).translation()
        worst = max(worst, float(np.linalg.norm(p - e.translation_J_m)))
    assert worst < 5e-5


def test_contact_limits_drive_the_forces_criterion(anatomy, plant):
    import shoulder_drake as sd
    from shoulder_drake.forces import ForceProblem, arm_weight, solve_qp

    crit = contact_criterion(plant)
    assert len(crit.limits) == 8 and crit.name.startswith("ratio")
    paths = sd.wrap(anatomy, sd.Pose.from_degrees(0, 40, 0))
    s = solve_qp(ForceProblem.from_paths(anatomy, paths, arm_weight(paths.pose)), "sum-stress2", crit)
    assert s.status == "solved" and s.stable and s.stability_ratio <= s.stability_limit + 1e-9


def test_free_rotation_equilibrium(anatomy, plant):
    import shoulder_drake as sd
    from shoulder_drake.contact.equilibrium import MuscleMomentModel, solve_equilibrium_free
    from shoulder_drake.forces import ForceProblem, arm_weight, solve_qp

    pose = sd.Pose.from_degrees(0, 20, 0)
    paths = sd.wrap(anatomy, pose)
    load = arm_weight(pose)
    sol = solve_qp(ForceProblem.from_paths(anatomy, paths, load), "sum-stress2")
    model = MuscleMomentModel.from_solution(paths, sol, load, pose)
    assert np.allclose(model.force(np.eye(3)), sol.joint_reaction_J_N)
    assert np.linalg.norm(model.moment(np.eye(3))) < 1e-6  # balanced by the forces stage
    fixed = solve_equilibrium(plant, pose.R_JH, sol.joint_reaction_J_N)
    free = solve_equilibrium_free(plant, pose.R_JH, model)
    assert free.status == "converged" and free.residual_moment_Nm < 0.02
    assert np.linalg.norm(free.translation_J_m - fixed.translation_J_m) < 1e-4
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
        V, T, p = s.vertices_J_m, s.triangles, s.pressure_Pa
        assert np.all(p >= -1e-6) and T.min() >= 0 and T.max() < len(V)
        area_vectors = 0.5 * np.cross(V[T[:, 1]] - V[T[:, 0]], V[T[:, 2]] - V[T[:, 0]])
        total += (p[T].mean(axis=1)[:, None] * area_vectors).sum(axis=0)
    assert np.linalg.norm(total - F) <= 0.01 * np.linalg.norm(F)


def test_polygon_and_triangle_surfaces_give_the_same_force(anatomy, plant):
    tri = build_plant(anatomy, polygons=False)
    for p in (-1e-4 * plant.articular.normal, -2e-4 * plant.articular.normal + 5e-4 * plant.articular.anterior):
        plant.set_pose(np.eye(3), p)
        tri.set_pose(np.eye(3), p)
        F_poly, _ = plant.contact()
        F_tri, _ = tri.contact()
        assert np.linalg.norm(F_poly - F_tri) <= 1e-6 * np.linalg.norm(F_tri)


def test_stability_table_is_cached_and_reproducible(plant, tmp_path, monkeypatch):
    monkeypatch.setenv("SHOULDER_DRAKE_CACHE", str(tmp_path))
    cp = plant  # its tables land in the temporary cache
    a = plant.articular
    frame = (a.normal, a.superior, a.anterior)
    first = stability_table(cp, [60.0, 300.0], angles_deg=(0, 90), frame=frame)
    assert len(list((tmp_path / "stability").glob("row_*.json"))) == 2
    again = stability_table(cp, [300.0, 60.0], angles_deg=(0, 90), frame=frame)
    assert all(r.wall_time_s == 0.0 for r in again)
    assert all(np.all(r.contact_queries == 0) and r.seat_queries == 0 for r in again)
    assert all(np.all(r.contact_queries > 0) and r.seat_queries > 0 for r in first)
    assert np.array_equal(again[1].ratios, first[0].ratios) and np.array_equal(again[0].ratios, first[1].ratios)
    # Same numbers as the uncached call in the model's own frame, and the ratio falls with compression.
    assert np.array_equal(stability_ratios(plant, 60.0, angles_deg=(0, 90)).ratios, first[0].ratios)
    assert np.all(first[1].ratios < first[0].ratios)
    with pytest.raises(ValueError, match="compressions_N"):
        stability_table(cp, [0.0])


def test_broyden_update_satisfies_the_secant_equation():
    def r(x):
        return np.array([x[0] ** 2 + x[1] - 3.0, x[0] - x[1] ** 3 + 1.0]), None

    x0 = np.array([1.0, 1.0])
    res = newton_broyden(r, x0, converged=lambda v: False, max_iterations=1, fd_steps=(1e-6, 1e-6), check_last=False)
    assert res.iterations == 1 and not res.converged
    assert np.allclose(res.J @ (res.x - x0), r(res.x)[0] - r(x0)[0], rtol=1e-12, atol=1e-12)


class _CountingPlant:
    """A plant whose contact evaluations are counted (everything else is the plant's own)."""

    def __init__(self, cp):
        self._cp, self.calls = cp, 0

    def __getattr__(self, name):
        return getattr(self._cp, name)

    def contact(self):
        self.calls += 1
        return self._cp.contact()


@pytest.mark.parametrize("method", ["displacement", "force"])
def test_stability_ratios_count_their_contact_queries(plant, method):
    counted = _CountingPlant(plant)
    r = stability_ratios(counted, 50.0, angles_deg=(0.0, 90.0), method=method)
    assert r.contact_queries.dtype.kind == "i" and np.all(r.contact_queries > 0)
    assert int(r.contact_queries.sum()) + r.seat_queries == counted.calls and r.seat_queries > 0
    assert np.array_equal(r.ratios, stability_ratios(plant, 50.0, angles_deg=(0.0, 90.0), method=method).ratios)


def test_opposite_directions_are_paired_and_the_pair_changes_no_ratio(plant):
    """Opposite directions meet at delta = 0: the second sweep starts from the first's solve there, and
    gives what its own sweep from the seat gives (the mirrored solve is exact; -d and the direction of
    angle + pi differ by rounding only)."""
    from shoulder_drake.contact import stability

    assert stability._pairs(np.radians([0.0, 45.0, 180.0, 90.0, 225.0, 300.0])) == [(0, 2), (1, 4), (3,), (5,)]
    assert stability._pairs(np.radians([0.0, 90.0])) == [(0,), (1,)]
    assert stability._pairs(np.radians([350.0, 170.0])) == [(0, 1)]
    seat = stability._seat(plant, 120.0, plant.articular.normal)
    counted = _CountingPlant(plant)
    (r0, p0, q0), (r1, p1, q1) = stability._displacement_pair(counted, (0.0, np.pi), 120.0, None, seat)
    assert q0 + q1 == counted.calls
    alone = stability._displacement_sweep(plant, stability._direction(plant, np.pi), 120.0, stability.STEP_M,
                                          stability.MAX_TRANSLATION_M, None, seat)
    assert abs(r1 - alone[0]) < 1e-9 and p1 == alone[1] and q1 < alone[2]
    assert abs(r0 - stability._displacement_sweep(plant, stability._direction(plant, 0.0), 120.0, stability.STEP_M,
                                                  stability.MAX_TRANSLATION_M, None, seat)[0]) == 0.0


def test_newton_stop_rule_can_end_at_the_start():
    def r(x):
        return np.array([x[0] - 2.0]), float(x[0])

    res = newton_broyden(r, np.array([0.0]), converged=lambda v: abs(v[0]) < 1e-12, max_iterations=5,
                         jacobian=np.eye(1), stop=lambda x, aux: "far" if aux < 1.0 else None, stop_at_start=True)
    assert (res.why, res.evaluations, res.iterations, res.converged) == ("far", 1, 0, False)
    res = newton_broyden(r, np.array([0.0]), converged=lambda v: abs(v[0]) < 1e-12, max_iterations=5,
                         jacobian=np.eye(1), stop=lambda x, aux: "far" if aux < 1.0 else None)
    assert res.converged and res.x[0] == 2.0  # without it the rule is checked after steps only


def test_single_direction_ratios_equal_a_table_row(plant):
    """displacement_ratio / force_ratio solve their own seat the way a table row does: the same numbers."""
    a = plant.articular
    frame = (a.normal, a.superior, a.anterior)
    row = stability_table(plant, [80.0], angles_deg=(0.0, 135.0), frame=frame, cache=False)[0]
    assert np.array_equal(row.ratios, [displacement_ratio(plant, np.radians(g), 80.0, frame=frame)[0]
                                       for g in (0.0, 135.0)])
    forced = stability_table(plant, [80.0], angles_deg=(90.0,), method="force", cache=False)[0]
    assert forced.ratios[0] == force_ratio(plant, np.pi / 2, 80.0)


def test_stability_ratios_to_dict():
    r = StabilityRatios(names=("superior", "anterior"), angles_rad=np.radians([0.0, 90.0]),
                        ratios=np.array([0.6, 0.3]), peak_translation_m=np.array([np.nan, np.nan]),
                        compression_N=50.0, method="force", wall_time_s=0.0, contact_queries=np.array([9, 9]),
                        seat_queries=4)
    assert r.to_dict() == {"directions": {"superior": 0.6, "anterior": 0.3}, "compression_N": 50.0, "method": "force"}


@pytest.fixture
def warnings_seen(caplog):
    """Warnings of the package's loggers (attached directly: the CLI's configure() stops propagation)."""
    lg = logging.getLogger("shoulder_drake")
    lg.addHandler(caplog.handler)
    caplog.handler.setLevel(logging.WARNING)
    yield caplog
    lg.removeHandler(caplog.handler)


@pytest.mark.parametrize("damage", ["truncated", "garbage", "wrong_length", "nan"])
def test_damaged_stability_rows_are_rebuilt(plant, tmp_path, monkeypatch, warnings_seen, damage):
    from shoulder_drake import _cache
    from shoulder_drake.contact import stability

    monkeypatch.setenv("SHOULDER_DRAKE_CACHE", str(tmp_path))
    calls = []

    def fake_job(cp, job):  # the cache is under test, not the ratios: a cheap stand-in for a job's directions
        calls.append(job)
        return [(0.25 + angle, 1e-3, 7) for angle in job[0]]

    def fake_seat(cp, C, n):  # and a row's seat, which the stand-in does not use
        return stability._Seat(p_J_m=np.zeros(3), jacobian=None, force_J_N=np.zeros(3), queries=0, seated=False)

    monkeypatch.setattr(stability, "_ratio_job", fake_job)
    monkeypatch.setattr(stability, "_seat", fake_seat)
    angles = (0.0, 90.0)
    first = stability.stability_table(plant, [70.0], angles_deg=angles)[0]
    (path,) = (tmp_path / "stability").glob("row_*.json")
    assert stability.stability_table(plant, [70.0], angles_deg=angles)[0].wall_time_s == 0.0 and len(calls) == 2
    rel = str(path.relative_to(tmp_path))
    good = json.loads(path.read_text())["payload"]
    if damage == "truncated":
        path.write_bytes(path.read_bytes()[:40])
    elif damage == "garbage":
        path.write_bytes(b"\x00\xffnot json at all")
    elif damage == "wrong_length":  # well formed and checksummed, but one ratio short
        _cache.save_json(rel, {**good, "ratios": good["ratios"][:1]})
    else:  # checksummed, with the ratios unknown
        _cache.save_json(rel, {**good, "ratios": [None, None]})
    again = stability.stability_table(plant, [70.0], angles_deg=angles)[0]
    assert len(calls) == 4 and again.wall_time_s > 0.0  # recomputed, not read
    assert np.array_equal(again.ratios, first.ratios)
    assert any("damaged" in r.getMessage() and r.levelno == logging.WARNING for r in warnings_seen.records)
    stability.stability_table(plant, [70.0], angles_deg=angles)
    assert len(calls) == 4  # the rebuilt row is valid again


def test_damaged_model_files_are_rebuilt(anatomy, plant, tmp_path, monkeypatch, warnings_seen):
    """A what-if's model package is written once into the cache, reused, and rebuilt when damaged."""
    monkeypatch.setenv("SHOULDER_DRAKE_CACHE", str(tmp_path))
    params = ArticularParameters(labrum_gap_deg=(200.0, 240.0))  # a posterior-inferior sector: the pose below
    first = build_plant(anatomy, params)
    assert first.model_dir.parent == tmp_path / "models"
    files = sorted((first.model_dir / "meshes").glob("*.vtk"))
    assert [f.name for f in files] == ["glenoid_cartilage.vtk", "labrum.vtk"]
    stamps = [f.stat().st_mtime_ns for f in files]
    again = build_plant(anatomy, params)  # valid files are reused, never rewritten
    assert again.model_dir == first.model_dir
    assert [f.stat().st_mtime_ns for f in files] == stamps and not warnings_seen.records
    text = files[0].read_text()
    files[0].write_text(text[:len(text) // 3])  # a half-written mesh: "at least one tetrahedron" in Drake
    damaged = build_plant(anatomy, params)
    assert files[0].read_text() == text
    assert any("damaged" in r.getMessage() for r in warnings_seen.records)
    p = -1e-4 * plant.articular.normal + 3e-4 * plant.articular.anterior
    forces = []
    for cp in (first, again, damaged):
        cp.set_pose(np.eye(3), p)
        forces.append(cp.contact()[0])
    assert np.array_equal(forces[0], forces[1]) and np.array_equal(forces[0], forces[2])


def test_contact_plant_pickles_by_its_recipe(anatomy, plant):
    import dataclasses

    copy = pickle.loads(pickle.dumps(plant))
    assert copy.plant is not plant.plant and copy.articular.params == plant.articular.params
    assert copy.cache_key == plant.cache_key
    p = -1.5e-4 * plant.articular.normal + 2e-4 * plant.articular.superior
    for cp in (plant, copy):
        cp.set_pose(np.eye(3), p)
    assert np.array_equal(copy.contact()[0], plant.contact()[0])
    with pytest.raises(dataclasses.FrozenInstanceError):
        plant.anatomy = anatomy  # type: ignore[misc]
    assert "ContactPlant(" in repr(plant)


def test_socket_glenoid_turns_with_the_articular_model(anatomy, plant):
    assert plant.socket_glenoid is anatomy.glenoid
    turned = build_plant(anatomy, ArticularParameters(version_rad=np.radians(10), inclination_rad=np.radians(5)))
    g = turned.socket_glenoid
    assert np.allclose(np.array([g.normal, g.superior, g.anterior]), turned.articular.glenoid_frame(), atol=1e-12)
    # A rotation about the head centre (J's origin): distances from it are kept.
    assert np.linalg.norm(g.center_m) == pytest.approx(np.linalg.norm(anatomy.glenoid.center_m), rel=1e-12)
    assert np.allclose(g.outline_2d(), anatomy.glenoid.outline_2d(), atol=1e-12)  # the rim's shape in its plane


def _concurrent_equilibria(cache: Path) -> None:
    """Two ``shoulder-drake equilibrium`` runs at once on one cache: both must succeed."""
    env = {**os.environ, "SHOULDER_DRAKE_CACHE": str(cache)}
    # --no-labrum: a what-if, so the runs write (and race for) its model package in the cache.
    procs = [subprocess.Popen([sys.executable, "-m", "shoulder_drake.cli", "equilibrium", "--elevation-deg", elev,
                               "--no-labrum", "--quiet"], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
             for elev in ("30", "40")]
    for p in procs:
        _, err = p.communicate(timeout=900)
        assert p.returncode == 0, err.decode()[-2000:]


def test_concurrent_runs_share_the_model_cache(tmp_path, contact_plant):
    """Two runs writing a what-if's model package at once, five rounds, each on a cache without it
    (the costly rest -- fields, rest routes, compiled kernel -- is seeded from this session's cache,
    which the session's plant and paths filled)."""
    from shoulder_drake import _cache

    src = _cache.cache_root()
    for k in range(5):
        root = tmp_path / f"round{k}"
        for sub in ("fields", "rest_routes", "numba"):  # costly to build and not what is under test
            if (src / sub).is_dir():
                shutil.copytree(src / sub, root / sub)
        _concurrent_equilibria(root)
        (folder,) = (root / "models").iterdir()
        assert sorted(f.name for f in (folder / "meshes").glob("*.vtk")) == ["glenoid_cartilage.vtk"]
        for f in (p for p in folder.rglob("*") if p.is_file() and p.suffix != ".sha256"):
            assert (f.parent / (f.name + ".sha256")).read_text().strip() == _cache._file_digest(f)


@pytest.mark.slow
def test_concurrent_runs_on_an_empty_cache(tmp_path):
    """Five rounds, each on a new empty cache: every entry is raced for."""
    for k in range(5):
        _concurrent_equilibria(tmp_path / f"round{k}")
