"""Contact benchmark (``shoulder-drake bench contact``): times the issue's figures (the CLI prints them)."""

from __future__ import annotations

import time

import numpy as np

from ..anatomy.model import load_anatomy
from .equilibrium import solve_equilibrium
from .plant import build_plant
from .stability import _seat, stability_ratios, stability_table


def bench_contact() -> dict:
    """Time the contact stage on the default anatomy.

    * ``build_s``: plant build: articular meshes, the model package (here the
      shipped ``sdf/``), parsing, finalize.
    * ``equilibrium_cold_s``: one equilibrium from the reference seat, 400 N
      compression with 80 N superior shear (a mid-elevation joint reaction).
    * ``equilibrium_warm_ms``: median of 10 equilibria with the load changed
      by 2 % each time, warm-started from the previous solution.
    * ``stability_sweep_s``, ``stability_sweep_queries``: eight-direction stability ratios at 50 N,
      2 processes, and the contact evaluations they made (the row's seat included).
    * ``contact_query_ms_50N`` / ``_600N``: median of 40 Drake contact evaluations (the hydroelastic
      contact surface and its force, one process) at the seat under 50 N and 600 N compression (NaN
      if that seat is not found).
    * ``stability_table_s``, ``stability_table_queries``: the study's stability table (the four
      compressions of :data:`~shoulder_drake.studies.STABILITY_COMPRESSIONS_N` by eight directions,
      not cached, 2 processes) and the contact evaluations its sweeps made: with the per-query times
      above, what bounds ``bench study`` (see the README's speed table).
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
    query_ms = {c: _query_ms(cp, c) for c in (50.0, 600.0)}
    from ..studies.elevation import STABILITY_COMPRESSIONS_N  # the study's table (a benchmark may look ahead)

    t0 = time.perf_counter()
    table = stability_table(cp, STABILITY_COMPRESSIONS_N, processes=2, cache=False)
    table_s = time.perf_counter() - t0
    return {
        "build_s": build,
        "equilibrium_cold_s": cold,
        "equilibrium_warm_ms": float(np.median(warm) * 1e3),
        "stability_sweep_s": r.wall_time_s,
        "stability_sweep_queries": int(r.contact_queries.sum() + r.seat_queries),
        "contact_query_ms_50N": query_ms[50.0],
        "contact_query_ms_600N": query_ms[600.0],
        "stability_table_s": table_s,
        "stability_table_queries": int(sum(row.contact_queries.sum() + row.seat_queries for row in table)),
        "equilibrium_status": e.status,
        "stability_ratios": r.as_dict(),
    }


def _query_ms(cp, compression_N: float, n: int = 40) -> float:
    """Median ms of one contact evaluation at the seat under ``compression_N`` (along -n, no shear)."""
    seat = _seat(cp, compression_N, cp.articular.normal)  # as a stability row finds it
    if not seat.seated:
        return float("nan")
    times = []
    for _ in range(n):
        cp.set_pose(np.eye(3), seat.p_J_m)  # a new pose each time: the contact is recomputed
        t0 = time.perf_counter()
        cp.contact()
        times.append(time.perf_counter() - t0)
    return float(np.median(times) * 1e3)


__all__ = ["bench_contact"]
