"""Compiled ASFE main loop (numba): one threshold run, the same steps as
:func:`shoulder_drake.forces.asfe._runs_numpy`, written as plain loops.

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

#: Reasons by status code (0 converged; 1-4 infeasible; 5-6 not converged).
REASONS = (
    "|V| <= tolerance",
    "no free segment opposes the largest imbalance",
    "the active set cannot reduce the imbalance",
    "redistribution left no force to apply",
    "forces stopped changing before balance",
    "stalled: |V| did not fall by 0.01 % for stall_loops loops",
    "max_loops loops without reaching the tolerance",
)


@njit(cache=True)
def run_one(m, fmax, able, R, M_ext, F0, th, shrink, tol, max_loops, stall_loops, margin):  # pragma: no cover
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
    active = np.zeros(K, np.bool_)
    opp_c = np.zeros(K, np.bool_)
    sig = np.zeros(3, np.bool_)
    sV = np.zeros(3)
    while True:
        err = np.sqrt(V[0] * V[0] + V[1] * V[1] + V[2] * V[2])
        if err <= tol:
            return F, 0, loops
        if err < best_err * (1 - 1e-4):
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
        s_c = sV[c]
        n_opp = 0
        any_free = False
        pot_sum = 0.0
        for i in range(K):
            mic = m[i, c]
            opp_c[i] = (np.sign(mic) == -s_c) and mic != 0 and able[i]
            if opp_c[i]:
                n_opp += 1
                pot_sum += fmax[i] * abs(mic)
                if not off[i]:
                    any_free = True
        if not any_free:
            return F, 1, loops
        mean_pot = pot_sum / max(n_opp, 1)
        any_active = False
        for i in range(K):
            ga = opp_c[i] and fmax[i] * abs(m[i, c]) > th * mean_pot
            ob = able[i]
            if ob:
                for j in range(3):
                    if sig[j] and not (np.sign(m[i, j]) == -sV[j]):
                        ob = False
                        break
            active[i] = (ga or ob) and not off[i]
            any_active = any_active or active[i]
        if not any_active:
            for i in range(K):
                active[i] = opp_c[i] and not off[i]
        d0 = 0.0
        d1 = 0.0
        d2 = 0.0
        for i in range(K):
            if active[i]:
                d0 += R[i] * m[i, 0]
                d1 += R[i] * m[i, 1]
                d2 += R[i] * m[i, 2]
        denom = np.array([d0, d1, d2])
        fu_c = -V[c] / denom[c] if abs(denom[c]) > 1e-15 else np.nan
        dd = d0 * d0 + d1 * d1 + d2 * d2
        fu = -(V[0] * d0 + V[1] * d1 + V[2] * d2) / dd if dd > 0 else np.nan
        if not fu > 0:
            fu = fu_c
        if not (np.isfinite(fu) and fu > 0):
            return F, 2, loops
        for i in range(K):
            trial[i] = R[i] * fu if active[i] else 0.0
        for _ in range(20):
            Mp = np.zeros(3)
            Mn = np.zeros(3)
            for i in range(K):
                if trial[i] > 0:
                    for j in range(3):
                        v = trial[i] * m[i, j]
                        if v > 0:
                            Mp[j] += v
                        else:
                            Mn[j] -= v
            L = np.zeros(3)
            any_bad = False
            for j in range(3):
                P = Mp[j] if sV[j] < 0 else Mn[j]
                A = Mn[j] if sV[j] < 0 else Mp[j]
                if j != c and sig[j] and A >= P and A > 0 and P > 0:
                    L[j] = np.log(margin * P / A)
                    any_bad = True
            if not any_bad:
                break
            changed = False
            for i in range(K):
                if trial[i] > 0:
                    lf = 0.0
                    for j in range(3):
                        if (sV[j] > 0 and m[i, j] > 0) or (sV[j] < 0 and m[i, j] < 0):
                            lf += L[j]
                    if lf != 0.0:
                        trial[i] *= np.exp(lf)
                        changed = True
            if not changed:
                break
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
        V = M_ext + F @ m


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
