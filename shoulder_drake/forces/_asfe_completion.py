"""ASFE's completion of stalled runs and its stabilisation (see :mod:`shoulder_drake.forces.asfe`, "Completion",
"Outer loops")."""

from __future__ import annotations

from functools import cached_property

import numpy as np

from .problem import ForceProblem


class _Completer:
    """Nearest balanced forces to a run's, within 0..Fmax, in sum ((dF_i) / Fmax_i)^2 (OSQP).

    One OSQP problem per force problem (the moment rows and bounds do not
    change between runs); each run only updates the linear term.
    """

    def __init__(self, problem: ForceProblem) -> None:
        self.problem = problem
        self.fmax = np.where(problem.enabled, problem.fmax_N, 0.0)
        self._solver = None

    @cached_property
    def feasible(self) -> bool:
        """Can any forces within 0..Fmax balance the load (the exact LP)?  Asked only once a run stalls."""
        from .criteria import balance_feasible

        return balance_feasible(self.problem)

    def _setup(self):
        import osqp
        import scipy.sparse as sp

        K = self.problem.n
        up = np.where(self.fmax > 0, 1.0, 0.0)
        # Variables y = F / Fmax (unit scale); a disabled segment has the bounds 0..0.
        A = sp.csc_matrix(np.vstack([self.problem.moment_arms_m.T * self.fmax, np.eye(K)]))
        rhs = -self.problem.external_moment_Nm
        solver = osqp.OSQP()
        solver.setup(sp.identity(K, format="csc"), np.zeros(K), A, np.r_[rhs, np.zeros(K)], np.r_[rhs, up],
                     verbose=False, eps_abs=1e-10, eps_rel=1e-10, polishing=True, max_iter=20000)
        return solver

    def __call__(self, F: np.ndarray) -> np.ndarray | None:
        """The completed forces (K,), N, or None when no balanced forces exist or OSQP fails."""
        import osqp

        if not self.feasible:
            return None
        if self._solver is None:
            self._solver = self._setup()
        s = 1.0 / np.where(self.fmax > 0, self.fmax, 1.0)
        self._solver.update(q=-np.asarray(F, float) * s)
        res = self._solver.solve(raise_error=False)
        if res.info.status_val != osqp.SolverStatus.OSQP_SOLVED or res.x is None or not np.all(np.isfinite(res.x)):
            return None
        return np.clip(res.x, 0.0, np.where(self.fmax > 0, 1.0, 0.0)) * self.fmax


#: Halvings of an interval of a load-dependent table that :func:`_leaves` may make (2^5 = 32 pieces).
DEPTH = 5


def _piece(stability, a: float, b: float, tight: bool):
    """The ratio criterion of compressions a..b of a load-dependent one: the elementwise smaller
    (``tight``: inside every limit of the piece, so any reaction in it is stable) or larger (a cone
    holding every limit of the piece: none in it is a certificate) of the limits at its two ends."""
    from .stability import RatioCriterion

    la = np.asarray(stability.at(a).limits, float)
    lb = np.asarray(stability.at(b if np.isfinite(b) else a).limits, float)
    return RatioCriterion(tuple((np.minimum if tight else np.maximum)(la, lb)))


def _leaves(problem: ForceProblem, stability, F_lo: np.ndarray, margin_N: float = 0.0):
    """(tight criterion, compression low, high) pieces where balanced forces F_lo <= F <= Fmax are stable.

    A ratio or geometric criterion is one piece (if its cone admits any).  A
    load-dependent one (limits linear in compression between its rows,
    clamped beyond) is searched interval by interval of its table: an
    interval whose loose cone admits nothing is dropped (certainly empty),
    one whose tight cone admits something is kept, and one in between is
    halved, at most :data:`DEPTH` times.  LPs only (HiGHS).
    """
    from .stability import LoadDependentRatioCriterion

    if not isinstance(stability, LoadDependentRatioCriterion):
        return [(stability, 0.0, np.inf)] if _piece_feasible(problem, stability, 0.0, np.inf, F_lo, margin_N) else []
    c = [float(x) for x in stability.compressions_N]

    def search(a: float, b: float, depth: int):
        if not _piece_feasible(problem, _piece(stability, a, b, False), a, b, F_lo, 0.0):
            return []
        tight = _piece(stability, a, b, True)
        if _piece_feasible(problem, tight, a, b, F_lo, margin_N):
            return [(tight, a, b)]
        if depth == 0 or not np.isfinite(b):
            return []
        m = 0.5 * (a + b)
        return search(a, m, depth - 1) + search(m, b, depth - 1)

    out = search(0.0, c[0], 0) + search(c[-1], np.inf, 0)
    for a, b in zip(c[:-1], c[1:]):
        out += search(a, b, DEPTH)
    return out


def _cone_rows(problem: ForceProblem, crit, c_lo: float, c_hi: float, margin_N: float):
    """Unit rows G F <= g0 of a cone (``margin_N`` inside) and of c_lo <= compression <= c_hi."""
    from .criteria import _stability_rows

    G, g0 = _stability_rows(problem, crit)
    norm = np.maximum(np.linalg.norm(G, axis=1), 1e-12)
    G, g0 = G / norm[:, None], g0 / norm - margin_N
    # compression C(F) = -n . (U^T F + Fe) = cU . F + cE
    cU = -(problem.lines_of_action @ problem.glenoid.normal)
    cE = -float(problem.external_force_J_N @ problem.glenoid.normal)
    rows, rhs = [G], [g0]
    if c_lo > 0:
        rows.append(-cU[None]), rhs.append([cE - c_lo])
    if np.isfinite(c_hi):
        rows.append(cU[None]), rhs.append([c_hi - cE])
    return np.vstack(rows), np.concatenate([np.ravel(r) for r in rhs])


def stabilise(problem: ForceProblem, stability, F: np.ndarray, cuff: np.ndarray,
              margin_N: float = 0.05) -> tuple[np.ndarray, bool] | None:
    """Nearest balanced forces to ``F`` within 0..Fmax that keep the joint stable (OSQP).

    Nearest in sum ((F'_i - F_i) / Fmax_i)^2.  First with the ``cuff``
    segments (K,) bool held at or above their forces in ``F`` (the
    supplement only adds to the rotator cuff, as the thesis's does), then,
    if that set is empty, without.  The cone's rows are moved ``margin_N``
    inside so that the answer passes the criterion's own test.  A
    load-dependent ratio criterion is solved per compression interval of its
    table, inside every limit of the piece (:func:`_leaves`), and the nearest
    piece's answer kept.

    Returns
    -------
    (forces (K,), N; True when the cuff-only-adds restriction held), or None when no such forces exist or
    OSQP fails.
    """
    import osqp
    import scipy.sparse as sp

    K = problem.n
    fmax = np.where(problem.enabled, problem.fmax_N, 0.0)
    s = np.where(fmax > 0, fmax, 1.0)
    y_run = np.clip(np.asarray(F, float) / s, 0.0, np.where(fmax > 0, 1.0, 0.0))
    up = np.where(fmax > 0, 1.0, 0.0)
    rhs = -problem.external_moment_Nm
    for restricted in (True, False):
        lo = np.where(cuff & restricted, y_run, 0.0)
        best, best_d = None, np.inf
        for crit, c_lo, c_hi in _leaves(problem, stability, lo * fmax, margin_N):
            G, g0 = _cone_rows(problem, crit, c_lo, c_hi, margin_N)
            A = sp.csc_matrix(np.vstack([problem.moment_arms_m.T * fmax, np.eye(K), G * fmax]))
            solver = osqp.OSQP()
            solver.setup(sp.identity(K, format="csc"), -y_run, A, np.r_[rhs, lo, np.full(len(G), -np.inf)],
                         np.r_[rhs, up, g0], verbose=False, eps_abs=1e-10, eps_rel=1e-10, polishing=True,
                         max_iter=40000)
            res = solver.solve(raise_error=False)
            if res.info.status_val != osqp.SolverStatus.OSQP_SOLVED or res.x is None or not np.all(np.isfinite(res.x)):
                continue
            F_out = np.clip(res.x, lo, up) * fmax
            d = float(np.sum((F_out / s - y_run) ** 2))
            if d < best_d and stability.evaluate(problem.glenoid, problem.joint_reaction_J_N(F_out)).stable:
                best, best_d = F_out, d
        if best is not None:
            return best, restricted
    return None


def _piece_feasible(problem: ForceProblem, crit, c_lo: float, c_hi: float, F_lo: np.ndarray,
                    margin_N: float = 0.0) -> bool:
    """Balanced forces F_lo <= F <= Fmax inside the piece's cone and compressions?  (An LP, HiGHS.)"""
    from scipy.optimize import linprog

    fmax = np.where(problem.enabled, problem.fmax_N, 0.0)
    G, g0 = _cone_rows(problem, crit, c_lo, c_hi, margin_N)
    res = linprog(np.zeros(problem.n), A_ub=G, b_ub=g0, A_eq=problem.moment_arms_m.T,
                  b_eq=-problem.external_moment_Nm, bounds=list(zip(np.minimum(F_lo, fmax), fmax)), method="highs")
    return res.status == 0


def _stable_set_exists(problem: ForceProblem, stability) -> bool:
    """Can any forces within 0..Fmax balance the load with a stable joint?  (Exact LPs.)

    False only with a certificate: no interval of compressions of a
    load-dependent table (halved down to 1/32 where needed, :func:`_leaves`)
    admits balanced forces inside the cone holding every limit of it.
    """
    from .stability import LoadDependentRatioCriterion

    zero = np.zeros(problem.n)
    if _leaves(problem, stability, zero):
        return True
    if not isinstance(stability, LoadDependentRatioCriterion):
        return False
    c = [float(x) for x in stability.compressions_N]

    def loose(a: float, b: float, depth: int) -> bool:
        if not _piece_feasible(problem, _piece(stability, a, b, False), a, b, zero):
            return False
        if depth == 0 or not np.isfinite(b):
            return True
        m = 0.5 * (a + b)
        return loose(a, m, depth - 1) or loose(m, b, depth - 1)

    return loose(0.0, c[0], 0) or loose(c[-1], np.inf, 0) or any(loose(a, b, DEPTH) for a, b in zip(c[:-1], c[1:]))
