"""ASFE, the thesis's algorithm for shoulder force estimation (SPEC §3, thesis ch. 4).

A reference implementation; every choice the thesis leaves open is stated
here and in :class:`ASFEParameters`.

Notation: V = M_ext + sum_i F_i m_i, the remaining imbalance on the motion
axes (elevation, plane of elevation, axial rotation); the muscles must drive
V to zero.  One *main loop*:

1. c = argmax_j |V_j|.
2. Group A: segments opposing V_c (sign m_ic = -sign V_c) whose potential
   moment Fmax_i |m_ic| exceeds ``threshold`` times the mean potential
   moment of all segments opposing V_c.  Group B: segments that oppose all
   three components of V (components with |V_j| below the tolerance do not
   count as opposed or not).  Active = (A | B) minus saturated segments.
3. PCSA-proportional distribution (Equ. 14): F_i = R_i F_u with
   R_i = PCSA_i / PCSA_u (u = the largest segment).  Per component
   F_u,j = -V_j / d_j with d = sum_active R_i m_i; the three are averaged
   (the thesis's "force averaging") *with weights d_j^2*, which is the
   least-squares F_u = -(V . d) / |d|^2 and guarantees that every 5 % step
   lowers |V| (*choice*: the plain mean let one component with a small d_j
   dominate, the imbalance then cycled between components and the forces
   grew without bound, e.g. DEL1 over 570 N at 40 deg elevation).  If the
   weighted value is not positive, F_u,c is used.
4. Redistribution against antagonists (Equ. 16-19): in every component j
   with |V_j| above the tolerance that has protagonists (active, m_ij
   opposing V_j), they must out-moment the antagonists (active, m_ij along
   V_j).  Where they do not, the antagonists' trial forces are scaled by
   ``redistribution_margin`` * P_j / A_j; repeated until no such component is
   aggravated (at most 20 passes); component c itself is never scaled
   against, so its protagonists are only reduced where they aggravate
   another component that has protagonists of its own.  *Choice:* a component with no
   protagonist in the active set is left to the loops in which it becomes
   the largest (scaling its antagonists to zero would stall the algorithm);
   this is where ASFE's co-contraction comes from.
5. Increment (Equ. 21): dF = ``shrink`` * F_trial; cumulative forces are
   clipped at Fmax and a segment that reaches Fmax is switched off for the
   rest of the run (Equ. 20).
6. Update V; error = |V| (Equ. 22).  Stop with ``converged`` when
   |V| <= ``tolerance`` * |M_ext| (default 0.1 %; |M_ext + F0 m| when the
   ground-level cuff forces F0 start it off larger), ``infeasible`` when no
   segment can act (the active set is empty, or a full pass changed nothing),
   ``not_converged`` after ``max_loops`` or when |V| has not fallen by
   0.01 % for ``stall_loops`` loops (forces growing in the null space of
   the moment arms).

Outer loops:

* Threshold sweep over ``thresholds`` (0.2-1.4 by 0.1): the converged run
  with the smallest joint resultant |sum F_i u_i + F_ext| is kept.
* Stability: if a criterion is given and the kept solution is unstable,
  every rotator-cuff segment starts from a ground-level force x * Fmax,
  x raised by ``supplement_step`` up to ``supplement_max``, and the sweep
  is rerun; the first stable solution is returned with x recorded.  If none
  is stable, the last balanced one is returned with ``stable = False``.

If no threshold run converges, the result is ``infeasible`` only when an
exact LP confirms that no forces within their bounds balance the load;
otherwise ASFE itself failed and the result is ``not_converged``.

The main loop runs compiled (``_asfe_kernel.run_one``, numba); the numpy
version :func:`_runs_numpy` is the readable reference and the test oracle.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from .problem import ForceProblem
from .results import ForceSolution, make_solution


@dataclass(frozen=True, kw_only=True)
class ASFEParameters:
    """ASFE's parameters; defaults are the thesis's values (SPEC §3)."""

    thresholds: tuple[float, ...] = tuple(np.round(np.arange(0.2, 1.4001, 0.1), 10))
    shrink: float = 0.05
    tolerance: float = 1e-3
    max_loops: int = 2000
    stall_loops: int = 100
    redistribution_margin: float = 0.9
    supplement_step: float = 0.01
    supplement_max: float = 0.5


@dataclass
class _Runs:
    forces: np.ndarray  # (T, K)
    status: list[str]
    loops: np.ndarray  # (T,)
    reason: list[str]


def _runs_numpy(problem: ForceProblem, thresholds: np.ndarray, F0: np.ndarray, p: ASFEParameters) -> _Runs:
    """All threshold runs at once, in lockstep (arrays (T, K)); each stops on its own.

    The reference implementation in numpy; :func:`_runs` uses the compiled
    kernel, which performs the same steps.
    """
    m = problem.moment_arms_m  # (K, 3)
    fmax = problem.fmax_N
    able = problem.enabled & (fmax > 0)
    R = problem.pcsa_m2 / problem.pcsa_m2.max()  # PCSA ratio to the reference (largest) segment
    T = len(thresholds)
    F = np.tile(np.minimum(F0, fmax), (T, 1))
    off = np.tile(~able, (T, 1)) | (F >= fmax)
    tol = _tolerance(problem, F0, p)
    V = problem.external_moment_Nm + F @ m  # (T, 3)
    status = [""] * T
    reason = [""] * T
    loops = np.zeros(T, np.int64)
    running = np.ones(T, bool)
    m_pos, m_neg = np.maximum(m, 0.0), np.minimum(m, 0.0)
    is_pos, is_neg = (m > 0).astype(float), (m < 0).astype(float)
    th = np.asarray(thresholds, float)[:, None]
    rows = np.arange(T)

    def stop(mask: np.ndarray, st: str, why: str) -> None:
        hit = mask & running
        if hit.any():
            for t in np.flatnonzero(hit):
                status[t], reason[t] = st, why
            running[hit] = False

    best_err = np.full(T, np.inf)
    best_loop = np.zeros(T, np.int64)
    while True:
        err = np.linalg.norm(V, axis=1)
        stop(err <= tol, "converged", f"|V| <= tolerance {tol:.3g} N m")
        improved = err < best_err * (1 - 1e-4)
        best_err = np.where(improved, err, best_err)
        best_loop = np.where(improved, loops, best_loop)
        stop(loops - best_loop > p.stall_loops, "not_converged",
             f"stalled: |V| did not fall for {p.stall_loops} loops")
        stop(loops >= p.max_loops, "not_converged", f"{p.max_loops} loops without reaching the tolerance")
        if not running.any():
            break
        loops[running] += 1
        sig = np.abs(V) > tol / np.sqrt(3)  # (T, 3) components that still matter
        c = np.argmax(np.abs(V), axis=1)  # (T,)
        Vc = V[rows, c]
        mc = m[:, c].T  # (T, K)
        opp_c = (np.sign(mc) == -np.sign(Vc)[:, None]) & (mc != 0) & able
        free = opp_c & ~off
        stop(~free.any(axis=1), "infeasible", "no free segment opposes the largest imbalance")
        potential = fmax * np.abs(mc)
        n_opp = np.maximum(opp_c.sum(1), 1)
        mean_pot = (potential * opp_c).sum(1) / n_opp
        group_a = opp_c & (potential > th * mean_pot[:, None])
        sV = np.sign(V)  # (T, 3)
        # Group B: opposes every significant component (counted with two products).
        sigf = sig.astype(float)
        n_opp_all = (sigf * (sV < 0)) @ is_pos.T + (sigf * (sV > 0)) @ is_neg.T  # (T, K)
        opp_all = (n_opp_all == sig.sum(1)[:, None]) & able
        active = (group_a | opp_all) & ~off
        active = np.where(active.any(1)[:, None], active, free)
        # Equ. 14, per component, then averaged (choices in the module docstring).
        denom = (active * R) @ m  # (T, 3)
        with np.errstate(divide="ignore", invalid="ignore"):
            fu_j = np.where(np.abs(denom) > 1e-15, -V / denom, np.nan)
        fu_c = fu_j[rows, c]
        # Weighted average of the three F_u,j with weights d_j^2: the least-squares
        # F_u = -(V . d) / |d|^2 along d = sum R_i m_i, so every step lowers |V|.
        dd = (denom * denom).sum(1)
        fu = np.where(dd > 0, -(V * denom).sum(1) / np.where(dd > 0, dd, 1.0), np.nan)
        fu = np.where(fu > 0, fu, fu_c)
        stop(~np.isfinite(fu) | (fu <= 0), "infeasible", "the active set cannot reduce the imbalance")
        fu = np.where(running & np.isfinite(fu) & (fu > 0), fu, 0.0)
        trial = active * R * fu[:, None]  # (T, K)
        # Redistribution against antagonists (Equ. 16-19).  The moments on the
        # positive and negative side of each axis are two matrix products.
        for _ in range(20):
            Mp = trial @ m_pos
            Mn = -(trial @ m_neg)
            P = np.where(sV < 0, Mp, Mn)  # protagonists oppose V
            A = np.where(sV < 0, Mn, Mp)
            bad = sig & (A >= P) & (A > 0) & (P > 0)
            bad[rows, c] = False
            if not bad.any():
                break
            # Antagonists of axis j (m_ij along V_j) get the factor of axis j;
            # the product over axes is exp of a sum of logs, as two products.
            L = np.log(np.where(bad, p.redistribution_margin * P / np.where(A > 0, A, 1.0), 1.0))  # (T, 3)
            logf = (L * (sV > 0)) @ is_pos.T + (L * (sV < 0)) @ is_neg.T  # (T, K)
            if not np.any(logf[trial > 0]):
                break
            trial = np.where(trial > 0, trial * np.exp(logf), trial)
        step = p.shrink * trial
        stop(running & (step.max(1) <= 0), "infeasible", "redistribution left no force to apply")
        step[~running] = 0.0
        F_new = np.minimum(F + step, fmax)
        V_new = problem.external_moment_Nm + F_new @ m
        stalled = running & np.all(np.abs(F_new - F) <= 1e-12, axis=1)
        stop(stalled, "infeasible", "forces stopped changing before balance")
        F = F_new
        off |= F >= fmax * (1 - 1e-12)
        V = V_new
    return _Runs(F, status, loops, reason)


def _tolerance(problem: ForceProblem, F0: np.ndarray, p: ASFEParameters) -> float:
    """Stop tolerance on |V|, N m: ``tolerance`` x the moment the run starts with.

    That is |M_ext|, or the imbalance of the ground-level cuff forces when it
    is larger -- with the arm hanging M_ext is zero, and a tolerance relative
    to it alone could never be met once the cuff supplement is switched on.
    """
    ext = float(np.linalg.norm(problem.external_moment_Nm))
    start = float(np.linalg.norm(problem.external_moment_Nm + np.minimum(F0, problem.fmax_N) @ problem.moment_arms_m))
    return p.tolerance * max(ext, start, 1e-9)


def _runs(problem: ForceProblem, thresholds: np.ndarray, F0: np.ndarray, p: ASFEParameters) -> _Runs:
    """All threshold runs with the compiled kernel (same steps as :func:`_runs_numpy`)."""
    from ._asfe_kernel import REASONS, run_one_checked as run_one

    m = np.ascontiguousarray(problem.moment_arms_m, dtype=float)
    fmax = np.ascontiguousarray(problem.fmax_N, dtype=float)
    able = problem.enabled & (fmax > 0)
    R = problem.pcsa_m2 / problem.pcsa_m2.max()
    tol = _tolerance(problem, F0, p)
    forces, status, loops, reason = [], [], [], []
    for th in thresholds:
        F, code, n = run_one(m, fmax, able, R, np.asarray(problem.external_moment_Nm, float),
                             np.asarray(F0, float), float(th), p.shrink, tol, p.max_loops, p.stall_loops,
                             p.redistribution_margin)
        forces.append(F)
        status.append("converged" if code == 0 else "infeasible" if code <= 4 else "not_converged")
        loops.append(n)
        reason.append(f"|V| <= tolerance {tol:.3g} N m" if code == 0 else REASONS[code])
    return _Runs(np.array(forces), status, np.array(loops, np.int64), reason)


def _sweep(problem: ForceProblem, F0: np.ndarray, p: ASFEParameters):
    """Run the threshold sweep; (best index or None, runs).  Best = converged with the smallest resultant."""
    runs = _runs(problem, np.asarray(p.thresholds, float), F0, p)
    best, best_norm = None, np.inf
    for t, st in enumerate(runs.status):
        if st == "converged":
            n = float(np.linalg.norm(problem.joint_reaction_J_N(runs.forces[t])))
            if n < best_norm:
                best, best_norm = t, n
    return best, runs


def solve_asfe(problem: ForceProblem, stability=None, params: ASFEParameters | None = None) -> ForceSolution:
    """Estimate muscle forces with ASFE (module docstring).

    Parameters
    ----------
    problem : ForceProblem
    stability : RatioCriterion, GeometricCriterion or None
        Enables the rotator-cuff supplement loop.
    params : ASFEParameters

    Returns
    -------
    ForceSolution
        ``details`` holds ``threshold``, ``loops`` (main loops of the kept
        run), ``total_loops`` (all runs), ``stop_reason``,
        ``supplement_sweeps`` and ``thresholds_converged``.
    """
    p = params or ASFEParameters()
    t0 = time.perf_counter()
    F0 = np.zeros(problem.n)
    best, runs = _sweep(problem, F0, p)
    total = int(runs.loops.sum())
    sweeps = 1
    x = 0.0
    rc = problem.rotator_cuff & problem.enabled
    if best is not None and stability is not None and problem.glenoid is not None and rc.any():
        ev = stability.evaluate(problem.glenoid, problem.joint_reaction_J_N(runs.forces[best]))
        n_steps = int(round(p.supplement_max / p.supplement_step))
        k = 0
        while not ev.stable and k < n_steps:  # raise the ground level step by step (thesis)
            k += 1
            level = k * p.supplement_step
            cand, cr = _sweep(problem, np.where(rc, level * problem.fmax_N, 0.0), p)
            sweeps += 1
            total += int(cr.loops.sum())
            if cand is None:
                continue
            best, runs, x = cand, cr, level
            ev = stability.evaluate(problem.glenoid, problem.joint_reaction_J_N(runs.forces[best]))
    common = dict(total_loops=total, supplement_sweeps=sweeps,
                  thresholds_converged=int(sum(st == "converged" for st in runs.status)))
    if best is None:
        from .criteria import balance_feasible

        t = int(np.argmin(np.linalg.norm(problem.external_moment_Nm + runs.forces @ problem.moment_arms_m, axis=1)))
        # Tell "no muscle set can balance this load" (an exact LP) from ASFE
        # itself failing on a load that some forces could balance.
        if balance_feasible(problem):
            st, why = "not_converged", f"ASFE did not balance a feasible load: {runs.reason[t]}"
        else:
            st, why = "infeasible", "no forces within 0..Fmax balance the external moment (LP certificate)"
        return make_solution(problem, "asfe", st, runs.forces[t], stability, time.perf_counter() - t0, supplement=x,
                             threshold=float(p.thresholds[t]), loops=int(runs.loops[t]), stop_reason=why,
                             asfe_reason=runs.reason[t], **common)
    return make_solution(problem, "asfe", "converged", runs.forces[best], stability, time.perf_counter() - t0,
                         supplement=x, threshold=float(p.thresholds[best]), loops=int(runs.loops[best]),
                         stop_reason=runs.reason[best], **common)


__all__ = ["solve_asfe", "ASFEParameters"]
