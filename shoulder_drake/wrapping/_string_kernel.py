"""Compiled inner step of the string solver (numba): the active-set QP of one sequential-QP iteration.

:func:`.solver.solve_strings` linearises the body constraints and, for the
nodes still moving, repeats (at most ``max_inner`` times): assemble the
block-tridiagonal system ``2 L + penalties`` (3 x 3 blocks ``D_i = 4 I +
mu sum n n^T`` on the diagonal, ``-2 I`` between neighbouring nodes of one
string), solve it, and update the active set from the predicted distances.
In numpy each pass cost a dozen array calls on a few hundred nodes, which
dominated the solver's own time in a 100-pose sweep (issue 14).  Here the
system is solved by block Cholesky elimination along the chain (the
same factorisation LAPACK's banded ``pbsv`` computes, in another order);
:func:`._string_reference.inner_numpy` is the readable reference and the test oracle.
"""

from __future__ import annotations

import os

from .._cache import numba_cache_dir

os.environ.setdefault("NUMBA_CACHE_DIR", str(numba_cache_dir()))

import numpy as np  # noqa: E402
from numba import njit  # noqa: E402


@njit(cache=True)
def _chol3(S, L):  # pragma: no cover - compiled
    """Lower Cholesky factor L of the 3 x 3 matrix S; False if S is not positive definite."""
    a = S[0, 0]
    if not a > 0.0:
        return False
    L[0, 0] = np.sqrt(a)
    L[1, 0] = S[1, 0] / L[0, 0]
    L[2, 0] = S[2, 0] / L[0, 0]
    b = S[1, 1] - L[1, 0] * L[1, 0]
    if not b > 0.0:
        return False
    L[1, 1] = np.sqrt(b)
    L[2, 1] = (S[2, 1] - L[2, 0] * L[1, 0]) / L[1, 1]
    c = S[2, 2] - L[2, 0] * L[2, 0] - L[2, 1] * L[2, 1]
    if not c > 0.0:
        return False
    L[2, 2] = np.sqrt(c)
    L[0, 1] = 0.0
    L[0, 2] = 0.0
    L[1, 2] = 0.0
    return True


@njit(cache=True)
def _solve3(L, y, out):  # pragma: no cover - compiled
    """out = (L L^T)^-1 y for a lower-triangular 3 x 3 L."""
    z0 = y[0] / L[0, 0]
    z1 = (y[1] - L[1, 0] * z0) / L[1, 1]
    z2 = (y[2] - L[2, 0] * z0 - L[2, 1] * z1) / L[2, 2]
    out[2] = z2 / L[2, 2]
    out[1] = (z1 - L[2, 1] * out[2]) / L[1, 1]
    out[0] = (z0 - L[1, 0] * out[1] - L[2, 0] * out[2]) / L[0, 0]


@njit(cache=True)
def chain_solve(first, D, rhs, x):  # pragma: no cover - compiled
    """Solve (blockdiag(D) - 2 I links) x = rhs along the chain; the first node whose Schur block is not
    positive definite, or -1.  D (M, 3, 3) and rhs (M, 3) are not changed."""
    M = D.shape[0]
    return _chain_solve(first, D, rhs, x, np.empty((M, 3, 3)), np.empty((M, 3)))


@njit(cache=True)
def _chain_solve(first, D, rhs, x, Lf, y):  # pragma: no cover - compiled
    """:func:`chain_solve` with work arrays Lf (M, 3, 3) and y (M, 3)."""
    M = D.shape[0]
    S = np.empty((3, 3))
    t = np.empty(3)
    e = np.empty(3)
    for j in range(M):
        for a in range(3):
            y[j, a] = rhs[j, a]
            for b in range(3):
                S[a, b] = D[j, a, b]
        if not first[j]:
            # S_j = D_j - 4 S_{j-1}^-1,  y_j = b_j + 2 S_{j-1}^-1 y_{j-1}
            for c in range(3):
                e[0] = 0.0
                e[1] = 0.0
                e[2] = 0.0
                e[c] = 1.0
                _solve3(Lf[j - 1], e, t)
                for a in range(3):
                    S[a, c] -= 4.0 * t[a]
            _solve3(Lf[j - 1], y[j - 1], t)
            for a in range(3):
                y[j, a] += 2.0 * t[a]
        if not _chol3(S, Lf[j]):
            return j
    for j in range(M - 1, -1, -1):
        if j + 1 < M and not first[j + 1]:
            for a in range(3):
                t[a] = y[j, a] + 2.0 * x[j + 1, a]
            _solve3(Lf[j], t, x[j])
        else:
            _solve3(Lf[j], y[j], x[j])
    return -1


@njit(cache=True)
def inner_qp(first, rhs0, ph, gr, cand, act, mu, tol, max_inner):  # pragma: no cover - compiled
    """The active-set loop of one SQP iteration (module docstring).

    Parameters
    ----------
    first : (R,) bool, node starts a string
    rhs0 : (R, 3) the string's own force, -dE/dx
    ph, gr : (R, nb) distances and (R, nb, 3) gradients of the linearised constraints
    cand : (R, nb) bool, constraints that may become active
    act : (R, nb) bool, the active set (updated in place)
    mu, tol : penalty and the solver's tolerance (m)
    max_inner : passes at the most

    Returns
    -------
    delta : (R, 3) the step
    bad : the first node whose block is not positive definite, or -1
    """
    R, nb = ph.shape
    D = np.empty((R, 3, 3))
    rhs = np.empty((R, 3))
    delta = np.zeros((R, 3))
    Lf = np.empty((R, 3, 3))
    y = np.empty((R, 3))
    for _ in range(max_inner):
        for i in range(R):
            for a in range(3):
                rhs[i, a] = rhs0[i, a]
                for b in range(3):
                    D[i, a, b] = 4.0 if a == b else 0.0
            for c in range(nb):
                if act[i, c]:
                    for a in range(3):
                        rhs[i, a] -= mu * gr[i, c, a] * ph[i, c]
                        for b in range(3):
                            D[i, a, b] += mu * gr[i, c, a] * gr[i, c, b]
        bad = _chain_solve(first, D, rhs, delta, Lf, y)
        if bad >= 0:
            return delta, bad
        changed = False
        for i in range(R):
            for c in range(nb):
                lin = ph[i, c] + gr[i, c, 0] * delta[i, 0] + gr[i, c, 1] * delta[i, 1] + gr[i, c, 2] * delta[i, 2]
                new = (act[i, c] and lin < 1e-12) or (cand[i, c] and not act[i, c] and lin < -tol)
                if new != act[i, c]:
                    act[i, c] = new
                    changed = True
        if not changed:
            break
    return delta, -1
