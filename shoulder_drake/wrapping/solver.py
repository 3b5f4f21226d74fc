"""Batched discretised-string solver: shortest paths around signed distance fields.

Every muscle segment is a string of interior nodes x_1..x_n between fixed
end points x_0 (insertion) and x_{n+1} (origin).  The solver minimises

    E = sum_i |x_{i+1} - x_i|^2          subject to  phi_b(x_i) >= 0

for every wrapping body b.  Minimising the sum of squares (not the length)
makes the problem well posed: at the optimum the nodes are equally spaced
along the shortest path and free nodes are collinear.  (Minimising the plain
length lets nodes bunch and chords cut through the bone.)

One sequential-QP iteration linearises the constraints, phi + g . d >= 0,
and solves the QP for all segments at once with a primal-dual active-set
loop whose equality constraints are enforced by a stiff quadratic penalty.
All segments' nodes form one chain with breaks, so every linear system is
block tridiagonal (3 x 3 blocks) and one block-Cholesky elimination along
the chain solves it, whatever the number of segments (compiled:
:mod:`._string_kernel`; :mod:`._string_reference` is the numpy version with
LAPACK's banded ``pbsv``, the test oracle).  A per-segment trust
radius bounds the step; nodes that end a step inside a body are projected
back along the field gradient.  Where the constraints are not smooth (two
bodies meeting in a crease, a sheath's mouth) the plain step can cycle
between two active sets: a segment whose steps turn back three times in a
row has its steps judged by an exact-penalty merit (string energy plus
penetration depths), a step that does not lower it being undone and the
segment's trust radius halved.  Stopping rule: the largest full QP step is
below ``tol`` (or, for a segment whose cycle was broken, its steps stay
under 10 um while its merit stalls) and no node is deeper than ``10 tol``
inside a body.

Entry points: :func:`solve_strings` relaxes a batch of strings given as a
:class:`Chain` against arbitrary body evaluators: the readable reference
and test oracle of :func:`.compiled.solve_fields`, the same loop compiled
for bodies that are distance fields, which :meth:`.Wrapper.solve` calls
(it returns a :class:`Solved`); :func:`.compiled.string_path` is the
general one-string form for fixed obstacles given as distance fields.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, NamedTuple, Sequence

import numpy as np

from .._repr import summary_repr
from ..errors import SolverError

#: A body evaluator: points (m, 3) in J -> (phi (m,), gradient (m, 3) in J).
BodyEval = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]


@dataclass(frozen=True, kw_only=True)
class SolverSettings:
    """Numerical settings of the string solver (SI units).

    Attributes
    ----------
    tol_m : float, m
        Stop when the largest node step and the deepest penetration are below this.
    max_iterations : int
        SQP iterations before reporting "not converged".
    trust_m : float, m
        Largest node displacement per iteration.
    penalty : float
        Stiffness of the active constraints relative to the string (dimensionless).
    active_margin_m : float, m
        Nodes closer than this to a body carry its linearised constraint.
    """

    tol_m: float = 2e-7
    max_iterations: int = 300
    trust_m: float = 4e-3
    penalty: float = 1e6
    active_margin_m: float = 1.5e-3


@dataclass(frozen=True, kw_only=True, eq=False, repr=False)
class Chain:
    """Topology of the stacked strings.

    Attributes
    ----------
    counts : (K,) int
        Interior nodes per segment.
    seg : (M,) int
        Segment of each node.
    first, last : (M,) bool
        Node is first/last of its segment.
    start : (K,) int
        Index of each segment's first node.
    """

    counts: np.ndarray
    seg: np.ndarray
    first: np.ndarray
    last: np.ndarray
    start: np.ndarray

    __repr__ = summary_repr

    @classmethod
    def from_counts(cls, counts: Sequence[int]) -> "Chain":
        c = np.asarray(counts, dtype=np.int64)
        start = np.r_[0, np.cumsum(c)[:-1]]
        seg = np.repeat(np.arange(len(c)), c)
        first = np.zeros(int(c.sum()), bool)
        last = np.zeros(int(c.sum()), bool)
        first[start] = True
        last[start + c - 1] = True
        return cls(counts=c, seg=seg, first=first, last=last, start=start)

    @property
    def n_nodes(self) -> int:
        return int(self.counts.sum())


@dataclass(frozen=True, kw_only=True, eq=False, repr=False)
class SolveResult:
    """Raw solver output: nodes and per-segment status.

    Attributes
    ----------
    nodes : (M, 3) float, m
        Interior nodes in J (the frame of the body evaluators).
    phi : (M, n_bodies) float, m
        Signed distances of the nodes to each body at the solution.
    iterations : (K,) int
        Iterations until each segment stopped moving.
    converged : (K,) bool
    failed : (K,) bool
        The segment's linear system was not positive definite (a block of
        the chain solve, e.g. from non-finite field gradients): it was
        frozen at its last valid nodes and is never ``converged``.
    """

    nodes: np.ndarray
    phi: np.ndarray
    iterations: np.ndarray
    converged: np.ndarray
    failed: np.ndarray

    __repr__ = summary_repr


class Solved(NamedTuple):
    """One batched solve with the end points it used (what :meth:`.Wrapper.solve` returns).

    Attributes
    ----------
    chain : Chain
    A_J : (K, 3) float, m
        Insertions in J at the solved pose.
    B_J : (K, 3) float, m
        Origins in J.
    result : SolveResult
    """

    chain: Chain
    A_J: np.ndarray
    B_J: np.ndarray
    result: SolveResult


def solve_strings(
    chain: Chain,
    X0: np.ndarray,
    A: np.ndarray,
    B: np.ndarray,
    bodies: Sequence[BodyEval],
    settings: SolverSettings = SolverSettings(),
    holes: Sequence[tuple[int, np.ndarray, float]] = (),
    tunnels: Sequence[tuple[BodyEval, np.ndarray, float]] = (),
) -> SolveResult:
    """Relax all strings from the initial nodes ``X0`` (M, 3).

    Parameters
    ----------
    chain : Chain
    X0 : (M, 3) float, m, initial interior nodes in J.
    A, B : (K, 3) float, m, insertion and origin of each segment in J.
    bodies : sequence of evaluators, one per wrapping body.
    settings : SolverSettings
    holes : sequence of (body, centres (K, 3) with NaN rows for none, radius m)
        Per-segment balls cut out of a body (CSG difference, continuous):
        used around attachments so the string can reach a point that a
        thin edge would otherwise hide.
    tunnels : sequence of (evaluator, members (K,) bool, radius m)
        Per-segment constraints ``phi >= 0`` that hold a segment inside a
        sheath (:class:`shoulder_drake.anatomy.sheaths.Sheath`), added as
        further constraint columns after the bodies; nodes of other
        segments are unconstrained there.  Their ``phi`` is not 1-Lipschitz
        (the funnel), so they are always evaluated exactly.

    Returns
    -------
    SolveResult
        Segments that converge early are frozen: later iterations only
        work on the segments still moving.
    """
    X = np.array(X0, dtype=float)
    n_bodies = len(bodies)
    radii = [float(t[2]) for t in tunnels]
    K, M, nb = len(chain.counts), chain.n_nodes, len(bodies) + len(tunnels)
    mu, tol = settings.penalty, settings.tol_m
    iterations = np.zeros(K, np.int64)
    converged = np.zeros(K, bool)
    failed = np.zeros(K, bool)
    phi = np.empty((M, nb))
    grad = np.empty((M, nb, 3))
    far_margin = settings.active_margin_m

    def evaluate(rows: np.ndarray, moved: np.ndarray | None = None) -> None:
        """Refresh phi at nodes ``rows``; with ``moved`` (their step lengths),
        nodes that stay far from a body keep the 1-Lipschitz lower bound
        phi - |step| instead of a field evaluation (most nodes of long,
        free spans), so only nodes that may reach the active margin are
        evaluated."""
        for t, (f, members, _) in enumerate(tunnels):
            b = n_bodies + t
            inside = members[chain.seg[rows]]
            phi[rows[~inside], b] = 1.0  # not held by this sheath
            grad[rows[~inside], b] = 0.0
            r = rows[inside]
            if len(r):
                phi[r, b], grad[r, b] = f(X[r])
        for b, f in enumerate(bodies):
            if moved is None:
                r = rows
            else:
                bound = phi[rows, b] - moved
                far = bound > far_margin
                phi[rows[far], b] = bound[far]
                r = rows[~far]
            if len(r):
                phi[r, b], grad[r, b] = f(X[r])
        for b, centres, radius in holes:
            C = centres[chain.seg[rows]]
            has = ~np.isnan(C[:, 0])
            if not has.any():
                continue
            r_ = rows[has]
            d_vec = X[r_] - C[has]
            dist = np.linalg.norm(d_vec, axis=1)
            cut = radius - dist  # signed distance of the region outside the ball, negated
            m = cut > phi[r_, b]
            phi[r_[m], b] = cut[m]
            grad[r_[m], b] = -d_vec[m] / np.maximum(dist[m], 1e-12)[:, None]

    everything = np.arange(M)
    evaluate(everything)
    # Initial projection of penetrating nodes (cold starts begin inside bones).
    for _ in range(50):
        deep = phi < -tol
        if not deep.any():
            break
        for b in range(nb):
            m = deep[:, b]
            g = grad[m, b]
            X[m] -= (phi[m, b] / np.maximum((g * g).sum(1), 1e-12))[:, None] * g * 1.05
        evaluate(np.flatnonzero(deep.any(axis=1)))
    active = phi < 1e-9
    trust = np.full(K, settings.trust_m)
    last_step = np.zeros((M, 3))
    cut = np.zeros(K, bool)  # the segment has had a step rejected
    flips = np.zeros(K, np.int64)  # consecutive steps that turned back
    for it in range(settings.max_iterations):
        moving = ~converged & ~failed
        if not moving.any():
            break
        rows = np.flatnonzero(moving[chain.seg])
        first, last, seg = chain.first[rows], chain.last[rows], chain.seg[rows]
        Xr = X[rows]
        prev_all = np.empty_like(Xr)
        next_all = np.empty_like(Xr)
        prev_all[1:], next_all[:-1] = Xr[:-1], Xr[1:]
        prev_all[first] = A[seg[first]]
        next_all[last] = B[seg[last]]
        rhs0 = -2.0 * (2.0 * Xr - prev_all - next_all)
        ph, gr = phi[rows], grad[rows]
        cand = ph < settings.active_margin_m
        act = active[rows]  # a copy (fancy indexing): restored below if the step is undone
        Dx = tunnel_curvature(rhs0, ph, gr, act, radii, n_bodies) if len(tunnels) else None
        delta, bad_node = _inner(first, rhs0, ph, gr, cand, act, mu, tol, _MAX_INNER, Dx)
        bad = -1 if bad_node < 0 else int(seg[bad_node])
        if bad >= 0:
            # The system is block diagonal by segment, so only the segment holding the
            # failing pivot is affected: freeze it (explicit failure, never "converged")
            # and redo this iteration for the others, leaving their results intact.
            failed[bad] = True
            iterations[bad] = it + 1
            continue
        # Per-segment trust radius.
        step = np.linalg.norm(delta, axis=1)
        seg_max = np.zeros(K)
        np.maximum.at(seg_max, seg, step)
        scale = np.minimum(1.0, trust / np.maximum(seg_max, 1e-300))
        delta *= scale[seg][:, None]
        X_old, phi_old = Xr, ph  # copies already (fancy indexing); the inner QP does not write ph
        X[rows] += delta
        evaluate(rows, np.linalg.norm(delta, axis=1))
        # Project nodes that went inside back onto the surface (one Newton step per body).
        inside = phi[rows] < -tol
        if inside.any():
            for b in range(nb):
                m = rows[inside[:, b]]
                g = grad[m, b]
                X[m] -= (phi[m, b] / np.maximum((g * g).sum(1), 1e-12))[:, None] * g
            evaluate(rows[inside.any(axis=1)])
        # Steps that keep turning back on the last one (a cycle: at non-smooth constraints, a crease
        # or a sheath's mouth, the plain step can flip between two active sets for ever) are accepted
        # only if they lower the segment's exact-penalty merit (string energy plus penetration depths);
        # else the step is undone and the trust radius cut to half of it.  Other steps are taken as
        # they come (judging every step slows the common case: a projection can raise the merit).
        prev = last_step[rows]
        dot, prev2, now2 = (np.bincount(seg, weights=v, minlength=K)
                            for v in ((delta * prev).sum(1), (prev * prev).sum(1), (delta * delta).sum(1)))
        reverses = dot < -_REVERSAL_COS * np.sqrt(prev2 * now2)
        flips = np.where(reverses & moving, flips + 1, np.where(moving, 0, flips))
        tiny = seg_max * scale < tol
        # After _STRICT_ITERATIONS, a segment that has had a step rejected has every step judged (a cycle
        # the flip test misses would go round until max_iterations).
        strict = cut & (it >= _STRICT_ITERATIONS)
        ok = ((flips < _CYCLE_FLIPS) & ~strict) | tiny | ~moving
        need = moving & ~tiny & ((flips >= _CYCLE_FLIPS) | cut)  # the merit only where a step is judged
        settled = np.zeros(K, bool)
        if need.any():
            sub = need[seg]
            m_old = _merit(chain, rows[sub], X_old[sub], phi_old[sub], A, B, K, tol)
            m_new = _merit(chain, rows[sub], X[rows[sub]], phi[rows[sub]], A, B, K, tol)
            ok |= need & (m_new <= m_old + _MERIT_SLACK)
            # A segment that has had a step rejected, whose steps stay below STALL_STEP_TOLS x tol while
            # its merit falls by a relative MERIT_RTOL or less, is converged too: those steps move its
            # length by less than 1e-10 m (a cycle broken by the trust radius converges only linearly).
            settled = need & ok & cut & (m_old - m_new < _MERIT_RTOL * m_old) & (seg_max < _STALL_STEP_TOLS * tol)
        undo = ~ok[seg]
        if undo.any():
            r_ = rows[undo]
            X[r_] = X_old[undo]
            evaluate(r_)  # rare: the fields again rather than a copy of every gradient each iteration
            act[undo] = active[rows][undo]
            keep = ~undo
            last_step[rows[keep]] = delta[keep]
        else:
            last_step[rows] = delta
        active[rows] = act
        taken = seg_max * scale
        cut |= moving & ~ok
        grow = moving & ok & cut & (scale < 1.0)  # an accepted step the radius cut short
        trust = np.where(moving & ~ok, 0.5 * taken, np.where(grow, np.minimum(settings.trust_m, 2.0 * trust), trust))
        depth = np.zeros(K)
        np.maximum.at(depth, seg, np.maximum(0.0, -phi[rows].min(axis=1)))
        iterations[moving] = it + 1
        # Converged on the full QP step (not the trust-limited one, which a shrinking radius makes small).
        converged |= moving & ok & ((seg_max < tol) | settled) & (depth < 10 * tol)
    evaluate(everything)  # exact distances everywhere for the caller (contacts, clearance)
    return SolveResult(nodes=X, phi=phi.copy(), iterations=iterations, converged=converged, failed=failed)


#: Active-set passes per SQP iteration at the most.
_MAX_INNER = 12
#: Weight of the penetration depth in the step-acceptance merit, m^2 per m: larger than any
#: contact multiplier of the string energy (at most 4 x node spacing, ~1e-2).
_MERIT_WEIGHT = 1.0
#: A step may raise the merit by this much (round-off of the energy sums), m^2.
_MERIT_SLACK = 1e-15
#: A step whose cosine with the last one is below minus this turns back ...
_REVERSAL_COS = 0.5
#: ... and this many turns in a row are a cycle, whose steps are then judged by the merit.
_CYCLE_FLIPS = 3
#: Iterations after which a segment that has had a step rejected has every step judged by the merit (ISP3
#: at 45 deg internal rotation went round a 17-step cycle until the 300th iteration; judging every step
#: from the first rejection on slows segments that converge anyway: DEL5's median 26 -> 110 iterations).
_STRICT_ITERATIONS = 100
#: Relative merit decrease per step below which a slowly moving segment counts as settled ...
_MERIT_RTOL = 1e-9
#: ... if its full QP step is also below this many stopping tolerances (10 um).
_STALL_STEP_TOLS = 50.0


def _merit(chain: Chain, rows: np.ndarray, Xr: np.ndarray, phir: np.ndarray, A: np.ndarray, B: np.ndarray,
           K: int, tol: float) -> np.ndarray:
    """(K,) exact-penalty merit of the segments whose nodes ``rows`` (whole segments, in chain order) are
    at ``Xr`` (R, 3) with distances ``phir`` (R, n_bodies): sum of squared chords plus ``_MERIT_WEIGHT``
    x the summed penetration depths beyond ``tol``; 0 for the other segments."""
    seg = chain.seg[rows]
    nxt = np.empty_like(Xr)
    nxt[:-1] = Xr[1:]
    last = chain.last[rows]
    nxt[last] = B[seg[last]]
    e = ((nxt - Xr) ** 2).sum(1)
    first = chain.first[rows]
    e[first] += ((Xr[first] - A[seg[first]]) ** 2).sum(1)
    # Depths below the stopping tolerance are not counted: the projection step leaves them (a step
    # along a curved surface goes that deep at second order), and counting them rejects good steps.
    e += _MERIT_WEIGHT * np.maximum(0.0, -phir - tol).sum(1)
    return np.bincount(seg, weights=e, minlength=K)


def tunnel_curvature(rhs0: np.ndarray, ph: np.ndarray, gr: np.ndarray, act: np.ndarray,
                     radii: Sequence[float], n_bodies: int) -> np.ndarray:
    """(R, 3, 3) the sheaths' share of the Lagrangian's Hessian at the nodes' current state.

    A sheath's constraint ``phi = r - dist`` is concave (its inside is convex), so its linearisation
    is softer than the tube: a string lying along the wall slides round it in the QP step and comes
    back, for ever (BICL along its groove).  The missing stiffness is ``-lambda hess(phi) = lambda
    (I - t t^T - n n^T) / dist``; it is taken as ``lambda (I - g g^T / |g|^2) / r`` with the tunnel's
    radius ``r`` for the distance (its smallest value, so never softer than the tube) and ``lambda =
    max(0, -rhs0 . g) / |g|^2``, the multiplier that balances the string's own force, for each
    sheath constraint active at the node.  Obstacles need none: their linearisation is stiffer than
    their surface, which only shortens the steps.

    rhs0 : (R, 3) the string's force -dE/dx; ph, gr, act : (R, nb), (R, nb, 3), (R, nb) as the inner QP's;
    radii : the tunnels' radii (m), for the columns after the ``n_bodies`` bodies.
    """
    Dx = np.zeros((len(rhs0), 3, 3))
    for t, radius in enumerate(radii):
        b = n_bodies + t
        m = act[:, b]
        if not m.any():
            continue
        g = gr[m, b]
        g2 = np.maximum((g * g).sum(1), 1e-300)
        lam = np.maximum(0.0, -(rhs0[m] * g).sum(1)) / g2
        Dx[m] += (lam / radius)[:, None, None] * (np.eye(3) - g[:, :, None] * g[:, None, :] / g2[:, None, None])
    return Dx


def _inner(first, rhs0, ph, gr, cand, act, mu, tol, max_inner, Dx=None):
    """The active-set QP of one SQP iteration, compiled (:mod:`._string_kernel`): (step (R, 3), the first
    node whose block is not positive definite or -1); ``act`` (R, nb) is updated in place.

    The matrix 2 L + penalties is positive definite for any finite input, so a bad block means
    non-finite gradients or distances; the caller marks that segment failed (an explicit status)
    rather than raising, because one bad segment must not discard the others of the batch.
    :func:`._string_reference.inner_numpy` is the readable reference.
    """
    from ._string_kernel import inner_qp

    if len(first) and not first[0]:  # the chain solve starts a string at the first row
        raise SolverError("the rows of the string solver's inner QP must start with a segment's first node "
                          "(an internal error; please report it).")
    Dx = np.zeros((len(first), 3, 3)) if Dx is None else np.ascontiguousarray(Dx, dtype=float)
    return inner_qp(np.ascontiguousarray(first), np.ascontiguousarray(rhs0), np.ascontiguousarray(ph),
                    np.ascontiguousarray(gr), np.ascontiguousarray(cand), act, float(mu), float(tol), int(max_inner),
                    Dx)


__all__ = ["Chain", "SolverSettings", "SolveResult", "Solved", "solve_strings", "BodyEval"]
