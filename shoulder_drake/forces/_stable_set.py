"""Does a stable, balanced set of muscle forces exist?  Exact LPs over the stability cone (HiGHS).

A ratio or geometric criterion is one convex cone: one LP.  A load-dependent
ratio criterion (limits linear in compression between the rows of its table,
clamped beyond) is not convex; it is searched interval by interval of its
table, each piece with the compression held in it: the piece's *loose* cone
(each direction's larger limit at its two ends) holds every limit of the
piece, so "none in it" is a certificate; its *tight* cone (the smaller) lies
inside every limit, so any balanced forces in it are stable.  A piece where
the two disagree is halved, at most :data:`DEPTH` times.  Used by ASFE's
stabilisation (:func:`._asfe_completion.stabilise`) and by
:func:`.criteria.balance_feasible`.
"""

from __future__ import annotations

import numpy as np

from .problem import ForceProblem

#: Halvings of an interval of a load-dependent table that :func:`_search` may make (2^5 = 32 pieces).
DEPTH = 5


def _piece(stability, a: float, b: float, tight: bool):
    """The ratio criterion of compressions a..b of a load-dependent one: the elementwise smaller
    (``tight``: inside every limit of the piece, so any reaction in it is stable) or larger (a cone
    holding every limit of the piece: none in it is a certificate) of the limits at its two ends."""
    from .stability import RatioCriterion

    la = np.asarray(stability.at(a).limits, float)
    lb = np.asarray(stability.at(b if np.isfinite(b) else a).limits, float)
    return RatioCriterion(tuple((np.minimum if tight else np.maximum)(la, lb)))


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


def _piece_feasible(problem: ForceProblem, crit, c_lo: float, c_hi: float, F_lo: np.ndarray,
                    margin_N: float = 0.0) -> bool:
    """Balanced forces F_lo <= F <= Fmax inside the piece's cone and compressions?  (An LP, HiGHS.)"""
    from scipy.optimize import linprog

    fmax = np.where(problem.enabled, problem.fmax_N, 0.0)
    G, g0 = _cone_rows(problem, crit, c_lo, c_hi, margin_N)
    res = linprog(np.zeros(problem.n), A_ub=G, b_ub=g0, A_eq=problem.moment_arms_m.T,
                  b_eq=-problem.external_moment_Nm, bounds=list(zip(np.minimum(F_lo, fmax), fmax)), method="highs")
    return res.status == 0


def _search(problem: ForceProblem, stability, F_lo: np.ndarray, margin_N: float = 0.0):
    """(tight pieces where balanced forces F_lo <= F <= Fmax are stable, undecided): the module's search.

    A piece is (tight criterion, compression low, high).  ``undecided`` is
    True when a piece halved as far as allowed (or an unbounded end piece)
    still admits forces in its loose cone but not in its tight one.
    """
    from .stability import LoadDependentRatioCriterion

    if not isinstance(stability, LoadDependentRatioCriterion):
        ok = _piece_feasible(problem, stability, 0.0, np.inf, F_lo, margin_N)
        return ([(stability, 0.0, np.inf)] if ok else []), False
    c = [float(x) for x in stability.compressions_N]
    undecided = False

    def search(a: float, b: float, depth: int):
        nonlocal undecided
        if not _piece_feasible(problem, _piece(stability, a, b, False), a, b, F_lo, 0.0):
            return []
        tight = _piece(stability, a, b, True)
        if _piece_feasible(problem, tight, a, b, F_lo, margin_N):
            return [(tight, a, b)]
        if depth == 0 or not np.isfinite(b):
            undecided = True
            return []
        m = 0.5 * (a + b)
        return search(a, m, depth - 1) + search(m, b, depth - 1)

    out = search(0.0, c[0], 0) + search(c[-1], np.inf, 0)
    for a, b in zip(c[:-1], c[1:]):
        out += search(a, b, DEPTH)
    return out, undecided


def stable_leaves(problem: ForceProblem, stability, F_lo: np.ndarray, margin_N: float = 0.0):
    """(tight criterion, compression low, high) pieces where balanced forces F_lo <= F <= Fmax are stable."""
    return _search(problem, stability, F_lo, margin_N)[0]


def stable_set_exists(problem: ForceProblem, stability) -> bool:
    """Can any forces within 0..Fmax balance the load with a stable joint?  (Exact LPs.)

    False only with a certificate: no piece of compressions (halved down to
    1/32 of a table interval where needed) admits balanced forces inside the
    cone holding every limit of it.
    """
    leaves, undecided = _search(problem, stability, np.zeros(problem.n))
    return bool(leaves) or undecided
