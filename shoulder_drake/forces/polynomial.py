"""The polynomial activation criterion sum (F_i / Fmax_i)^p (Crowninshield & Brand 1981), p = 3.

What OpenSim's static-optimisation users commonly run.  With activations
a = F / Fmax in [0, 1] the objective sum a_i^3 is convex on the feasible
set, and the constraints are those of the QP criteria (SPEC §4): the three
moment equations and, optionally, the stability cone (linear in F).  It is
solved by SciPy's SLSQP (sequential least squares programming, a
general nonlinear-programming solver) with the exact gradient, started
from the sum (F/Fmax)^2 solution of the same constraints, which OSQP
provides and which is feasible.  Status: ``solved`` when SLSQP reports
success (or stops because its line search finds no descent, exit mode 8,
at a point that satisfies the KKT conditions to ``KKT_TOL``: with the arm
hanging the objective is ~1e-5 and rounding hides the decrease) and the
moment residual is within 0.1 % (as for the QPs);
``infeasible`` when the QP start is (OSQP's certificate: the constraints
are the same); ``not_converged`` otherwise, with SLSQP's message in
``details["solver_status"]``.
"""

from __future__ import annotations

import time

import numpy as np

from .criteria import _balanced
from .problem import ForceProblem
from .results import ForceSolution, make_solution

#: The exponent of the polynomial criterion.
EXPONENT = 3


def solve_polynomial(problem: ForceProblem, stability, start: ForceSolution, rows) -> ForceSolution:
    """Minimise sum (F/Fmax)^3 from the feasible ``start`` (the sum-activation2 solution of the same rows).

    Parameters
    ----------
    problem : ForceProblem
    stability : the criterion the result is judged by (None: unconstrained)
    start : ForceSolution of ``sum-activation2`` under the same constraints
    rows : (G (k, K), g0 (k,)) stability rows G F <= g0, or None

    Returns
    -------
    ForceSolution with ``method == "sum-activation3"``
    """
    from scipy.optimize import minimize

    t0 = time.perf_counter()
    method = "sum-activation3"
    if start.status != "solved":
        return make_solution(problem, method, start.status, start.forces_N, stability, time.perf_counter() - t0,
                             solver="slsqp (not run: the sum-activation2 start is " + start.status + ")",
                             solver_status=start.status)
    en = problem.enabled & (problem.fmax_N > 0)
    fmax = np.where(en, problem.fmax_N, 0.0)
    idx = np.flatnonzero(en)
    fm = fmax[idx]
    A_eq = problem.moment_arms_m[idx].T * fm  # (3, n) moment of activations
    b_eq = -problem.external_moment_Nm
    # Only the independent moment rows (SLSQP refuses a rank-deficient equality set,
    # e.g. muscles acting on one axis): A a = b  <=>  S V^T a = U^T b on the rows with S > 0.
    U, S, Vt = np.linalg.svd(A_eq, full_matrices=False)
    keep = S > 1e-9 * max(float(S.max()), 1e-300)
    A_r, b_r = S[keep, None] * Vt[keep], U[:, keep].T @ b_eq
    scale = max(float(np.abs(b_r).max(initial=0.0)), float(np.abs(A_r).max(initial=0.0)), 1e-9)
    cons = [{"type": "eq", "fun": lambda a: (A_r @ a - b_r) / scale, "jac": lambda a: A_r / scale}]
    if rows is not None:
        G, g0 = rows
        Ga = G[:, idx] * fm
        gs = np.maximum(np.abs(Ga).max(axis=1), 1e-12)
        # 1 mN inside the cone: SLSQP ends on an active row, and a hair outside it (6e-10 of the ratio at
        # the hanging arm) failed the criterion's own test.
        g_in = g0 - 1e-3 * np.linalg.norm(G, axis=1)
        cons.append({"type": "ineq", "fun": lambda a: (g_in - Ga @ a) / gs, "jac": lambda a: -Ga / gs[:, None]})
    a0 = np.clip(start.forces_N[idx] / fm, 0.0, 1.0)
    f0 = max(float(np.sum(a0 ** EXPONENT)), 1e-12)  # objective O(1) whatever the load
    res = minimize(lambda a: float(np.sum(a ** EXPONENT)) / f0, a0, jac=lambda a: EXPONENT * a ** (EXPONENT - 1) / f0,
                   bounds=[(0.0, 1.0)] * len(idx), constraints=cons, method="SLSQP",
                   options={"maxiter": 500, "ftol": 1e-12})
    kkt = None
    if not res.success and res.status == 8:
        # "Positive directional derivative for linesearch": SLSQP's line search found no descent, which
        # happens at the optimum when rounding hides the decrease (the hanging arm, objective ~1e-5).
        # Accepted only if the point satisfies the KKT conditions (checked below, with the feasibility).
        a = np.clip(res.x, 0.0, 1.0)
        cone = None if rows is None else ((g_in - Ga @ a) / gs, -Ga / gs[:, None])
        kkt = _kkt_residual(EXPONENT * a ** (EXPONENT - 1) / f0, A_r / scale, cone, a)
    F = np.zeros(problem.n)
    F[idx] = np.clip(res.x, 0.0, 1.0) * fm
    ok = (bool(res.success) or (kkt is not None and kkt <= KKT_TOL)) and _balanced(problem, F)
    if rows is not None and ok:
        G, g0 = rows
        ok = bool(np.all(G @ F <= g0 + 1e-6 * max(1.0, float(np.abs(g0).max()))))
    return make_solution(problem, method, "optimal" if ok else "not_converged", F, stability,
                         time.perf_counter() - t0, solver="slsqp", solver_status=str(res.message),
                         iterations=int(res.nit), objective=float(np.sum((F[idx] / fm) ** EXPONENT)),
                         **({} if kkt is None else {"kkt_residual": kkt}))


#: Largest relative KKT residual at which an SLSQP line-search stall counts as optimal.
KKT_TOL = 1e-6


def _kkt_residual(grad: np.ndarray, A_eq: np.ndarray, cone, a: np.ndarray, active_tol: float = 1e-9) -> float:
    """|grad - J^T lam| / |grad| at the best multipliers: free for the equalities ``A_eq a = b``, >= 0 for the
    active inequalities c(a) >= 0 (``cone`` = (c values, c Jacobian) or None, and the bounds 0 <= a <= 1)."""
    from scipy.optimize import lsq_linear

    cols, lo = [A_eq.T], [np.full(len(A_eq), -np.inf)]
    if cone is not None:
        act = cone[0] <= active_tol
        cols.append(cone[1][act].T)
        lo.append(np.zeros(int(act.sum())))
    n = len(a)
    for mask, sign in ((a <= active_tol, 1.0), (a >= 1.0 - active_tol, -1.0)):
        cols.append(sign * np.eye(n)[:, mask])
        lo.append(np.zeros(int(mask.sum())))
    J = np.hstack(cols)
    sol = lsq_linear(J, grad, bounds=(np.concatenate(lo), np.full(J.shape[1], np.inf)), method="bvls")
    return float(np.linalg.norm(J @ sol.x - grad) / max(np.linalg.norm(grad), 1e-300))


__all__ = ["solve_polynomial", "EXPONENT"]
