"""Study benchmark (``shoulder-drake bench study``): the integrated study's speed target.

The thesis needed about 3 hours per pose (Chapter 5.3).  The figures are
the 9-pose ASFE study (0-80 deg in 10 deg steps), contact included, cold and
with the cached stability table, and the README's main job (all methods).
"""

from __future__ import annotations

import time

import numpy as np

from ..anatomy.model import load_anatomy
from ..forces import METHODS
from .elevation import DEFAULT_PROCESSES, elevation_study

STAGES = ("contact_build", "stability_table", "wrapping", "forces", "equilibrium")


def bench_study(processes: int = DEFAULT_PROCESSES) -> dict:
    """Time the study on the default anatomy.

    * ``anatomy_load_s``: :func:`load_anatomy` in a fresh process (meshes,
      registration, distance fields from the disk cache).
    * ``study_wall_s``: :func:`~shoulder_drake.studies.elevation_study` with ASFE
      at 9 poses, everything computed (``cache=False``: the stability table
      too), with ``<stage>_s`` per stage.
    * ``study_wall_s_cached_table``: the same with the stability table read
      from the disk cache (what a second run, or a what-if with the same
      articular model, costs).
    * ``main_job_wall_s``: all methods (the README's main job), cached table.
    * ``repeat_identical``: the two ASFE runs gave identical rows.
    """
    t0 = time.perf_counter()
    a = load_anatomy()
    rep: dict = {"anatomy_load_s": time.perf_counter() - t0}
    elev = np.radians(np.arange(0.0, 80.0 + 1e-9, 10.0))
    st = elevation_study(a, elev, "asfe", processes=processes, cache=False)
    rep["study_wall_s"] = st.timings_s["total"]
    for k in STAGES:
        rep[f"{k}_s"] = st.timings_s[k]
    st2 = elevation_study(a, elev, "asfe", processes=processes, cache=True)
    rep["study_wall_s_cached_table"] = st2.timings_s["total"]
    rep["repeat_identical"] = _numbers(st) == _numbers(st2)
    st3 = elevation_study(a, elev, METHODS, processes=processes, cache=True)
    rep["main_job_wall_s"] = st3.timings_s["total"]
    rep["main_job_methods"] = ",".join(METHODS)
    rep["poses"] = len(elev)
    rep["equilibria_converged"] = sum(r.equilibrium_status == "converged" for r in st3.rows)
    rep["rows"] = len(st3.rows)
    rep["thesis_s_per_pose"] = 3 * 3600.0
    return rep


def _numbers(study) -> list[tuple]:
    """The rows without their timings."""
    from dataclasses import astuple, fields

    keep = [i for i, f in enumerate(fields(study.rows[0])) if not f.name.startswith("time_")]
    return [tuple(astuple(r)[i] for i in keep) for r in study.rows]


__all__ = ["bench_study"]
