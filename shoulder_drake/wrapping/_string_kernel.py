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
def chain_solve(first, D, rhs, x):  # pragma: no cover - compiled
    """Solve (blockdiag(D) - 2 I links) x = rhs along the chain; the first node whose Schur block is not
    positive definite, or -1.  D (M, 3, 3) and rhs (M, 3) are not changed."""
    M = D.shape[0]
    return _chain_solve(first, D, rhs, x, np.empty((M, 6)), np.empty((M, 3)))


@njit(cache=True)
def _chain_solve(first, D, rhs, x, Si, y):  # pragma: no cover - compiled
    """:func:`chain_solve` with work arrays Si (M, 6) (the inverse Schur blocks, upper triangle:
    00, 11, 22, 01, 02, 12) and y (M, 3).

    Forward: S_j = D_j - 4 S_{j-1}^-1, y_j = b_j + 2 S_{j-1}^-1 y_{j-1}; S_j is factored (Cholesky: the
    positive-definiteness test) and its inverse kept from the factor (L^-T L^-1), so each node costs a
    few dozen scalar operations and no 3 x 3 solves.  Back: x_j = S_j^-1 (y_j + 2 x_{j+1})."""
    M = D.shape[0]
    for j in range(M):
        a00 = D[j, 0, 0]
        a11 = D[j, 1, 1]
        a22 = D[j, 2, 2]
        a01 = D[j, 1, 0]
        a02 = D[j, 2, 0]
        a12 = D[j, 2, 1]
        b0 = rhs[j, 0]
        b1 = rhs[j, 1]
        b2 = rhs[j, 2]
        if not first[j]:
            p00, p11, p22, p01, p02, p12 = Si[j - 1, 0], Si[j - 1, 1], Si[j - 1, 2], Si[j - 1, 3], Si[j - 1, 4], \
                Si[j - 1, 5]
            a00 -= 4.0 * p00
            a11 -= 4.0 * p11
            a22 -= 4.0 * p22
            a01 -= 4.0 * p01
            a02 -= 4.0 * p02
            a12 -= 4.0 * p12
            q0, q1, q2 = y[j - 1, 0], y[j - 1, 1], y[j - 1, 2]
            b0 += 2.0 * (p00 * q0 + p01 * q1 + p02 * q2)
            b1 += 2.0 * (p01 * q0 + p11 * q1 + p12 * q2)
            b2 += 2.0 * (p02 * q0 + p12 * q1 + p22 * q2)
        if not a00 > 0.0:
            return j
        l00 = np.sqrt(a00)
        l10 = a01 / l00
        l20 = a02 / l00
        t = a11 - l10 * l10
        if not t > 0.0:
            return j
        l11 = np.sqrt(t)
        l21 = (a12 - l20 * l10) / l11
        t = a22 - l20 * l20 - l21 * l21
        if not t > 0.0:
            return j
        l22 = np.sqrt(t)
        m00 = 1.0 / l00
        m11 = 1.0 / l11
        m22 = 1.0 / l22
        m10 = -l10 * m00 * m11
        m21 = -l21 * m11 * m22
        m20 = -(l20 * m00 + l21 * m10) * m22
        Si[j, 0] = m00 * m00 + m10 * m10 + m20 * m20
        Si[j, 1] = m11 * m11 + m21 * m21
        Si[j, 2] = m22 * m22
        Si[j, 3] = m10 * m11 + m20 * m21
        Si[j, 4] = m20 * m22
        Si[j, 5] = m21 * m22
        y[j, 0] = b0
        y[j, 1] = b1
        y[j, 2] = b2
    for j in range(M - 1, -1, -1):
        v0, v1, v2 = y[j, 0], y[j, 1], y[j, 2]
        if j + 1 < M and not first[j + 1]:
            v0 += 2.0 * x[j + 1, 0]
            v1 += 2.0 * x[j + 1, 1]
            v2 += 2.0 * x[j + 1, 2]
        x[j, 0] = Si[j, 0] * v0 + Si[j, 3] * v1 + Si[j, 4] * v2
        x[j, 1] = Si[j, 3] * v0 + Si[j, 1] * v1 + Si[j, 5] * v2
        x[j, 2] = Si[j, 4] * v0 + Si[j, 5] * v1 + Si[j, 2] * v2
    return -1


@njit(cache=True)
def inner_qp(first, rhs0, ph, gr, cand, act, mu, tol, max_inner, Dx):  # pragma: no cover - compiled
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
    Dx : (R, 3, 3) added to each node's diagonal block (the curvature of the sheaths' constraints,
        :func:`.solver.tunnel_curvature`; zeros for none)

    Returns
    -------
    delta : (R, 3) the step
    bad : the first node whose block is not positive definite, or -1
    """
    R, nb = ph.shape
    D = np.empty((R, 3, 3))
    rhs = np.empty((R, 3))
    delta = np.zeros((R, 3))
    Si = np.empty((R, 6))
    y = np.empty((R, 3))
    # The system is block diagonal by string: after the first pass only the strings whose active set
    # changed are assembled and solved again (the others' step would come out the same, to the bit).
    bounds = np.empty(R + 1, np.int64)
    n_str = 0
    for i in range(R):
        if first[i]:
            bounds[n_str] = i
            n_str += 1
    bounds[n_str] = R
    redo = np.ones(n_str, np.bool_)
    for _ in range(max_inner):
        for q in range(n_str):
            if not redo[q]:
                continue
            lo, hi = bounds[q], bounds[q + 1]
            for i in range(lo, hi):
                for a in range(3):
                    rhs[i, a] = rhs0[i, a]
                    for b in range(3):
                        D[i, a, b] = (4.0 if a == b else 0.0) + Dx[i, a, b]
                for c in range(nb):
                    if act[i, c]:
                        for a in range(3):
                            rhs[i, a] -= mu * gr[i, c, a] * ph[i, c]
                            for b in range(3):
                                D[i, a, b] += mu * gr[i, c, a] * gr[i, c, b]
            bad = _chain_solve(first[lo:hi], D[lo:hi], rhs[lo:hi], delta[lo:hi], Si[lo:hi], y[lo:hi])
            if bad >= 0:
                return delta, lo + bad
        changed = False
        for q in range(n_str):
            if not redo[q]:
                continue
            redo[q] = False
            for i in range(bounds[q], bounds[q + 1]):
                for c in range(nb):
                    lin = ph[i, c] + gr[i, c, 0] * delta[i, 0] + gr[i, c, 1] * delta[i, 1] + gr[i, c, 2] * delta[i, 2]
                    new = (act[i, c] and lin < 1e-12) or (cand[i, c] and not act[i, c] and lin < -tol)
                    if new != act[i, c]:
                        act[i, c] = new
                        redo[q] = True
                        changed = True
        if not changed:
            break
    return delta, -1
