"""The compiled string solver and assembly kernels (issue 14) against their readable references.

:func:`shoulder_drake.wrapping.compiled.solve_fields` runs the same sequential-QP
loop as :func:`shoulder_drake.wrapping.solver.solve_strings`, with the bodies as
arrays; the wrapper uses it.  Same problem in, the same strings out (to rounding:
sums taken in another order), on the default model and on the one-joint model
(sheath tunnels, clearance balls on both bones).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import shoulder_drake as sd
from shoulder_drake.anatomy.sheaths import Sheath
from shoulder_drake.wrapping._solve_kernel import _tube_point
from shoulder_drake.wrapping.exits import span_ends
from shoulder_drake.wrapping.solver import Chain, solve_strings
from shoulder_drake.wrapping.wrapper import Wrapper


def _evaluators(bodies, tunnels):
    """The compiled solver's bodies and tunnels as the reference solver's evaluators."""
    def field(b):
        def f(X):
            phi, g = b.field.evaluate(X @ b.R)
            return phi - b.offset_m, g @ b.R.T
        return f

    def tube(t):
        def f(X):
            phi, g = t.sheath.evaluate(X @ t.R)
            return phi, g @ t.R.T
        return f

    return [field(b) for b in bodies], [(tube(t), t.members, t.sheath.radius_m) for t in tunnels]


def _lengths(chain, A, B, nodes):
    return np.array([np.linalg.norm(np.diff(np.vstack([A[j], nodes[s:s + n], B[j]]), axis=0), axis=1).sum()
                     for j, (s, n) in enumerate(zip(chain.start, chain.counts))])


def _compare(w: Wrapper, idx, elevations_rad, node_tol_m=1e-7):
    """At each elevation, one sweep step (1 deg, warm-started from the pose before) solved both ways."""
    for e in elevations_rad:
        R_prev, R = sd.Pose(0.0, e - np.radians(1.0), 0.0).R_JH, sd.Pose(0.0, e, 0.0).R_JH
        before = w.continuation(idx, R_prev)[0].result
        X0 = w.carry(idx, before.nodes, R_prev, R, before.phi)
        chain, A, B, bodies, holes, tunnels = w.problem(idx, R)
        fast = w.solve(idx, R, X0).result
        evs, tubes = _evaluators(bodies, tunnels)
        ref = solve_strings(chain, X0, A, B, evs, w.options.solver, holes, tubes)
        assert np.array_equal(fast.converged, ref.converged) and np.array_equal(fast.failed, ref.failed), e
        # Rounding can move a cycle-broken segment's (slow, linear) convergence by an iteration or two.
        assert np.all(np.abs(fast.iterations - ref.iterations) <= np.maximum(2, ref.iterations // 10)), \
            (e, fast.iterations, ref.iterations)
        # The same strings, to within the stopping tolerance (2e-7 m; a segment whose cycle was broken stops
        # where its merit stalls, which rounding can shift along the string), and the same lengths.
        assert np.abs(fast.nodes - ref.nodes).max() < node_tol_m, e
        assert np.allclose(fast.phi, ref.phi, atol=node_tol_m, rtol=0), e
        assert np.allclose(_lengths(chain, A, B, fast.nodes), _lengths(chain, A, B, ref.nodes), atol=1e-7, rtol=0), e


def test_compiled_solver_matches_the_reference_on_the_default_model(anatomy):
    """The one joint: sheath tunnels (BICL's groove and pulley, with their curvature in the QP) and clearance
    balls cut from both bones."""
    w = Wrapper(anatomy)
    _compare(w, list(range(len(w.ids))), np.radians([20.0, 70.0, 115.0]))


@pytest.mark.slow
def test_compiled_solver_matches_the_reference_on_the_bare_model():
    """The model before issue 12 (still an option): rigid registration, bare bones, no sheaths."""
    a = sd.load_anatomy(warp_scapula=False)
    w = Wrapper(a, sd.WrapOptions(articular=None, sheaths=False, origin_clearance_m=5e-3))
    _compare(w, list(range(len(w.ids))), np.radians([1.0, 30.0]))


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2 ** 32 - 1), st.integers(2, 6))
def test_compiled_tube_matches_the_sheath(seed, n):
    rng = np.random.default_rng(seed)
    line = np.cumsum(rng.normal(scale=4e-3, size=(n, 3)), axis=0)
    sh = Sheath(name="t", body="humerus", segments=("X",), centre_line=line, radius_m=2.5e-3,
                funnel_slope=float(rng.uniform(0.1, 1.0)), funnel_length_m=float(rng.uniform(3e-3, 1e-2)))
    pts = line[rng.integers(0, n, 40)] + rng.normal(scale=6e-3, size=(40, 3))
    phi, grad = sh.evaluate(pts)
    g = np.empty((1, 3))
    for p, ph, gr in zip(pts, phi, grad):
        # (near the funnel's end phi and its gradient grow without bound: relative agreement there)
        assert np.isclose(_tube_point(line, sh.radius_m, sh.funnel_slope, sh.funnel_length_m, p, g), ph,
                          rtol=1e-12, atol=1e-12)
        assert np.allclose(g[0], gr, rtol=1e-9, atol=1e-9)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2 ** 32 - 1), st.lists(st.integers(1, 12), min_size=1, max_size=5), st.integers(2, 3))
def test_span_ends_match_their_definition(seed, counts, nb):
    """Exit = last node on the humerus (or on a sheath, if later); far end = next node touching anything."""
    rng = np.random.default_rng(seed)
    chain = Chain.from_counts(counts)
    touch = rng.random((chain.n_nodes, nb)) < 0.25
    e, q, at_sheath = span_ends(touch, chain.start, chain.counts)
    for j, (s, n) in enumerate(zip(chain.start, chain.counts)):
        t = touch[s:s + n]
        hum = max([i + 1 for i in range(n) if t[i, 0]], default=0)
        sh = max([i + 1 for i in range(n) if t[i, 2:].any()], default=0)
        exit_ = sh if sh > hum else hum
        assert (e[j], at_sheath[j]) == (exit_, sh > hum)
        assert q[j] == next((i + 1 for i in range(exit_, n) if t[i].any()), n + 1)


def test_a_cycle_the_flip_test_misses_is_broken(anatomy):
    """ISP3 stepped from 30 to 45 deg internal rotation at the side: its steps went round a 17-step cycle
    (unjudged steps that did not turn back, the trust radius doubling after each judged one) and it was
    "not converged" after 300 iterations, 0.28 mm from the path solved from rest.  Both solvers now
    judge every step of a segment still moving after ``_STRICT_ITERATIONS`` that has had one rejected."""
    w = Wrapper(anatomy)
    idx = [w.ids.index("ISP3")]
    R30, R45 = sd.Pose(0.0, 0.0, np.radians(30.0)).R_JH, sd.Pose(0.0, 0.0, np.radians(45.0)).R_JH
    s30 = w.continuation(idx, R30)[0].result
    warm = w.continuation(idx, R45, X_start=s30.nodes, R_start=R30)[0].result
    cold = w.continuation(idx, R45)[0].result
    assert warm.converged.all() and cold.converged.all()
    # The same string (a cycle-broken stop can sit a few um along it: same length).
    chain, A, B, bodies, holes, tunnels = w.problem(idx, R45)
    assert np.abs(warm.nodes - cold.nodes).max() < 1e-5
    assert np.allclose(_lengths(chain, A, B, warm.nodes), _lengths(chain, A, B, cold.nodes), atol=1e-7, rtol=0)
    # The reference solver, from the compiled one's last warm start.
    R42 = sd.Pose(0.0, 0.0, np.radians(42.0)).R_JH
    s42 = w.continuation(idx, R42, X_start=s30.nodes, R_start=R30)[0].result
    X0 = w.carry(idx, s42.nodes, R42, R45, s42.phi)
    evs, tubes = _evaluators(bodies, tunnels)
    ref = solve_strings(chain, X0, A, B, evs, w.options.solver, holes, tubes)
    assert ref.converged.all() and np.abs(ref.nodes - cold.nodes).max() < 1e-5
    assert np.allclose(_lengths(chain, A, B, ref.nodes), _lengths(chain, A, B, cold.nodes), atol=1e-7, rtol=0)
