"""ASFE's completion of stalled runs (see :mod:`shoulder_drake.forces.asfe`, "Completion")."""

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
