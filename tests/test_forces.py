"""Forces: closed-form QPs, ASFE balance, bounds, infeasibility, stability criteria, loads."""

from __future__ import annotations

import csv
from importlib import resources

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import shoulder_drake as sd
from shoulder_drake.forces import (
    DEFAULT_LIMITS, METHODS, QP_METHODS, ForceProblem, GeometricCriterion, RatioCriterion, arm_weight, solve_asfe,
    force_at, solve_forces, solve_qp, tangential_load, torque,
)
from shoulder_drake.forces.criteria import MIN_MAX_SLACK

POSE = sd.Pose(0.0, np.radians(30.0), 0.0)


def planar(r, pcsa, M, fmax=None):
    """Muscles acting on the elevation axis only; external moment -M (the muscles must give +M)."""
    ax = POSE.motion_axes
    m = np.array([[ri, 0.0, 0.0] for ri in r])
    u = np.tile([0.0, 0.0, 1.0], (len(r), 1))
    load = torque(-M * ax.elevation)
    return ForceProblem.from_arrays(POSE, [f"M{i}" for i in range(len(r))], m, u, np.array(pcsa), load,
                                    fmax_N=None if fmax is None else np.array(fmax))


R2, A2, MOM = np.array([0.02, 0.03]), np.array([2e-4, 5e-4]), 6.0


def test_closed_form_sum_force2():
    s = solve_qp(planar(R2, A2, MOM), "sum-force2")
    assert s.status == "solved"
    assert np.allclose(s.forces_N, MOM * R2 / (R2 @ R2), rtol=1e-6)


def test_closed_form_sum_stress2():
    s = solve_qp(planar(R2, A2, MOM), "sum-stress2")
    expected = MOM * R2 * A2 ** 2 / (R2 ** 2 @ A2 ** 2)
    assert np.allclose(s.forces_N, expected, rtol=1e-6)


def test_closed_form_sum_activation2_uses_fmax():
    fmax = np.array([300.0, 100.0])  # not proportional to PCSA here
    s = solve_qp(planar(R2, A2, MOM, fmax), "sum-activation2")
    expected = MOM * R2 * fmax ** 2 / (R2 ** 2 @ fmax ** 2)
    assert np.allclose(s.forces_N, expected, rtol=1e-6)


def test_closed_form_min_max_stress():
    s = solve_qp(planar(R2, A2, MOM), "min-max-stress")
    expected = A2 * MOM / (R2 @ A2)  # equal stress
    assert s.status == "solved"
    # The tie-breaking stage may use MIN_MAX_SLACK of stress above the optimum (criteria docstring).
    assert np.max(s.forces_N / A2) <= (MOM / (R2 @ A2)) * (1 + MIN_MAX_SLACK + 1e-9)
    assert s.relative_residual() <= 1e-6
    # Closed form of the tie-break: the least-activation forces (F ~ r Fmax^2) stress one muscle beyond the cap,
    # so that one sits on it and the other carries the rest of the moment.
    fmax = 0.8e6 * A2
    least = MOM * R2 * fmax ** 2 / (R2 ** 2 @ fmax ** 2)
    j = int(np.argmax(least / A2))
    cap = (1 + MIN_MAX_SLACK) * MOM / (R2 @ A2)
    F = np.empty(2)
    F[j] = cap * A2[j]
    F[1 - j] = (MOM - R2[j] * F[j]) / R2[1 - j]
    assert np.allclose(s.forces_N, F, rtol=1e-6)
    assert s.detail("max_stress_Pa") == pytest.approx(MOM / (R2 @ A2), rel=1e-9)  # the LP's optimum, exact
    # ... and spends it on the least sum (F/Fmax)^2, which the exact equal-stress forces do not minimise.
    assert np.sum((s.forces_N / fmax) ** 2) <= np.sum((expected / fmax) ** 2)
    assert s.detail("tie_break").startswith("least sum")


def test_antagonist_is_silent_in_least_squares():
    r = np.array([0.02, 0.03, -0.025])
    s = solve_qp(planar(r, [2e-4, 5e-4, 3e-4], MOM), "sum-force2")
    assert s.forces_N[2] == pytest.approx(0.0, abs=1e-6)
    assert np.allclose(s.forces_N[:2], MOM * r[:2] / (r[:2] @ r[:2]), rtol=1e-6)


def test_saturation_moves_load_to_the_other_muscle():
    fmax = np.array([100.0, 400.0])
    s = solve_qp(planar(R2, A2, MOM, fmax), "sum-force2")
    assert s.forces_N[0] <= 100.0 + 1e-6
    assert R2 @ s.forces_N == pytest.approx(MOM, rel=1e-6)


@pytest.mark.parametrize("method", METHODS)
def test_beyond_capacity_is_infeasible(method):
    p = planar(R2, A2, MOM)
    capacity = R2 @ p.fmax_N
    s = solve_forces(planar(R2, A2, 1.5 * capacity), method)
    assert s.status == "infeasible"
    assert not s.balanced


def test_asfe_planar_shares_by_pcsa():
    s = solve_asfe(planar(R2, A2, MOM))
    assert s.status == "solved"
    assert s.relative_residual() <= 1e-3
    # One component, both muscles oppose it: Equ. 14 distributes in proportion to PCSA.
    assert s.forces_N[1] / s.forces_N[0] == pytest.approx(A2[1] / A2[0], rel=1e-6)


# -- the shoulder -------------------------------------------------------------------

@pytest.fixture(scope="module")
def sweep(anatomy):
    poses = [sd.Pose.from_degrees(0, e, 0) for e in (0, 20, 40, 60, 80)] + \
        [sd.Pose.from_degrees(30, 45, 10), sd.Pose.from_degrees(-20, 60, -20)]
    return [sd.wrap(anatomy, p) for p in poses]


@given(k=st.integers(0, 6), mag=st.floats(1.0, 9.0), d=st.tuples(*[st.floats(-1, 1)] * 3).filter(
    lambda v: np.linalg.norm(v) > 0.2))
@settings(max_examples=12, deadline=None)
def test_balanced_solutions_for_random_loads(anatomy, sweep, k, mag, d):
    paths = sweep[k]
    direction = np.array(d) / np.linalg.norm(d)
    prob = ForceProblem.from_paths(anatomy, paths, torque(mag * direction))
    for method in METHODS:
        s = solve_forces(prob, method)
        assert np.all(s.forces_N >= 0) and np.all(s.forces_N <= prob.fmax_N * (1 + 1e-9))
        if s.balanced:
            assert s.relative_residual() <= 1e-3, (method, s.status)
        else:
            assert s.status in ("infeasible", "not_converged")
    # Every QP criterion finds loads this small balanced.
    for method in QP_METHODS:
        assert solve_forces(prob, method).status == "solved", method


def test_shoulder_infeasible_for_every_method(anatomy, sweep):
    prob = ForceProblem.from_paths(anatomy, sweep[2], torque([0.0, 0.0, 400.0]))
    for method in METHODS:
        assert solve_forces(prob, method).status == "infeasible", method


def test_arm_weight_matches_thesis_setup():
    load = arm_weight(sd.Pose())
    assert np.allclose(load.force_J_N(), [0, 0, -35.0])
    assert np.allclose(load.moment_J_Nm(sd.Pose()), 0.0)  # hanging arm: weight through the centre
    pose = sd.Pose(0.0, np.pi / 2, 0.0)
    g = arm_weight(pose).force_J_N()
    assert np.allclose(g, 35 * np.array([-np.sin(np.pi / 4), 0, -np.cos(np.pi / 4)]))  # 2:1 rhythm
    both = arm_weight(pose, hand_load_N=10.0)
    assert np.linalg.norm(both.force_J_N()) == pytest.approx(45.0)


def test_tangential_load_gives_the_requested_moment():
    for axis, j in (("elevation", 0), ("plane_of_elevation", 1)):
        load = tangential_load(POSE, axis, 9.0)
        M = POSE.motion_axes.matrix @ load.moment_J_Nm(POSE)
        assert M[j] == pytest.approx(9.0) and np.abs(np.delete(M, j)).max() < 1e-12
        assert np.linalg.norm(load.force_J_N()) == pytest.approx(15.0)


def test_disabled_and_weakened_muscles(anatomy, sweep):
    prob = ForceProblem.from_paths(anatomy, sweep[1], arm_weight(sweep[1].pose), disable="SSP1,SSP2",
                                   pcsa_scale={"DEL3": 0.5})
    assert prob.fmax_N[prob.ids.index("SSP1")] == 0.0
    assert prob.fmax_N[prob.ids.index("DEL3")] == pytest.approx(0.5 * anatomy.muscle("DEL3").fmax_N)
    for method in METHODS:
        s = solve_forces(prob, method)
        assert s.force("SSP1") == 0.0 and s.force("SSP2") == 0.0
    with pytest.raises(sd.InputError, match="XYZ"):
        ForceProblem.from_paths(anatomy, sweep[1], arm_weight(sweep[1].pose), disable="XYZ")


def test_ratio_criterion():
    c = RatioCriterion()
    assert c.limit(0.0) == pytest.approx(DEFAULT_LIMITS[0])
    # Half-way between two directions the chord gives cos(pi/8) x their harmonic mean.
    l0, l1 = DEFAULT_LIMITS[:2]
    assert c.limit(np.pi / 8) == pytest.approx(np.cos(np.pi / 8) * 2 * l0 * l1 / (l0 + l1))
    # Equal limits: the inscribed regular octagon, and a point on every chord is on the curve.
    eq = RatioCriterion((0.4,) * 8)
    assert eq.limit(np.pi / 8) == pytest.approx(0.4 * np.cos(np.pi / 8))
    for t in np.linspace(0, 2 * np.pi, 97):
        k = int(t // (np.pi / 4)) % 8
        p0 = c.limits[k] * np.array([np.cos(k * np.pi / 4), np.sin(k * np.pi / 4)])
        p1 = c.limits[(k + 1) % 8] * np.array([np.cos((k + 1) * np.pi / 4), np.sin((k + 1) * np.pi / 4)])
        v = c.limit(t) * np.array([np.cos(t), np.sin(t)])
        d, w = p1 - p0, v - p0
        assert abs(d[0] * w[1] - d[1] * w[0]) <= 1e-12
    # The QP cone's halfspaces never admit a point outside the curve.
    normals, h = c.halfspaces()
    for t in np.linspace(0, 2 * np.pi, 97):
        v = c.limit(t) * np.array([np.cos(t), np.sin(t)])
        assert np.max(normals @ (1.001 * v) - h) > 0
    with pytest.raises(sd.InputError, match="limits"):
        RatioCriterion((0.3,) * 5)


def test_default_limits_are_the_packaged_reference():
    path = resources.files("shoulder_drake") / "data" / "reference" / "T1_stability_ratios.csv"
    with path.open() as fh:
        rows = {r["id"]: float(r["value"]) for r in csv.DictReader(fh) if r["id"] in
                [f"T1-{k:03d}" for k in range(4, 12)]}
    assert tuple(rows[f"T1-{k:03d}"] for k in range(4, 12)) == DEFAULT_LIMITS


def test_stability_constraints_hold(anatomy, sweep):
    pose = sweep[2].pose
    prob = ForceProblem.from_paths(anatomy, sweep[2], tangential_load(pose, "plane_of_elevation", -9.0))
    for crit in (RatioCriterion(), GeometricCriterion()):
        for method in QP_METHODS:
            s = solve_qp(prob, method, crit)
            assert s.status == "solved" and s.stable, (crit.name, method)
    free = solve_qp(prob, "sum-stress2")
    assert not free.stable  # this load needs the constraint: it changes the answer
    assert solve_qp(prob, "sum-stress2", RatioCriterion()).stability_ratio < free.stability_ratio


def test_geometric_criterion_on_the_rim(anatomy):
    g = anatomy.glenoid
    crit = GeometricCriterion()
    assert crit.evaluate(g, -100 * g.normal).stable  # pure compression hits the centre
    assert not crit.evaluate(g, 100 * g.normal).stable  # pulling away
    assert not crit.evaluate(g, -100 * g.normal + 90 * g.superior).stable  # beyond the superior rim


def test_asfe_records_its_choices(anatomy, sweep):
    prob = ForceProblem.from_paths(anatomy, sweep[2], arm_weight(sweep[2].pose))
    s = solve_asfe(prob, RatioCriterion())
    assert s.status == "solved" and s.relative_residual() <= 1e-3
    assert 0.2 <= s.detail("threshold") <= 1.4
    assert s.detail("loops") > 0
    # Either the loop met the tolerance, or it stalled and the completion balanced the rest (said so).
    assert "tolerance" in s.detail("stop_reason") or (s.detail("stop_reason").startswith("completed")
                                                      and s.detail("completion_fraction") > 0)
    # The default supplement is the nearest stable forces (said so); the thesis's ladder lies on its levels,
    # refined between the last unstable level and the first stable one.
    x = s.rotator_cuff_supplement_fraction
    assert 0 <= x <= 1 and s.stable
    if x > 0:
        assert s.detail("stabilised") == "cuff supplement only" and s.detail("stabilise_shift") > 0
    p = sd.ASFEParameters(supplement="ladder")
    s = solve_asfe(prob, RatioCriterion(), p)
    x = s.rotator_cuff_supplement_fraction
    assert 0 <= x <= p.supplement_max
    if x > 0:
        lo, hi = s.detail("supplement_levels")
        assert s.stable and lo <= x <= hi and hi - lo == pytest.approx(p.supplement_step)
    assert 0.0 <= s.detail("completion_fraction") < 1.0


@pytest.mark.parametrize("k", [1, 3, 5])
def test_compiled_asfe_equals_the_numpy_reference(anatomy, sweep, k):
    import importlib

    AS = importlib.import_module("shoulder_drake.forces.asfe")
    prob = ForceProblem.from_paths(anatomy, sweep[k], arm_weight(sweep[k].pose))
    p = AS.ASFEParameters()
    fast = AS._runs(prob, np.array(p.thresholds), np.zeros(prob.n), p)
    ref = AS._runs(prob, np.array(p.thresholds), np.zeros(prob.n), p, numpy=True)
    assert fast.status == ref.status and fast.reason == ref.reason
    assert np.array_equal(fast.loops, ref.loops)
    assert np.allclose(fast.forces, ref.forces, rtol=0, atol=1e-9)


def test_the_kernel_warm_up_compiles_the_version_a_solve_uses(anatomy, sweep, monkeypatch, jit_only):
    """The study loads the kernel early (in a process its workers inherit it from); a type that differs
    from a real call's (read-only arrays are their own numba type) would compile a second version."""
    import numba

    from shoulder_drake.forces import _asfe_kernel as kernel

    types, real = [], kernel.run_one

    def record(*args):
        types.append(tuple(numba.typeof(a) for a in args))
        return real(*args)

    monkeypatch.setattr(kernel, "run_one", record)
    kernel.warm_up()
    solve_asfe(ForceProblem.from_paths(anatomy, sweep[2], arm_weight(sweep[2].pose)), RatioCriterion())
    assert len(types) > 1 and set(types) == {types[0]}


def test_force_at_point_moment():
    load = force_at([0.0, 10.0, 0.0], [0.0, 0.0, -0.3])
    assert np.allclose(load.moment_J_Nm(sd.Pose()), np.cross([0, 0, -0.3], [0, 10.0, 0]))


def test_load_dependent_ratio_criterion(anatomy, sweep):
    from shoulder_drake.forces.stability import LoadDependentRatioCriterion

    lo, hi = (0.6,) * 8, (0.3,) * 8
    crit = LoadDependentRatioCriterion((100.0, 500.0), (lo, hi))
    assert crit.at(300.0).limits == pytest.approx((0.45,) * 8)
    assert crit.at(50.0).limits == pytest.approx(lo) and crit.at(900.0).limits == pytest.approx(hi)
    prob = ForceProblem.from_paths(anatomy, sweep[2], arm_weight(sweep[2].pose))
    s = solve_qp(prob, "sum-stress2", crit)
    assert s.status == "solved" and s.stable
    assert s.stability_limit == pytest.approx(crit.at(s.compression_N).limit(s.stability_direction_rad))
    with pytest.raises(sd.InputError, match="compressions"):
        LoadDependentRatioCriterion((500.0, 100.0), (lo, hi))


@pytest.mark.parametrize("method", METHODS)
def test_hanging_arm_is_stabilised_by_the_cuff(anatomy, sweep, method):
    # At 0 deg the arm weight has no moment about the head (M_ext = 0) but
    # pulls the head along the glenoid: only compression from muscles whose
    # moments cancel can hold it.  Every method must find such a set under
    # the ratio criterion (ASFE through its cuff supplement) and report it
    # balanced -- a tolerance relative to |M_ext| = 0 alone can never be met.
    load = arm_weight(sweep[0].pose)
    prob = ForceProblem.from_paths(anatomy, sweep[0], load)
    assert np.linalg.norm(prob.external_moment_Nm) < 1e-9
    sol = solve_forces(prob, method, RatioCriterion())
    assert sol.status == "solved", dict(sol.details)
    assert sol.stable and sol.compression_N > 0
    assert np.linalg.norm(sol.residual_moment_Nm) <= 1e-3 * np.linalg.norm(sol.forces_N @ np.abs(prob.moment_arms_m)) + 1e-6
    if method == "asfe":
        assert sol.rotator_cuff_supplement_fraction > 0


def test_kkt_residual_tells_an_optimum_from_other_points():
    # min a1^3 + a2^3 s.t. a1 + a2 = 1, 0 <= a <= 1: the optimum is (0.5, 0.5).
    from shoulder_drake.forces.polynomial import KKT_TOL, _kkt_residual

    A = np.array([[1.0, 1.0]])
    def res(a, cone=None):
        return _kkt_residual(3 * np.asarray(a) ** 2, A, cone, np.asarray(a, float))
    assert res([0.5, 0.5]) <= 1e-12
    assert res([0.3, 0.7]) > 0.1
    assert res([0.0, 1.0]) > 0.1  # a1's lower bound would need a negative multiplier
    # An active inequality a2 <= 0.4 (c = 0.4 - a2 >= 0) makes (0.6, 0.4) the optimum.
    cone = (np.array([0.0]), np.array([[0.0, -1.0]]))
    assert res([0.6, 0.4], cone) <= KKT_TOL and res([0.6, 0.4]) > 0.1
