"""Compiled ASFE main loop (numba): one threshold run, the same steps as
:func:`shoulder_drake.forces._asfe_reference._run_numpy`, written as plain loops.

numba is used because ASFE's loops are inherently sequential (hundreds to
a couple of thousand 5 % steps per threshold) and the numpy version spends
its time in per-call overhead on arrays of 27 elements: compiled, a whole
13-threshold sweep takes milliseconds.  ``tests/test_forces.py`` checks that
both versions give the same forces.  The compiled code is cached in the
shoulder_drake user cache folder.
"""

from __future__ import annotations

import os

from .._cache import numba_cache_dir

os.environ.setdefault("NUMBA_CACHE_DIR", str(numba_cache_dir()))

import numpy as np  # noqa: E402
from numba import njit  # noqa: E402

# Status codes: 0 converged; 1-4 infeasible; 5-6 not converged (reasons: asfe.REASONS).


@njit(cache=True)
def _clip01(x):  # pragma: no cover
    return min(max(x, 0.0), 1.0)


@njit(cache=True)
def run_one(m, fmax, able, R, M_ext, F0, th, shrink, tol, max_loops, stall_loops, stall_drop, margin, band, ramp,
            rho):  # pragma: no cover
    K = m.shape[0]
    F = np.minimum(F0, fmax)
    off = np.empty(K, np.bool_)
    for i in range(K):
        off[i] = (not able[i]) or F[i] >= fmax[i]
    V = M_ext + F @ m
    best_err = np.inf
    best_loop = 0
    loops = 0
    sig_tol = tol / np.sqrt(3.0)
    trial = np.zeros(K)
    w = np.zeros(K)
    o = np.zeros((K, 3))
    sig = np.zeros(3, np.bool_)
    sV = np.zeros(3)
    Mp = np.zeros(3)
    Mn = np.zeros(3)
    L = np.zeros(3)
    while True:
        err = np.sqrt(V[0] * V[0] + V[1] * V[1] + V[2] * V[2])
        if err <= tol:
            return F, 0, loops
        if err < best_err * (1 - stall_drop):
            best_err = err
            best_loop = loops
        if loops - best_loop > stall_loops:
            return F, 5, loops
        if loops >= max_loops:
            return F, 6, loops
        loops += 1
        c = 0
        for j in range(3):
            sig[j] = abs(V[j]) > sig_tol
            sV[j] = np.sign(V[j])
            if abs(V[j]) > abs(V[c]):
                c = j
        # Role weights o_ij in 0..1: how far segment i opposes V_j (1 beyond ``band``).
        for i in range(K):
            for j in range(3):
                o[i, j] = _clip01(-sV[j] * m[i, j] / band) if able[i] else 0.0
        n_opp = 0.0
        pot_sum = 0.0
        any_free = False
        for i in range(K):
            if o[i, c] > 0:
                n_opp += o[i, c]
                pot_sum += o[i, c] * fmax[i] * abs(m[i, c])
                if not off[i]:
                    any_free = True
        if not any_free:
            return F, 1, loops
        mean_pot = pot_sum / n_opp
        any_w = False
        for i in range(K):
            if off[i]:
                w[i] = 0.0
                continue
            x = fmax[i] * abs(m[i, c]) / mean_pot - th
            if ramp > 0:
                ga = _clip01(x / ramp + 0.5)
            else:
                ga = 1.0 if x > 0 else 0.0
            a = o[i, c] * ga
            b = 1.0
            for j in range(3):
                if sig[j]:
                    b *= o[i, j]
            w[i] = max(a, b)
            if w[i] > 0:
                any_w = True
        if not any_w:
            for i in range(K):
                w[i] = 0.0 if off[i] else o[i, c]
        d0 = 0.0
        d1 = 0.0
        d2 = 0.0
        for i in range(K):
            d0 += w[i] * R[i] * m[i, 0]
            d1 += w[i] * R[i] * m[i, 1]
            d2 += w[i] * R[i] * m[i, 2]
        dc = d0 if c == 0 else (d1 if c == 1 else d2)
        fu_c = -V[c] / dc if abs(dc) > 1e-15 else np.nan
        dd = d0 * d0 + d1 * d1 + d2 * d2
        fu = -(V[0] * d0 + V[1] * d1 + V[2] * d2) / dd if dd > 0 else np.nan
        if not fu > 0:
            fu = fu_c
        if not (np.isfinite(fu) and fu > 0):
            return F, 2, loops
        for i in range(K):
            trial[i] = w[i] * R[i] * fu
        for _ in range(20):
            for j in range(3):
                Mp[j] = 0.0
                Mn[j] = 0.0
                L[j] = 0.0
            for i in range(K):
                if trial[i] > 0:
                    for j in range(3):
                        v = trial[i] * m[i, j]
                        if v > 0:
                            Mp[j] += v
                        else:
                            Mn[j] -= v
            any_bad = False
            for j in range(3):
                P = Mp[j] if sV[j] < 0 else Mn[j]
                A = Mn[j] if sV[j] < 0 else Mp[j]
                if j != c and sig[j] and abs(V[j]) >= rho * abs(V[c]) and P > 0 and A > margin * P * (1 + 1e-9):
                    L[j] = np.log(margin * P / A)
                    any_bad = True
            if not any_bad:
                break
            for i in range(K):
                if trial[i] > 0:
                    lf = 0.0
                    for j in range(3):
                        lf += L[j] * _clip01(sV[j] * m[i, j] / band)
                    if lf != 0.0:
                        trial[i] *= np.exp(lf)
        step_max = 0.0
        for i in range(K):
            step_max = max(step_max, shrink * trial[i])
        if step_max <= 0:
            return F, 3, loops
        moved = False
        for i in range(K):
            f_new = min(F[i] + shrink * trial[i], fmax[i])
            if abs(f_new - F[i]) > 1e-12:
                moved = True
            F[i] = f_new
        if not moved:
            return F, 4, loops
        for i in range(K):
            if F[i] >= fmax[i] * (1 - 1e-12):
                off[i] = True
        for j in range(3):
            V[j] = M_ext[j]
            for i in range(K):
                V[j] += F[i] * m[i, j]


_CHECKED = False


def run_one_checked(*args):
    """:func:`run_one`, after making sure its on-disk compiled cache is usable.

    numba unpickles its cache index on the first call; a truncated or
    garbage entry raises there (``UnpicklingError``, ``EOFError``).  Such an
    entry is deleted with a warning and the kernel recompiled, never trusted.
    """
    global _CHECKED
    if not _CHECKED:
        import pickle

        try:
            out = run_one(*args)
        except (pickle.UnpicklingError, EOFError, ValueError, TypeError, OSError, AttributeError,
                ImportError) as exc:
            from .._log import get_logger

            folder = getattr(getattr(run_one, "_cache", None), "_cache_path", None)
            get_logger(__name__).warning("the compiled-kernel cache %s is damaged (%s: %s); recompiling",
                                         folder, type(exc).__name__, exc)
            if folder:  # empty the folder (numba keeps its path and writes the new entry there)
                import os

                for name in os.listdir(folder):
                    if name.startswith("_asfe_kernel."):
                        try:
                            os.unlink(os.path.join(folder, name))
                        except OSError:
                            pass
            out = run_one(*args)
        _CHECKED = True
        return out
    return run_one(*args)


def warm_up() -> None:
    """Load the compiled kernel now (on an empty cache: compile it, ~7 s), e.g. while another process works.

    A two-segment problem with nothing to balance, with argument types as
    :func:`~shoulder_drake.forces.asfe._runs` passes them (default
    :class:`~shoulder_drake.forces.ASFEParameters`), so the real calls find
    the same compiled version.
    """
    from .asfe import ASFEParameters

    p = ASFEParameters()
    run_one_checked(np.eye(2, 3), np.ones(2), np.ones(2, np.bool_), np.ones(2), np.zeros(3), np.zeros(2), 0.5,
                    p.shrink, 1e-3, p.max_loops, p.stall_loops, p.stall_drop, p.redistribution_margin, p.role_band_m,
                    p.threshold_ramp, p.redistribution_min_fraction)
