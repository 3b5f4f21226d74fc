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
   other than c that still matters (|V_j| above the tolerance and at least
   ``redistribution_min_fraction`` of |V_c|) and has protagonists (active,
   m_ij opposing V_j), the antagonists' moment A_j may be at most
   ``redistribution_margin`` x the protagonists' P_j; where it is larger,
   the antagonists' trial forces are scaled by margin * P_j / A_j (repeated
   until no component is aggravated, at most 20 passes).  *Choices:* a
   component with no protagonist in the active set is left to the loops in
   which it becomes the largest (scaling its antagonists to zero would
   stall the algorithm); this is where ASFE's co-contraction comes from.
   Components far smaller than V_c are not redistributed against either
   (they too are left to later loops): a residual of a few per cent on one
   axis otherwise vetoed the step on the main one until the run stalled.
5. Increment (Equ. 21): dF = ``shrink`` * F_trial; cumulative forces are
   clipped at Fmax and a segment that reaches Fmax is switched off for the
   rest of the run (Equ. 20).
6. Update V; error = |V| (Equ. 22).  Stop with ``converged`` when
   |V| <= ``tolerance`` * |M_ext| (default 0.1 %; |M_ext + F0 m| when the
   ground-level cuff forces F0 start it off larger).  A run that cannot
   reach it (no segment can act, a full pass changed nothing, |V| has not
   fallen by 5 % within 50 loops, or ``max_loops``) stops there.  *Choice:*
   a healthy run lowers |V| by about 5 % per loop; one that crawls at a
   hundredth of that (the active set fights itself) used to run on to the
   2000-loop cap, and with the completion below nothing is gained by it.

Continuity (*choices*, issue 13).  The thesis's tests are all-or-nothing:
a segment whose moment arm on an axis crosses zero switches from opposing
to aggravating, and a segment whose potential crosses ``threshold`` x the
mean joins group A with its whole PCSA share.  Between neighbouring poses
that changed the recruitment, and the forces jumped (e.g. ISP2's plane
moment arm +0.1 -> -0.2 mm between 13 and 14 deg took 68 N off it).  Here
the roles are graded: a segment opposes V_j with weight
clip(-sign(V_j) m_ij / ``role_band_m``, 0, 1) (1 beyond 3 mm, as before),
its membership of group A is that weight times a linear ramp of width
``threshold_ramp`` around the threshold (0.2, two steps of the sweep), and
its share in step 3 is the membership weight times R_i.  The mean
potential is weighted the same way.  Redistribution scales a segment by
the factors of the axes it is an antagonist on, to the same graded
weights.  Away from the bands this is the thesis's algorithm exactly.
The band is 3 mm (it was 1 mm): moment arms cross zero at 1-1.5 mm per
degree (BICL's axial arm -0.3 -> +0.3 mm between 66 and 68 deg, DEL6's
elevation arm -0.3 -> +0.4 mm between 78 and 79 deg), so a 1 mm band was
crossed within a step of 2 deg and BICL jumped 3 -> 40 N, DEL6 0 -> 50 N.

Completion (*choice*).  A run that stops short of the tolerance on a load
that some forces within 0..Fmax can balance (an exact LP) is completed:
its forces are moved to the nearest balanced forces within their bounds,
nearest in sum ((F_i - F_run,i) / Fmax_i)^2 (a QP, OSQP).  ASFE's
recruitment stays (the run has usually done > 95 % of the work; the share
left is recorded as ``completion_fraction``), and a run never fails only
because the greedy loop stalled in the last per cent.  Without it the
thresholds that stalled dropped out of the sweep, and the kept solution
jumped to another threshold's pattern between neighbouring poses.
``ASFEParameters(completion=False)`` restores the plain loop.

Outer loops:

* Threshold sweep over ``thresholds`` (0.2-1.4 by 0.1): the thesis keeps
  the converged run with the smallest joint resultant R = |sum F_i u_i +
  F_ext|.  *Choice*: a soft minimum, the mean of the converged runs'
  forces weighted by exp(-(R_t - R_min) / (``threshold_blend`` R_min))
  (15 %: runs within ten per cent or so of the smallest count, the others
  vanish; 5 % left two more segment-force jumps in the 2 deg study, 20-30 %
  no fewer).  Every run is balanced, so every mixture is, and its resultant
  is at most the weighted mean of theirs.  The hard minimum switched
  between two thresholds' patterns of similar resultant from one pose to
  the next.  ``threshold`` in ``details`` is the smallest run's.
* Stability: if a criterion is given and the kept solution is unstable,
  an exact LP first asks whether any forces within 0..Fmax balance the
  load with a stable joint; if none do, the result is ``infeasible`` with
  that certificate (the balanced, unstable forces are kept for
  inspection).  With load-dependent limits (linear between tabulated
  compressions) that is one LP per interval of the table, with the
  compression held in the interval and each direction's larger limit at
  its two ends: a cone holding every limit of the interval, so "none" is
  still a certificate; an interval where that cone admits forces but the
  one of the smaller limits does not is halved (at most 5 times).  Otherwise the rotator cuff is supplemented, in one
  of two ways (``supplement``):

  - ``ladder`` (the thesis): every cuff segment starts from a ground-level
    force x * Fmax, x raised by ``supplement_step`` up to
    ``supplement_max``, and the sweep is rerun.  At the first stable level
    the supplement is refined between that level and the last balanced
    unstable one (*choice*): the two solutions are mixed (both balanced, so
    every mixture is) and the mixture bisected to the stability limit; x
    is interpolated the same way.
  - ``nearest`` (*choice*, the default): the kept solution is moved to the
    nearest balanced, stable forces within bounds, nearest in sum ((dF_i) /
    Fmax_i)^2, with every cuff segment held at or above its force (the
    supplement only adds to the cuff, as the thesis's does; if that set is
    empty the restriction is dropped).  A QP (OSQP).  The reported
    supplement fraction is the cuff's added force over the cuff's summed
    Fmax (x itself for a uniform ground level).  Why not the ladder: the
    first stable level is not monotone in pose (the rerun sweep picks
    another threshold's pattern at each level: x 0.08 -> 0.15 -> 0.12
    between 78, 80 and 82 deg, the reaction 629 -> 1001 -> 876 N), and a
    uniform ground level is not always a direction that stabilises (with
    the supraspinatus torn the remaining cuff's shear grows with its
    compression: at 45 deg and 20 N no level up to 50 % was stable, though
    stable forces exist).  The projection is continuous in the pose.
  - ``stabilise`` (with ``ladder``): a solution no level made stable is
    moved as under ``nearest``.  ``details["stabilised"]`` and
    ``details["stabilise_shift"]`` (the move's activation norm) say when
    it happened; ``ASFEParameters(supplement="ladder", stabilise=False)``
    returns the ladder's last solution with ``stable = False``, as the
    thesis would.

If no threshold run converges, the result is ``infeasible`` only when an
exact LP confirms that no forces within their bounds balance the load;
otherwise ASFE itself failed and the result is ``not_converged`` (only
possible with ``completion=False``).

The main loop runs compiled (``_asfe_kernel.run_one``, numba); the numpy
version :func:`._asfe_reference._run_numpy` is the readable reference and the test oracle.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ._asfe_completion import _Completer
from ._stable_set import stable_set_exists
from .problem import ForceProblem
from .results import ForceSolution, make_solution


#: How the rotator-cuff supplement is sized (module docstring, "Outer loops").
SUPPLEMENTS = ("nearest", "ladder")


@dataclass(frozen=True, kw_only=True)
class ASFEParameters:
    """ASFE's parameters; defaults are the thesis's values (SPEC §3) and the choices of the module docstring.

    Attributes
    ----------
    thresholds : group-A thresholds of the sweep (fractions of the mean potential moment)
    shrink : step fraction of the trial forces per main loop (Equ. 21)
    tolerance : stop when |V| <= tolerance x the starting moment
    max_loops : main-loop cap
    stall_loops, stall_drop : a run has stalled when |V| has not fallen by ``stall_drop`` (a fraction) within
        ``stall_loops`` loops (a healthy run falls by about ``shrink`` per loop)
    redistribution_margin : antagonists may give at most this fraction of the protagonists' moment
    redistribution_min_fraction : components smaller than this fraction of |V_c| are not redistributed against
    role_band_m : m, moment arms below this are graded roles (opposing / aggravating), not all-or-nothing
    threshold_ramp : width of the linear group-A membership ramp around the threshold
    supplement : ``nearest`` (the least cuff supplement that stabilises, a QP) or ``ladder`` (the thesis's
        uniform ground level raised step by step)
    supplement_step, supplement_max : the rotator-cuff ground level's ladder (fractions of Fmax)
    threshold_blend : width of the soft minimum over the threshold runs, a fraction of the smallest resultant
        (0: keep the single smallest, the thesis's rule)
    completion : complete stalled runs to the nearest balanced forces (module docstring)
    stabilise : move a solution the whole supplement ladder left unstable to the nearest stable balanced forces
        (module docstring)
    """

    thresholds: tuple[float, ...] = tuple(np.round(np.arange(0.2, 1.4001, 0.1), 10))
    shrink: float = 0.05
    tolerance: float = 1e-3
    max_loops: int = 2000
    stall_loops: int = 50
    stall_drop: float = 0.05
    redistribution_margin: float = 0.9
    redistribution_min_fraction: float = 0.1
    role_band_m: float = 3e-3
    threshold_ramp: float = 0.2
    supplement_step: float = 0.01
    supplement_max: float = 0.5
    completion: bool = True
    stabilise: bool = True
    threshold_blend: float = 0.15
    supplement: str = "nearest"

    def __post_init__(self) -> None:
        if self.supplement not in SUPPLEMENTS:
            raise InputError(f"supplement must be one of {list(SUPPLEMENTS)}, given {self.supplement!r}.")
        th = np.asarray(self.thresholds, float)
        if th.ndim != 1 or len(th) == 0 or not np.all(np.isfinite(th)) or np.any(th < 0):
            raise InputError(f"thresholds must be a non-empty sequence of finite values >= 0, given {self.thresholds!r}.")
        for name, lo, hi in (("shrink", 0.0, 1.0), ("tolerance", 0.0, 1.0), ("redistribution_margin", 0.0, 1.0),
                             ("supplement_step", 0.0, 1.0), ("supplement_max", 0.0, 1.0)):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and lo < v <= hi):
                raise InputError(f"{name} must lie in ({lo:g}, {hi:g}], given {v!r}.")
        for name in ("redistribution_min_fraction", "role_band_m", "threshold_ramp", "stall_drop", "threshold_blend"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and 0.0 <= v < 1.0):
                raise InputError(f"{name} must lie in [0, 1), given {v!r}.")
        for name in ("max_loops", "stall_loops"):
            v = getattr(self, name)
            if not (isinstance(v, (int, np.integer)) and v >= 1):
                raise InputError(f"{name} must be an integer >= 1, given {v!r}.")


@dataclass
class _Runs:
    forces: np.ndarray  # (T, K)
    status: list[str]  # converged / infeasible / not_converged, after completion
    loops: np.ndarray  # (T,)
    reason: list[str]
    completion: np.ndarray  # (T,) share of the starting moment left to the completion (0: the loop converged)


def _tolerance(problem: ForceProblem, F0: np.ndarray, p: ASFEParameters) -> float:
    """Stop tolerance on |V|, N m: ``tolerance`` x the moment the run starts with.

    That is |M_ext|, or the imbalance of the ground-level cuff forces when it
    is larger -- with the arm hanging M_ext is zero, and a tolerance relative
    to it alone could never be met once the cuff supplement is switched on.
    """
    return p.tolerance * _start_moment(problem, F0)


#: Reasons by status code (0 converged; 1-4 infeasible; 5-6 not converged).
REASONS = (
    "|V| <= tolerance",
    "no free segment opposes the largest imbalance",
    "the active set cannot reduce the imbalance",
    "redistribution left no force to apply",
    "forces stopped changing before balance",
    "stalled: |V| did not fall by stall_drop within stall_loops loops",
    "max_loops loops without reaching the tolerance",
)


def _start_moment(problem: ForceProblem, F0: np.ndarray) -> float:
    """|M_ext| or |M_ext + F0 m|, whichever is larger (N m; at least 1e-9)."""
    return max(float(np.linalg.norm(problem.external_moment_Nm)),
               float(np.linalg.norm(problem.external_moment_Nm + np.minimum(F0, problem.fmax_N) @ problem.moment_arms_m)),
               1e-9)


def _runs(problem: ForceProblem, thresholds: np.ndarray, F0: np.ndarray, p: ASFEParameters,
          numpy: bool = False, completer: _Completer | None = None) -> _Runs:
    """All threshold runs (compiled kernel, or :func:`_run_numpy`), each completed where it stalled."""
    from .._aot import kernel

    run_one = kernel(".forces._asfe_kernel:run_one", jit="run_one_checked")

    # Writable copies: a read-only array is its own numba type, and a problem's arrays are read-only
    # or not depending on whether it was pickled (a worker process), which would compile a second kernel.
    m = np.array(problem.moment_arms_m, dtype=float)
    fmax = np.array(problem.fmax_N, dtype=float)
    M_ext, F0_k = np.array(problem.external_moment_Nm, float), np.array(F0, float)
    able = problem.enabled & (fmax > 0)
    R = problem.pcsa_m2 / problem.pcsa_m2.max()
    tol = _tolerance(problem, F0, p)
    start = _start_moment(problem, F0)
    forces, status, loops, reason, share = [], [], [], [], []
    for th in thresholds:
        if numpy:
            from ._asfe_reference import _run_numpy

            F, code, n = _run_numpy(problem, float(th), np.asarray(F0, float), p)
        else:
            F, code, n = run_one(m, fmax, able, R, M_ext, F0_k, float(th), p.shrink, tol, p.max_loops,
                                 p.stall_loops, p.stall_drop, p.redistribution_margin, p.role_band_m,
                                 p.threshold_ramp, p.redistribution_min_fraction)
        left = 0.0
        if code == 0:
            st, why = "converged", f"|V| <= tolerance {tol:.3g} N m"
        else:
            st = "infeasible" if code <= 4 else "not_converged"
            why = REASONS[code]
            if p.completion:
                completer = completer or _Completer(problem)
                F_c = completer(F)
                if F_c is not None:
                    left = float(np.linalg.norm(problem.external_moment_Nm + F @ problem.moment_arms_m)) / start
                    F, st, why = F_c, "converged", f"completed ({why}; {100 * left:.2g} % of the moment left)"
        forces.append(np.asarray(F, float))
        status.append(st)
        loops.append(n)
        reason.append(why)
        share.append(left)
    return _Runs(np.array(forces), status, np.array(loops, np.int64), reason, np.array(share))


def _sweep(problem: ForceProblem, F0: np.ndarray, p: ASFEParameters, completer: _Completer | None = None):
    """Run the threshold sweep; (best index or None, runs, kept forces or None).

    Best = the converged run with the smallest resultant; the kept forces
    are the soft minimum over the converged runs (module docstring), which
    is that run's forces when ``threshold_blend`` is 0.
    """
    runs = _runs(problem, np.asarray(p.thresholds, float), F0, p, completer=completer)
    ok = np.array([st == "converged" for st in runs.status])
    if not ok.any():
        return None, runs, None
    R = np.linalg.norm(problem.joint_reaction_J_N(runs.forces), axis=1)
    R = np.where(ok, R, np.inf)
    best = int(np.argmin(R))
    if p.threshold_blend <= 0:
        return best, runs, runs.forces[best]
    w = np.where(ok, np.exp(-(R - R[best]) / (p.threshold_blend * max(R[best], 1e-9))), 0.0)
    return best, runs, (w / w.sum()) @ runs.forces


def _refine(problem: ForceProblem, stability, F_lo: np.ndarray, F_hi: np.ndarray, iterations: int = 30) -> float:
    """Smallest mixture weight lam in (0, 1] with (1 - lam) F_lo + lam F_hi stable (F_hi stable), by bisection."""
    lo, hi = 0.0, 1.0
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        F = (1.0 - mid) * F_lo + mid * F_hi
        if stability.evaluate(problem.glenoid, problem.joint_reaction_J_N(F)).stable:
            hi = mid
        else:
            lo = mid
    return hi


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
        ``supplement_sweeps``, ``thresholds_converged`` (runs that met the
        tolerance by themselves), ``thresholds_completed`` and
        ``completion_fraction`` (share of the moment the completion balanced
        in the kept run; 0 when its loop converged) and, when the supplement
        was refined between two levels, ``supplement_levels`` (the two) and
        ``supplement_mixture``; when the nearest stable forces were taken,
        ``stabilised`` (``cuff supplement only`` or ``all segments``) and
        ``stabilise_shift``.  ``infeasible`` with a stability criterion and
        a balanced solution: ``stop_reason`` names the LP certificate that
        no stable balanced forces exist (the forces are the unstable ones).
    """
    p = params or ASFEParameters()
    if not isinstance(p, ASFEParameters):
        raise InputError(f"params must be ASFEParameters or None, given {type(params).__name__}.")
    t0 = time.perf_counter()
    F0 = np.zeros(problem.n)
    completer = _Completer(problem) if p.completion else None
    best, runs, F_best = _sweep(problem, F0, p, completer)
    total = int(runs.loops.sum())
    sweeps = 1
    x = 0.0
    extra: dict = {}
    rc = problem.rotator_cuff & problem.enabled
    certificate = None
    if best is not None and stability is not None and problem.glenoid is not None and rc.any():
        ev = stability.evaluate(problem.glenoid, problem.joint_reaction_J_N(F_best))
        n_steps = int(round(p.supplement_max / p.supplement_step))
        if not ev.stable and not stable_set_exists(problem, stability):
            n_steps, certificate = 0, ("no forces within 0..Fmax balance the load with a stable joint "
                                       "(LP certificate)")
        if p.supplement == "nearest":
            n_steps = 0
        k = 0
        F_prev, x_prev = F_best, 0.0
        while not ev.stable and k < n_steps:  # raise the ground level step by step (thesis)
            k += 1
            level = k * p.supplement_step
            cand, cr, F_cand = _sweep(problem, np.where(rc, level * problem.fmax_N, 0.0), p, completer)
            sweeps += 1
            total += int(cr.loops.sum())
            if cand is None:
                continue
            best, runs, x, F_best = cand, cr, level, F_cand
            ev = stability.evaluate(problem.glenoid, problem.joint_reaction_J_N(F_best))
            if ev.stable:  # refine between the last unstable level and this one (module docstring)
                lam = _refine(problem, stability, F_prev, F_best)
                F_best = (1.0 - lam) * F_prev + lam * F_best
                x = (1.0 - lam) * x_prev + lam * level
                extra = dict(supplement_levels=(x_prev, level), supplement_mixture=lam)
            else:
                F_prev, x_prev = F_best, level
        if not ev.stable and certificate is None and (p.stabilise or p.supplement == "nearest"):
            from ._asfe_completion import stabilise

            out = stabilise(problem, stability, F_best, rc)
            if out is not None:
                moved = float(np.linalg.norm((out[0] - F_best) / np.where(problem.fmax_N > 0, problem.fmax_N, 1.0)))
                # As a ground level: the cuff's added force over the cuff's capacity (x for a uniform level).
                x += float(np.sum(np.maximum(out[0] - F_best, 0.0)[rc]) / np.sum(problem.fmax_N[rc]))
                F_best = out[0]
                extra = dict(extra, stabilised=("cuff supplement only" if out[1] else "all segments"),
                             stabilise_shift=moved)
    common = dict(total_loops=total, supplement_sweeps=sweeps,
                  thresholds_converged=int(sum(st == "converged" and s == 0 for st, s in zip(runs.status,
                                                                                              runs.completion))),
                  thresholds_completed=int(sum(st == "converged" and s > 0 for st, s in zip(runs.status,
                                                                                             runs.completion))))
    if best is None:
        from .criteria import balance_feasible

        feasible = completer.feasible if completer is not None else balance_feasible(problem)
        t = int(np.argmin(np.linalg.norm(problem.external_moment_Nm + runs.forces @ problem.moment_arms_m, axis=1)))
        # Tell "no muscle set can balance this load" (an exact LP) from ASFE
        # itself failing on a load that some forces could balance.
        if feasible:
            st, why = "not_converged", f"ASFE did not balance a feasible load: {runs.reason[t]}"
        else:
            st, why = "infeasible", "no forces within 0..Fmax balance the external moment (LP certificate)"
        return make_solution(problem, "asfe", st, runs.forces[t], stability, time.perf_counter() - t0, supplement=x,
                             threshold=float(p.thresholds[t]), loops=int(runs.loops[t]), stop_reason=why,
                             asfe_reason=runs.reason[t], completion_fraction=0.0, **common)
    if certificate is not None:
        return make_solution(problem, "asfe", "infeasible", F_best, stability, time.perf_counter() - t0,
                             supplement=x, threshold=float(p.thresholds[best]), loops=int(runs.loops[best]),
                             stop_reason=certificate, asfe_reason=runs.reason[best],
                             completion_fraction=float(runs.completion[best]), **common)
    return make_solution(problem, "asfe", "converged", F_best, stability, time.perf_counter() - t0,
                         supplement=x, threshold=float(p.thresholds[best]), loops=int(runs.loops[best]),
                         stop_reason=runs.reason[best], completion_fraction=float(runs.completion[best]),
                         **common, **extra)


__all__ = ["solve_asfe", "ASFEParameters"]
