"""Contact benchmark (``shoulder-drake bench contact``): times the issue's figures (the CLI prints them)."""

from __future__ import annotations

import time

import numpy as np

from ..anatomy.model import load_anatomy
from .equilibrium import solve_equilibrium
from .plant import build_plant
from .stability import stability_ratios


def bench_contact() -> dict:
    """Time the contact stage on the default anatomy.

    * ``build_s``: plant build: articular meshes, the model package (here the
      shipped ``sdf/``), parsing, finalize.
    * ``equilibrium_cold_s``: one equilibrium from the reference seat, 400 N
      compression with 80 N superior shear (a mid-elevation joint reaction).
    * ``equilibrium_warm_ms``: median of 10 equilibria with the load changed
      by 2 % each time, warm-started from the previous solution.
    * ``stability_sweep_s``: eight-direction stability ratios, 2 processes.
    """
    a = load_anatomy()
    build_plant(a)  # imports and first-use costs
    t0 = time.perf_counter()
    cp = build_plant(a)
    build = time.perf_counter() - t0
    n, s = cp.articular.normal, cp.articular.superior
    F = -400 * n + 80 * s
    t0 = time.perf_counter()
    e = solve_equilibrium(cp, np.eye(3), F)
    cold = time.perf_counter() - t0
    warm = []
    for k in range(10):
        t0 = time.perf_counter()
        e = solve_equilibrium(cp, np.eye(3), F * (1 + 0.02 * (k + 1)), p0=e.translation_J_m, J0=e.jacobian)
        warm.append(time.perf_counter() - t0)
    r = stability_ratios(cp, processes=2)
    return {
        "build_s": build,
        "equilibrium_cold_s": cold,
        "equilibrium_warm_ms": float(np.median(warm) * 1e3),
        "stability_sweep_s": r.wall_time_s,
        "equilibrium_status": e.status,
        "stability_ratios": r.as_dict(),
    }


__all__ = ["bench_contact"]
