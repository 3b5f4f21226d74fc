"""Static-optimisation criteria solved as QPs with OSQP (SPEC §4).

Variables F (K,) N with 0 <= F <= Fmax and the three moment equations
sum F_i m_i + M_ext = 0.  Objectives (all scaled so the Hessian is O(1)):

* ``sum-force2``       sum F_i^2
* ``sum-stress2``      sum (F_i / PCSA_i)^2
* ``sum-activation2``  sum (F_i / Fmax_i)^2
* ``min-max-stress``   min t subject to F_i / PCSA_i <= t (epigraph), an LP
  solved exactly by HiGHS (scipy.optimize.linprog; OSQP, a first-order
  method, stopped at its iteration limit on it at most poses); then, among
  the forces within ``MIN_MAX_SLACK`` (1 %) of that maximum stress, the
  least sum (F/Fmax)^2 (a QP, OSQP): the LP's optimum is not unique, and
  the pick among its optima jumped between neighbouring poses.  *Choice*:
  one slack at every pose.  Within 0.1 % OSQP failed at some poses and
  the fallback to 1 % at those alone was itself a jump (up to 97 N of
  reaction between 21.5 and 22 deg); the tie-break is continuous in the
  pose only if the same slack is used throughout.  If the 1 % QP fails,
  5 % is tried and ``details["tie_break"]`` says which held.

Optional stability constraints keep the joint reaction in a polyhedral
cone: with compression C(F) = -n . R(F) and shear S(F) = (s . R, a . R),
every edge (k, h) of the criterion's polygon gives k . S <= h C, linear in
F; plus C >= 0.  The status says what OSQP found: ``solved`` (its
``optimal``, kept as ``details["method_status"]``; OSQP's own word is
``details["solver_status"]``), ``infeasible`` (OSQP's primal-infeasibility certificate) or
``not_converged`` (iteration limit, after one continued run of
``RETRY_MAX_ITER`` iterations; inaccurate solution; or a polished
solution whose moment residual exceeds 0.1 % of the external moment).
A run that stops at the iteration limit is first checked by an LP on
the same rows (HiGHS): when no forces satisfy them the status is
``infeasible`` at once, without the continued run.
"""

from __future__ import annotations

import time

import numpy as np
import osqp
import scipy.sparse as sp

from ..errors import InputError
from .problem import ForceProblem
from .results import ForceSolution, make_solution
from .stability import GeometricCriterion, RatioCriterion

QP_METHODS = ("sum-force2", "sum-stress2", "sum-activation2", "min-max-stress")
#: Convex criteria that are not QPs, solved from the sum-activation2 solution (:mod:`.polynomial`).
NLP_METHODS = ("sum-activation3",)
#: Relative slack on the min-max stress within which ``min-max-stress`` breaks ties (module docstring).
MIN_MAX_SLACK = 1e-2

_SETTINGS = dict(verbose=False, eps_abs=1e-9, eps_rel=1e-9, eps_prim_inf=1e-7, eps_dual_inf=1e-7,
                 polishing=True, max_iter=20000, polish_refine_iter=10)
#: OSQP iterations of the one retry after a run that used its ``max_iter`` (continued from its last iterate).
RETRY_MAX_ITER = 200000


def _stability_rows(problem: ForceProblem, criterion) -> tuple[np.ndarray, np.ndarray]:
    """Rows G (k, K) with G F <= g0 that keep the joint reaction inside the criterion's cone."""
    g = problem.glenoid
    if g is None:
        raise InputError("a stability constraint needs the anatomy's glenoid; this problem has none.")
    if isinstance(criterion, RatioCriterion):
        normals, h = criterion.halfspaces()
    elif isinstance(criterion, GeometricCriterion):
        normals, h = criterion.halfspaces(g)
    else:
        raise InputError(f"stability criterion must be ratio or geometric, given {criterion!r}.")
    U, Fe = problem.lines_of_action, problem.external_force_J_N
    # R(F) = U^T F + Fe;  C = -n.R ; S = (s.R, a.R)
    cU, cE = -(U @ g.normal), -(Fe @ g.normal)
    sU = np.column_stack([U @ g.superior, U @ g.anterior])
    sE = np.array([Fe @ g.superior, Fe @ g.anterior])
    # k.S - h C <= 0  ->  (sU k - h cU) . F <= h cE - k.sE
    G = sU @ normals.T - np.outer(cU, h)
    g0 = h * cE - normals @ sE
    # Compression >= 0: -cU . F <= cE
    return np.vstack([G.T, -cU[None]]), np.r_[g0, cE]


def solve_qp(problem: ForceProblem, method: str = "sum-activation2", stability=None) -> ForceSolution:
    """Solve one static-optimisation criterion (see :func:`_solve_qp`).

    A :class:`~.stability.LoadDependentRatioCriterion` is handled by a short
    fixed point: the cone is built from the limits at the compression of the
    previous solution (first the unconstrained one) until the solution is
    stable under the limits at its own compression (at most 5 passes).
    """
    from .stability import LoadDependentRatioCriterion

    if not isinstance(stability, LoadDependentRatioCriterion):
        return _solve_qp(problem, method, stability)
    t0 = time.perf_counter()
    sol = _solve_qp(problem, method, None)
    for _ in range(5):
        if sol.status != "solved" or (problem.glenoid is not None and
                                               stability.evaluate(problem.glenoid, sol.joint_reaction_J_N).stable):
            break
        # Limits at a compression 0.5 % above the last one: they fall with
        # compression, so the next solution (which presses a little harder
        # once constrained) still meets the limits at its own compression.
        sol = _solve_qp(problem, method, stability.at(max(1.005 * sol.compression_N, stability.compressions_N[0])))
    return make_solution(problem, method, sol.status, sol.forces_N, stability, time.perf_counter() - t0,
                         **dict(sol.details))


def _solve_qp(problem: ForceProblem, method: str = "sum-activation2", stability=None,
              stress_cap_Pa: float | None = None) -> ForceSolution:
    """Solve one static-optimisation criterion.

    ``stress_cap_Pa`` (internal) bounds every F_i / PCSA_i: the second,
    tie-breaking stage of ``min-max-stress``.

    Parameters
    ----------
    problem : ForceProblem
    method : one of :data:`QP_METHODS`
    stability : RatioCriterion, GeometricCriterion or None
        If given, the joint reaction is constrained to its cone; the result
        is evaluated with the same criterion.

    Returns
    -------
    ForceSolution
    """
    if method in NLP_METHODS:
        from .polynomial import solve_polynomial

        start = _solve_qp(problem, "sum-activation2", stability)
        rows = None if stability is None else _stability_rows(problem, stability)
        return solve_polynomial(problem, stability, start, rows)
    if method not in QP_METHODS:
        raise InputError(f"method must be one of {list(QP_METHODS + NLP_METHODS)}, given {method!r}.")
    t0 = time.perf_counter()
    K = problem.n
    en = problem.enabled & (problem.fmax_N > 0)
    fmax = np.where(en, problem.fmax_N, 0.0)
    scale = max(float(fmax.max()), 1.0)  # variables x = F / scale are O(1)
    pcsa = problem.pcsa_m2
    stab = None
    if stability is not None:
        G, g0 = _stability_rows(problem, stability)
        norm = np.maximum(np.linalg.norm(G, axis=1), 1e-12)  # unit rows: OSQP converges far better
        stab = (G / norm[:, None] * scale, g0 / norm)
    if method == "min-max-stress":
        return _solve_min_max(problem, stability, scale, fmax, pcsa, stab, en, t0)
    if method == "sum-force2":
        w = np.ones(K)
    elif method == "sum-stress2":
        w = (pcsa.mean() / pcsa) ** 2
    else:
        w = (scale / np.where(fmax > 0, fmax, scale)) ** 2
    P = sp.diags(2.0 * w, format="csc")
    q = np.zeros(K)
    # Moment equations (in N m, scaled): m^T x * scale = -M_ext; bounds 0 <= x <= fmax / scale.
    rows = [problem.moment_arms_m.T * scale, np.eye(K)]
    lo = [-problem.external_moment_Nm, np.zeros(K)]
    cap = fmax if stress_cap_Pa is None else np.minimum(fmax, stress_cap_Pa * pcsa)
    hi = [-problem.external_moment_Nm, cap / scale]
    if stab is not None:
        rows.append(stab[0])
        lo.append(np.full(len(stab[1]), -np.inf))
        hi.append(stab[1])
    A = sp.csc_matrix(np.vstack(rows))
    solver = osqp.OSQP()
    settings = _SETTINGS
    if stress_cap_Pa is not None:  # many bounds active at once: OSQP needs far more iterations there
        settings = dict(_SETTINGS, max_iter=200000, eps_abs=1e-8, eps_rel=1e-8)
    lo_all, hi_all = np.concatenate(lo), np.concatenate(hi)
    solver.setup(P, q, A, lo_all, hi_all, **settings)
    res = solver.solve(raise_error=False)
    iterations = int(res.info.iter)
    if res.info.status_val == osqp.SolverStatus.OSQP_MAX_ITER_REACHED:
        # Near the edge of feasibility OSQP can use up its budget on either side of it.  An LP on the same
        # rows (HiGHS, exact) says which side: no forces at all is infeasible, reported at once; otherwise
        # go on from where the run stopped (OSQP warm-starts from its last iterate), as a cone that barely
        # admits a balance can need twice the usual budget (40,500 iterations at 40 deg with the
        # supraspinatus torn, 33 N in the hand and 0.41 x the default limits).
        if not _rows_feasible(A, lo_all, hi_all):
            return make_solution(problem, method, "infeasible", np.zeros(K), stability, time.perf_counter() - t0,
                                 solver="osqp + highs", solver_status="infeasible (LP on the same rows)",
                                 iterations=iterations, polish=int(res.info.status_polish))
        solver.update_settings(max_iter=RETRY_MAX_ITER)
        res = solver.solve(raise_error=False)
        iterations += int(res.info.iter)
    status_val = res.info.status_val
    x = res.x[:K] if res.x is not None else np.zeros(K)
    if status_val in (osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE, osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE_INACCURATE):
        status, F = "infeasible", np.zeros(K)
    elif status_val == osqp.SolverStatus.OSQP_SOLVED and np.all(np.isfinite(x)):
        F = np.clip(x * scale, 0.0, fmax)
        status = "optimal" if _balanced(problem, F) else "not_converged"
    else:
        status = "not_converged"
        F = np.clip(np.nan_to_num(x) * scale, 0.0, fmax)
    return make_solution(problem, method, status, F, stability, time.perf_counter() - t0,
                         solver="osqp", solver_status=res.info.status, iterations=iterations,
                         polish=int(res.info.status_polish))


def _rows_feasible(A, lo: np.ndarray, hi: np.ndarray) -> bool:
    """Is there an x with lo <= A x <= hi (the QP's own rows)?  An LP, HiGHS."""
    from scipy.optimize import linprog

    A = A.toarray() if sp.issparse(A) else np.asarray(A, float)
    eq = lo == hi
    up, down = ~eq & np.isfinite(hi), ~eq & np.isfinite(lo)
    res = linprog(np.zeros(A.shape[1]), A_ub=np.vstack([A[up], -A[down]]), b_ub=np.r_[hi[up], -lo[down]],
                  A_eq=A[eq] if eq.any() else None, b_eq=lo[eq] if eq.any() else None, bounds=(None, None),
                  method="highs")
    return res.status != 2


def _balanced(problem: ForceProblem, F: np.ndarray) -> bool:
    """Moment residual within 0.1 % of the larger of the external and the muscles' own moments
    (with the arm hanging M_ext is 0 and the cone alone calls for forces)."""
    ref = max(float(np.linalg.norm(problem.external_moment_Nm)),
              float(np.linalg.norm(F @ np.abs(problem.moment_arms_m))))
    return bool(np.linalg.norm(problem.residual(F)) <= max(1e-3 * ref, 1e-6))


def _solve_min_max(problem: ForceProblem, stability, scale, fmax, pcsa, stab, en, t0) -> ForceSolution:
    """min-max-stress: the exact LP, then the tie-break QP within MIN_MAX_SLACK (module docstring)."""
    K = problem.n
    x_lp, lp_status = _min_max_lp(problem, scale, fmax, pcsa, stab)
    if x_lp is None:
        status = "infeasible" if lp_status == "infeasible" else "not_converged"
        return make_solution(problem, "min-max-stress", status, np.zeros(K), stability, time.perf_counter() - t0,
                             solver="highs", solver_status=lp_status)
    F = np.clip(x_lp * scale, 0.0, fmax)
    cap = float(np.max(np.where(en, F / pcsa, 0.0)))
    extra = dict(tie_break="none: the second stage did not solve", max_stress_Pa=cap)
    for slack in (MIN_MAX_SLACK, 5 * MIN_MAX_SLACK):
        second = _solve_qp(problem, "sum-activation2", stability, stress_cap_Pa=cap * (1 + slack) + 1e-9)
        if second.status == "solved":
            F = second.forces_N
            extra["tie_break"] = f"least sum (F/Fmax)^2 within the min-max stress +{100 * slack:g} %"
            break
    status = "optimal" if _balanced(problem, F) else "not_converged"
    return make_solution(problem, "min-max-stress", status, F, stability, time.perf_counter() - t0,
                         solver="highs + osqp", solver_status=lp_status, **extra)


def balance_feasible(problem: ForceProblem, stability=None) -> bool:
    """Can any forces 0 <= F <= Fmax balance the external moment (and, given a stability criterion,
    keep the joint reaction within its limits)?  Exact LPs, HiGHS; with a criterion see
    :mod:`._stable_set` (a load-dependent one is searched over compression)."""
    if stability is not None:
        from ._stable_set import stable_set_exists

        return stable_set_exists(problem, stability)
    from scipy.optimize import linprog

    fmax = np.where(problem.enabled, problem.fmax_N, 0.0)
    res = linprog(np.zeros(problem.n), A_eq=problem.moment_arms_m.T, b_eq=-problem.external_moment_Nm,
                  bounds=list(zip(np.zeros(problem.n), fmax)), method="highs")
    return res.status == 0


def _min_max_lp(problem: ForceProblem, scale: float, fmax: np.ndarray, pcsa: np.ndarray, stab):
    """x (K,) of min t s.t. x_i <= t pcsa_i (x = F / scale), moments, bounds, stability, by HiGHS."""
    from scipy.optimize import linprog

    K = problem.n
    c = np.r_[np.zeros(K), 1.0]
    A_eq = np.c_[problem.moment_arms_m.T * scale, np.zeros(3)]
    b_eq = -problem.external_moment_Nm
    A_ub = [np.c_[np.eye(K), -pcsa[:, None]]]
    b_ub = [np.zeros(K)]
    if stab is not None:
        A_ub.append(np.c_[stab[0], np.zeros(len(stab[0]))])
        b_ub.append(stab[1])
    bounds = [(0.0, f / scale) for f in fmax] + [(0.0, None)]
    res = linprog(c, A_ub=np.vstack(A_ub), b_ub=np.concatenate(b_ub), A_eq=A_eq, b_eq=b_eq, bounds=bounds,
                  method="highs")
    if res.status == 0:
        return res.x[:K], "optimal"
    return None, "infeasible" if res.status == 2 else f"linprog status {res.status}: {res.message}"


__all__ = ["solve_qp", "QP_METHODS", "balance_feasible"]
