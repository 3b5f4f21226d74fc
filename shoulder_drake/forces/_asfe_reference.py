"""ASFE's main loop in numpy: the readable reference of the compiled kernel and the tests' oracle.

See :mod:`shoulder_drake.forces.asfe` for the algorithm and its choices.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .problem import ForceProblem

if TYPE_CHECKING:
    from .asfe import ASFEParameters


def _run_numpy(problem: ForceProblem, th: float, F0: np.ndarray, p: "ASFEParameters") -> tuple[np.ndarray, int, int]:
    """One threshold run in numpy: (forces (K,), code, loops); codes as :data:`.asfe.REASONS`.

    The readable reference of the compiled kernel, which performs the same steps.
    """
    m = problem.moment_arms_m  # (K, 3)
    fmax = problem.fmax_N
    able = problem.enabled & (fmax > 0)
    R = problem.pcsa_m2 / problem.pcsa_m2.max()
    band = p.role_band_m
    F = np.minimum(F0, fmax)
    off = ~able | (F >= fmax)
    from .asfe import _tolerance

    tol = _tolerance(problem, F0, p)
    V = problem.external_moment_Nm + F @ m
    best_err, best_loop, loops = np.inf, 0, 0
    while True:
        err = float(np.sqrt(V @ V))
        if err <= tol:
            return F, 0, loops
        if err < best_err * (1 - p.stall_drop):
            best_err, best_loop = err, loops
        if loops - best_loop > p.stall_loops:
            return F, 5, loops
        if loops >= p.max_loops:
            return F, 6, loops
        loops += 1
        sig = np.abs(V) > tol / np.sqrt(3.0)
        sV = np.sign(V)
        c = int(np.argmax(np.abs(V)))
        o = np.where(able[:, None], np.clip(-sV * m / band, 0.0, 1.0), 0.0)  # (K, 3) opposing weights
        if not np.any((o[:, c] > 0) & ~off):
            return F, 1, loops
        pot = fmax * np.abs(m[:, c])
        mean_pot = (o[:, c] * pot).sum() / o[:, c].sum()
        x = pot / mean_pot - th
        ga = np.clip(x / p.threshold_ramp + 0.5, 0.0, 1.0) if p.threshold_ramp > 0 else (x > 0).astype(float)
        b = np.prod(np.where(sig, o, 1.0), axis=1)
        w = np.where(off, 0.0, np.maximum(o[:, c] * ga, b))
        if not np.any(w > 0):
            w = np.where(off, 0.0, o[:, c])
        d = (w * R) @ m
        fu_c = -V[c] / d[c] if abs(d[c]) > 1e-15 else np.nan
        dd = float(d @ d)
        fu = -float(V @ d) / dd if dd > 0 else np.nan
        if not fu > 0:
            fu = fu_c
        if not (np.isfinite(fu) and fu > 0):
            return F, 2, loops
        trial = w * R * fu
        antagonist = np.clip(sV * m / band, 0.0, 1.0)  # (K, 3)
        for _ in range(20):
            M = trial[:, None] * m
            Mp, Mn = np.where(M > 0, M, 0.0).sum(0), -np.where(M < 0, M, 0.0).sum(0)
            P, A = np.where(sV < 0, Mp, Mn), np.where(sV < 0, Mn, Mp)
            bad = (sig & (np.abs(V) >= p.redistribution_min_fraction * abs(V[c])) & (P > 0)
                   & (A > p.redistribution_margin * P * (1 + 1e-9)))
            bad[c] = False
            if not bad.any():
                break
            L = np.log(np.where(bad, p.redistribution_margin * P / np.where(bad, A, 1.0), 1.0))
            lf = antagonist @ L
            trial = np.where((trial > 0) & (lf != 0.0), trial * np.exp(lf), trial)
        if np.max(p.shrink * trial) <= 0:
            return F, 3, loops
        F_new = np.minimum(F + p.shrink * trial, fmax)
        if not np.any(np.abs(F_new - F) > 1e-12):
            return F_new, 4, loops
        F = F_new
        off |= F >= fmax * (1 - 1e-12)
        V = problem.external_moment_Nm + F @ m
