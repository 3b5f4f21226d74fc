"""The string solver's inner QP in numpy with LAPACK's banded Cholesky: the readable reference and the test
oracle of the compiled :func:`._string_kernel.inner_qp` (which :func:`.solver.solve_strings` runs)."""

from __future__ import annotations

import numpy as np
from scipy.linalg.lapack import dpbsv

from ..errors import SolverError


def banded(first: np.ndarray, D: np.ndarray) -> np.ndarray:
    """Upper banded storage (4, 3M) of blockdiag(D) - 2 (node links) for a chain.

    ``D`` (M, 3, 3) holds the diagonal blocks (the 4 I of 2L plus penalties);
    node j couples to node j - 1 with -2 I unless it starts a segment.
    """
    M = len(D)
    ab = np.zeros((4, 3 * M))
    ab[3, 0::3] = D[:, 0, 0]
    ab[3, 1::3] = D[:, 1, 1]
    ab[3, 2::3] = D[:, 2, 2]
    ab[2, 1::3] = D[:, 0, 1]
    ab[2, 2::3] = D[:, 1, 2]
    ab[1, 2::3] = D[:, 0, 2]
    link = np.flatnonzero(~first)
    for d in range(3):
        ab[0, 3 * link + d] = -2.0
    return ab


def inner_numpy(first, rhs0, ph, gr, cand, act, mu, tol, max_inner, Dx=None):
    """:func:`.solver._inner` in numpy: (step (R, 3), the first node whose block is not positive definite
    or -1); ``act`` (R, nb) is updated in place.

    ``pbsv``'s ``info > 0`` is the order of the first leading minor that is
    not positive definite: unknown ``info - 1``, i.e. node ``(info - 1) // 3``.
    ``info < 0`` (an illegal argument) is a programming error and raises.
    """
    R = len(first)
    delta = np.zeros((R, 3))
    for _ in range(max_inner):
        D = np.broadcast_to(4.0 * np.eye(3), (R, 3, 3)).copy()
        if Dx is not None:
            D += Dx
        rhs = rhs0.copy()
        for b in range(ph.shape[1]):
            m = act[:, b]
            n = gr[m, b]
            D[m] += mu * n[:, :, None] * n[:, None, :]
            rhs[m] -= mu * n * ph[m, b][:, None]
        _, sol, info = dpbsv(banded(first, D), rhs.reshape(-1, 1), lower=0, overwrite_ab=1, overwrite_b=1)
        if info < 0:
            raise SolverError(f"LAPACK dpbsv rejected argument {-info} of the string solver's banded system "
                              "(an internal error; please report it).")
        if info > 0:
            return delta, (info - 1) // 3
        delta = sol.reshape(-1, 3)
        lin = ph + np.einsum("mbk,mk->mb", gr, delta)  # predicted phi after the step
        new_act = (act & (lin < 1e-12)) | (cand & ~act & (lin < -tol))
        if np.array_equal(new_act, act):
            break
        act[:] = new_act
    return delta, -1
