"""ASFE's completion of stalled runs and its stabilisation (see :mod:`shoulder_drake.forces.asfe`, "Completion",
"Outer loops")."""

from __future__ import annotations

from functools import cached_property

import numpy as np

from .criteria import RETRY_MAX_ITER
from .problem import ForceProblem

#: OSQP iterations of :func:`stabilise`'s first run on a piece (then :data:`~.criteria.RETRY_MAX_ITER` more).
STABILISE_MAX_ITER = 40000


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


def stabilise(problem: ForceProblem, stability, F: np.ndarray, cuff: np.ndarray,
              margin_N: float = 0.05) -> tuple[np.ndarray, bool] | None:
    """Nearest balanced forces to ``F`` within 0..Fmax that keep the joint stable (OSQP).

    Nearest in sum ((F'_i - F_i) / Fmax_i)^2.  First with the ``cuff``
    segments (K,) bool held at or above their forces in ``F`` (the
    supplement only adds to the rotator cuff, as the thesis's does), then,
    if that set is empty, without.  The cone's rows are moved ``margin_N``
    inside so that the answer passes the criterion's own test.  A
    load-dependent ratio criterion is solved per compression interval of its
    table, inside every limit of the piece (:func:`._stable_set.stable_leaves`), and the nearest
    piece's answer kept.

    Returns
    -------
    (forces (K,), N; True when the cuff-only-adds restriction held), or None when no such forces exist or
    OSQP fails.
    """
    import osqp
    import scipy.sparse as sp

    from ._stable_set import _cone_rows, stable_leaves

    K = problem.n
    fmax = np.where(problem.enabled, problem.fmax_N, 0.0)
    s = np.where(fmax > 0, fmax, 1.0)
    y_run = np.clip(np.asarray(F, float) / s, 0.0, np.where(fmax > 0, 1.0, 0.0))
    up = np.where(fmax > 0, 1.0, 0.0)
    rhs = -problem.external_moment_Nm
    for restricted in (True, False):
        lo = np.where(cuff & restricted, y_run, 0.0)
        best, best_d = None, np.inf
        for crit, c_lo, c_hi in stable_leaves(problem, stability, lo * fmax, margin_N):
            G, g0 = _cone_rows(problem, crit, c_lo, c_hi, margin_N)
            A = sp.csc_matrix(np.vstack([problem.moment_arms_m.T * fmax, np.eye(K), G * fmax]))
            solver = osqp.OSQP()
            solver.setup(sp.identity(K, format="csc"), -y_run, A, np.r_[rhs, lo, np.full(len(G), -np.inf)],
                         np.r_[rhs, up, g0], verbose=False, eps_abs=1e-10, eps_rel=1e-10, polishing=True,
                         max_iter=STABILISE_MAX_ITER)
            res = solver.solve(raise_error=False)
            if res.info.status_val == osqp.SolverStatus.OSQP_MAX_ITER_REACHED:
                # The piece admits forces (an LP said so): a cone that barely does can need more iterations.
                # Go on from the last iterate rather than drop the piece (as criteria._solve_qp does).
                solver.update_settings(max_iter=RETRY_MAX_ITER)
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
