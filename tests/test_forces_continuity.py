"""Issue 13: the polynomial criterion, ASFE's graded roles, completion and refined supplement."""

from __future__ import annotations

import importlib

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

import shoulder_drake as sd
from shoulder_drake.forces import ForceProblem, RatioCriterion, arm_weight, solve_forces, torque

AS = importlib.import_module("shoulder_drake.forces.asfe")
POSE = sd.Pose(0.0, np.radians(30.0), 0.0)


@pytest.fixture(scope="module")
def sweep(anatomy):
    return [sd.wrap(anatomy, sd.Pose.from_degrees(0, e, 0)) for e in (0, 20, 40, 60, 80)]


def planar(r, pcsa, M, fmax=None):
    ax = POSE.motion_axes
    m = np.array([[ri, 0.0, 0.0] for ri in r])
    u = np.tile([0.0, 0.0, 1.0], (len(r), 1))
    return ForceProblem.from_arrays(POSE, [f"M{i}" for i in range(len(r))], m, u, np.array(pcsa), torque(-M * ax.elevation),
                                    fmax_N=None if fmax is None else np.array(fmax))


@given(r1=st.floats(0.005, 0.05), r2=st.floats(0.005, 0.05), f1=st.floats(50, 800), f2=st.floats(50, 800),
       M=st.floats(0.5, 10.0))
@settings(max_examples=25, deadline=None)
def test_sum_activation3_closed_form(r1, r2, f1, f2, M):
    # min a1^3 + a2^3 s.t. c1 a1 + c2 a2 = M (c = r Fmax): a_i = k sqrt(c_i), k = M / sum c^1.5.
    r, fmax = np.array([r1, r2]), np.array([f1, f2])
    c = r * fmax
    k = M / np.sum(c ** 1.5)
    a = k * np.sqrt(c)
    s = solve_forces(planar(r, [2e-4, 5e-4], M, fmax), "sum-activation3")
    if np.all(a <= 1.0):
        assert s.status == "solved"
        assert np.allclose(s.forces_N, a * fmax, rtol=1e-4, atol=1e-6)
    else:  # a bound is active: still balanced, within bounds
        assert s.status == "solved" or M > c.sum()
    if s.status == "solved":
        assert np.all(s.forces_N <= fmax * (1 + 1e-9)) and s.relative_residual() <= 1e-3


def test_sum_activation3_infeasible_load_is_infeasible():
    s = solve_forces(planar([0.02, 0.03], [2e-4, 5e-4], 1e4), "sum-activation3")
    assert s.status == "infeasible" and not s.stable


def test_sum_activation3_spreads_more_than_activation2(anatomy, sweep):
    prob = ForceProblem.from_paths(anatomy, sweep[3], arm_weight(sweep[3].pose, hand_load_N=20.0),
                                   glenoid=anatomy.glenoid)
    s2, s3 = solve_forces(prob, "sum-activation2"), solve_forces(prob, "sum-activation3")
    assert s2.status == s3.status == "solved"
    a2, a3 = s2.forces_N / prob.fmax_N, s3.forces_N / prob.fmax_N
    assert a3.max() <= a2.max() + 1e-6  # the cubic penalises the peak activation harder
    assert np.sum(a3 ** 3) <= np.sum(a2 ** 3) + 1e-9  # and it is the optimum of its own objective


def test_sum_activation3_keeps_the_stability_cone(anatomy, sweep):
    prob = ForceProblem.from_paths(anatomy, sweep[3], arm_weight(sweep[3].pose, hand_load_N=20.0),
                                   glenoid=anatomy.glenoid)
    crit = RatioCriterion(limits=(0.3,) * 8)
    s = solve_forces(prob, "sum-activation3", crit)
    assert s.status == "solved" and s.stable and s.stability_ratio <= 0.3 + 1e-6


def test_asfe_parameters_are_checked():
    with pytest.raises(sd.InputError, match="shrink"):
        sd.ASFEParameters(shrink=0.0)
    with pytest.raises(sd.InputError, match="thresholds"):
        sd.ASFEParameters(thresholds=())
    with pytest.raises(sd.InputError, match="role_band_m"):
        sd.ASFEParameters(role_band_m=-1e-3)


def test_graded_roles_remove_the_sign_flip_jump():
    # A third segment's moment arm on the plane axis crosses zero (+0.2 -> -0.2 mm): with all-or-nothing
    # roles it switches between protagonist and antagonist; graded, its force changes continuously.
    def prob(m3):
        m = np.array([[0.02, 0.004, 0.0], [0.015, -0.006, 0.0], [0.01, m3, 0.0]])
        u = np.tile([0.0, 0.0, 1.0], (3, 1))
        ax = POSE.motion_axes
        load = torque(-5.0 * ax.elevation - 0.3 * ax.plane_of_elevation)
        return ForceProblem.from_arrays(POSE, ["A", "B", "C"], m, u, np.array([3e-4, 3e-4, 2e-4]), load)

    def jump(band):
        p = sd.ASFEParameters(role_band_m=band)
        a, b = sd.solve_forces(prob(2e-4), "asfe", params=p), sd.solve_forces(prob(-2e-4), "asfe", params=p)
        assert a.status == b.status == "solved"
        return np.abs(a.forces_N - b.forces_N).max()

    sharp, graded = jump(1e-9), jump(1e-3)  # 1e-9 m: the thesis's all-or-nothing test
    assert sharp > 50.0  # C drops from ~90 N to nothing
    assert graded < 0.3 * sharp  # graded over +-1 mm: C fades out with its moment arm


def test_completion_balances_a_stalled_run(anatomy, sweep):
    prob = ForceProblem.from_paths(anatomy, sweep[4], arm_weight(sweep[4].pose, hand_load_N=10.0),
                                   glenoid=anatomy.glenoid)
    p = sd.ASFEParameters(max_loops=20)  # far too few loops: every run stops short
    plain = sd.solve_forces(prob, "asfe", params=sd.ASFEParameters(max_loops=20, completion=False))
    done = sd.solve_forces(prob, "asfe", params=p)
    assert plain.status == "not_converged"
    assert done.status == "solved" and done.relative_residual() <= 1e-3
    assert 0 < done.detail("completion_fraction") < 1 and done.detail("thresholds_completed") > 0
    assert np.all(done.forces_N >= 0) and np.all(done.forces_N <= prob.fmax_N * (1 + 1e-9))


def test_refined_supplement_sits_on_the_limit(anatomy, sweep):
    prob = ForceProblem.from_paths(anatomy, sweep[4], arm_weight(sweep[4].pose, hand_load_N=20.0),
                                   glenoid=anatomy.glenoid)
    base = sd.solve_forces(prob, "asfe")
    crit = RatioCriterion(limits=(0.9 * base.stability_ratio,) * 8)  # just below: the cuff must help
    s = sd.solve_forces(prob, "asfe", crit, params=sd.ASFEParameters(supplement="ladder"))
    assert s.status == "solved" and s.stable
    lo, hi = s.detail("supplement_levels")
    assert lo < s.rotator_cuff_supplement_fraction <= hi
    # On the limit (bisection to 2^-30 of the mixture), not a whole step inside it.
    assert s.stability_ratio == pytest.approx(s.stability_limit, rel=1e-3)
    # The default, nearest stable forces, sits on the limit too, with no more cuff than the ladder's.
    n = sd.solve_forces(prob, "asfe", crit)
    assert n.status == "solved" and n.stable and n.stability_ratio == pytest.approx(n.stability_limit, rel=1e-3)
    assert 0 < n.rotator_cuff_supplement_fraction <= s.rotator_cuff_supplement_fraction
    rc = prob.rotator_cuff & prob.enabled
    assert np.all(n.forces_N[rc] >= base.forces_N[rc] - 1e-6 * prob.fmax_N[rc])  # the cuff only gains


def test_table_fmax_lets_stress_and_activation_differ(tmp_path, anatomy):
    from conftest import default_table, write_table

    def edit(rows):
        for r in rows.values():
            r["fmax_given_N"] = ""  # empty: the thesis's rule
        rows["DEL3"]["fmax_given_N"] = "600"  # a stronger segment than 0.8 MPa x PCSA

    rows, cols = default_table()
    a = sd.load_anatomy(muscle_table=write_table(tmp_path / "t.csv", edit, cols + ["fmax_given_N"]))
    assert a.muscle("DEL3").fmax_N == 600.0 and a.muscle("SSP1").fmax_N == anatomy.muscle("SSP1").fmax_N
    paths = sd.wrap(a, sd.Pose.from_degrees(0, 60, 0))
    prob = ForceProblem.from_paths(a, paths, arm_weight(paths.pose))
    s_stress, s_act = solve_forces(prob, "sum-stress2"), solve_forces(prob, "sum-activation2")
    assert s_stress.status == s_act.status == "solved"
    i = prob.ids.index("DEL3")
    assert s_act.forces_N[i] > s_stress.forces_N[i] + 1.0  # activation spares the stronger segment less
    with pytest.raises(sd.InputError, match="fmax_given_N"):
        sd.load_anatomy(muscle_table=write_table(tmp_path / "bad.csv", lambda r: r["DEL3"].update(fmax_given_N="-1"),
                                                 cols + ["fmax_given_N"]))


@given(k=st.integers(0, 4), hand=st.floats(0.0, 40.0), scale=st.floats(0.3, 1.0))
@example(k=2, hand=32.75, scale=0.40625)  # OSQP needed 40,500 iterations here: once not_converged
@settings(max_examples=10, deadline=None)
def test_asfe_is_stable_or_certified(anatomy, sweep, k, hand, scale):
    """With a stability criterion ASFE ends stable, or infeasible with an LP certificate: never balanced and
    unstable (the torn supraspinatus at 45 deg / 20 N once came back unstable with a stable set available)."""
    from shoulder_drake.forces.criteria import balance_feasible

    prob = ForceProblem.from_paths(anatomy, sweep[k], arm_weight(sweep[k].pose, hand_load_N=hand),
                                   glenoid=anatomy.glenoid, disable=("SSP1", "SSP2"))
    crit = RatioCriterion(limits=tuple(scale * np.asarray(sd.forces.DEFAULT_LIMITS)))
    s = sd.solve_forces(prob, "asfe", crit, params=sd.ASFEParameters(supplement_max=0.1))
    assert s.status in ("solved", "infeasible"), s.status
    if s.status == "solved":
        assert s.stable
        assert np.linalg.norm(prob.residual(s.forces_N)) <= 1e-3 * max(np.linalg.norm(prob.external_moment_Nm), 1.0)
        assert np.all(s.forces_N >= -1e-9) and np.all(s.forces_N <= prob.fmax_N * (1 + 1e-6))
    else:
        assert not balance_feasible(prob, crit)
    # The QP with the same cone agrees on whether a stable set exists.
    assert (sd.solve_forces(prob, "sum-activation2", crit).status == "solved") == (s.status == "solved")


def test_stabilisation_reaches_what_the_ladder_cannot(anatomy, sweep):
    prob = ForceProblem.from_paths(anatomy, sweep[2], arm_weight(sweep[2].pose, hand_load_N=20.0),
                                   glenoid=anatomy.glenoid, disable=("SSP1", "SSP2"))
    crit = RatioCriterion(limits=tuple(0.5 * np.asarray(sd.forces.DEFAULT_LIMITS)))
    short = sd.ASFEParameters(supplement="ladder", supplement_max=0.02)  # a ladder too short to reach the limit
    thesis = sd.solve_forces(prob, "asfe", crit, params=sd.ASFEParameters(supplement="ladder", supplement_max=0.02,
                                                                          stabilise=False))
    s = sd.solve_forces(prob, "asfe", crit, params=short)
    assert thesis.status == "solved" and not thesis.stable  # the thesis's ladder alone
    assert s.status == "solved" and s.stable and s.detail("stabilised") == "cuff supplement only"
    # The supplement only adds to the cuff: no cuff segment below the ladder's last solution.
    rc = prob.rotator_cuff & prob.enabled
    assert np.all(s.forces_N[rc] >= thesis.forces_N[rc] - 1e-6 * prob.fmax_N[rc])


@given(k=st.integers(1, 4), hand=st.floats(0.0, 40.0), scale=st.floats(0.3, 1.0))
@settings(max_examples=8, deadline=None)
def test_asfe_with_load_dependent_limits_is_stable_or_certified(anatomy, sweep, k, hand, scale):
    """Limits falling with compression (the contact model's kind): stable, or a certificate over every
    interval of the table (LPs), never balanced and unstable."""
    from shoulder_drake.forces import LoadDependentRatioCriterion
    from shoulder_drake.forces._stable_set import stable_set_exists

    prob = ForceProblem.from_paths(anatomy, sweep[k], arm_weight(sweep[k].pose, hand_load_N=hand),
                                   glenoid=anatomy.glenoid, disable=("SSP1", "SSP2"))
    base = scale * np.asarray(sd.forces.DEFAULT_LIMITS)
    crit = LoadDependentRatioCriterion((50.0, 500.0, 2000.0), tuple(tuple(f * base) for f in (1.0, 0.7, 0.35)))
    s = sd.solve_forces(prob, "asfe", crit)
    assert s.status in ("solved", "infeasible"), s.status
    if s.status == "solved":
        assert s.stable
    else:
        assert not stable_set_exists(prob, crit) and "certificate" in s.detail("stop_reason")


def test_rows_feasible_is_an_exact_lp():
    from shoulder_drake.forces.criteria import _rows_feasible

    A = np.array([[1.0, 1.0], [1.0, 0.0], [0.0, 1.0]])  # x1 + x2 = 1, 0 <= x <= cap
    for cap, feasible in ((0.4, False), (0.5, True), (0.6, True)):
        assert _rows_feasible(A, np.array([1.0, 0.0, 0.0]), np.array([1.0, cap, cap])) == feasible


@pytest.mark.parametrize("M, status", [(1.0, "solved"), (100.0, "infeasible")])
def test_qp_at_its_iteration_limit_is_decided_not_left_unconverged(monkeypatch, M, status):
    """A run that uses up OSQP's budget goes on (a feasible load) or is certified infeasible by an LP on the
    same rows (a load no forces can balance): never ``not_converged`` for want of iterations."""
    import shoulder_drake.forces.criteria as cr

    monkeypatch.setattr(cr, "_SETTINGS", dict(cr._SETTINGS, max_iter=3))  # every first run stops at the limit
    prob = planar([0.02, 0.03], [4e-4, 6e-4], M)
    s = solve_forces(prob, "sum-force2")
    assert s.status == status and dict(s.details)["iterations"] >= 3
    if status == "solved":
        assert np.linalg.norm(prob.residual(s.forces_N)) <= 1e-3 * M
    else:  # decided by the LP, without the continued run
        assert dict(s.details)["solver_status"] == "infeasible (LP on the same rows)"


def test_stabilise_goes_on_past_its_iteration_limit(anatomy, sweep, monkeypatch):
    """A piece the LP says admits stable forces is not dropped when OSQP stops at its limit: the run goes on
    (the torn-subscapularis case at 60 deg with 20 N was left unstable that way)."""
    import shoulder_drake.forces._asfe_completion as comp

    prob = ForceProblem.from_paths(anatomy, sweep[2], arm_weight(sweep[2].pose, hand_load_N=20.0),
                                   glenoid=anatomy.glenoid, disable=("SSP1", "SSP2"))
    crit = RatioCriterion(limits=tuple(0.6 * np.asarray(sd.forces.DEFAULT_LIMITS)))
    F = solve_forces(prob, "sum-force2").forces_N  # unconstrained: outside the tighter cone
    assert not crit.evaluate(prob.glenoid, prob.joint_reaction_J_N(F)).stable
    cuff = np.array([i.startswith(("SSP", "ISP", "SSC", "TMIN")) for i in prob.ids])
    full = comp.stabilise(prob, crit, F, cuff)
    monkeypatch.setattr(comp, "STABILISE_MAX_ITER", 3)  # every first run stops at the limit
    short = comp.stabilise(prob, crit, F, cuff)
    assert full is not None and short is not None and short[1] == full[1]
    assert crit.evaluate(prob.glenoid, prob.joint_reaction_J_N(short[0])).stable
    assert np.allclose(short[0], full[0], atol=0.05)
