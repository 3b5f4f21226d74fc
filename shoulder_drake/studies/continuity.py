"""Jumps between neighbouring poses of a study, and their causes (issue 13).

A study sampled finely should change continuously with pose.  Between two
neighbouring poses of one method a *jump* is a change of the joint reaction
by more than ``reaction_fraction`` of the larger one (or ``reaction_floor_N``,
whichever is larger: the hanging arm is nearly unloaded) or a change of a
segment force by more than ``force_fraction`` of its Fmax.  Each jump is
given every cause found in the data:

* ``route change`` -- a loaded segment's moment arm moves by more than
  ``route_jump_m`` between the poses (the wrapping took another route);
* ``saturation`` -- a segment reaches Fmax at one pose and not the other;
* ``stability limit`` -- the stability limit binds at one pose and not the
  other (a QP's reaction on its limit, to 0.5 %; ASFE's cuff supplement
  switches on or off);
* ``asfe threshold switch`` -- ASFE kept another threshold's run;
* ``asfe completion`` -- ASFE's kept run was completed at one of the poses;
* ``min-max set change`` -- min-max-stress: another set of segments sits at
  the maximum stress (the criterion is not smooth: its optimum moves to
  another face of the feasible set).

The first three are real discontinuities of the mechanics; the others are
the force method's, and a jump with none of these causes is ``unexplained``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._repr import summary_repr
from .results import ElevationStudy

#: Causes that are discontinuities of the model itself, not of a force algorithm.
REAL_CAUSES = ("route change", "saturation", "stability limit")


@dataclass(frozen=True, kw_only=True, repr=False)
class Jump:
    """One jump between neighbouring poses of one method.

    Attributes
    ----------
    method : str
    elevation_from_rad, elevation_to_rad : float, rad
    joint_reaction_from_N, joint_reaction_to_N : float, N
    reaction_jump : bool
        The reaction changed by more than the limit.
    segment : str
        The segment with the largest force change (fraction of its Fmax).
    segment_change_fraction : float
        That change over its Fmax.
    causes : tuple of str
        Causes found (module docstring); ``("unexplained",)`` if none.
    """

    method: str
    elevation_from_rad: float
    elevation_to_rad: float
    joint_reaction_from_N: float
    joint_reaction_to_N: float
    reaction_jump: bool
    segment: str
    segment_change_fraction: float
    causes: tuple[str, ...]

    __repr__ = summary_repr

    @property
    def explained(self) -> bool:
        """True when a real discontinuity of the model (:data:`REAL_CAUSES`) is among the causes."""
        return any(c in REAL_CAUSES for c in self.causes)


def find_jumps(study: ElevationStudy, *, reaction_fraction: float = 0.15, reaction_floor_N: float = 40.0,
               force_fraction: float = 0.10, route_jump_m: float = 3e-3) -> tuple[Jump, ...]:
    """Every jump between neighbouring poses, per method, with its causes (module docstring).

    Parameters
    ----------
    study : ElevationStudy (poses in increasing elevation)
    reaction_fraction, reaction_floor_N : reaction jump limit: max(fraction x the larger reaction, floor), N
    force_fraction : segment force jump limit, fraction of its Fmax
    route_jump_m : m, moment-arm change that counts as a route change

    Returns
    -------
    tuple of Jump
    """
    fmax = np.asarray(study.fmax_N, float)
    M = np.asarray(study.moment_arms_m)  # (P, K, 3)
    ids = study.ids
    out = []
    methods = list(dict.fromkeys(r.method for r in study.rows))
    n_pose = len(study.method_rows(methods[0]))
    for mi, m in enumerate(methods):
        rows = study.method_rows(m)
        sols = study.solutions[mi * n_pose:(mi + 1) * n_pose]
        for k in range(1, len(rows)):
            a, b = rows[k - 1], rows[k]
            Fa, Fb = np.asarray(a.forces_N), np.asarray(b.forces_N)
            rel = np.abs(Fb - Fa) / np.where(fmax > 0, fmax, 1.0)
            j = int(np.argmax(rel))
            lim = max(reaction_fraction * max(a.joint_reaction_N, b.joint_reaction_N), reaction_floor_N)
            r_jump = abs(b.joint_reaction_N - a.joint_reaction_N) > lim
            if not (r_jump or rel[j] > force_fraction):
                continue
            causes = []
            loaded = (Fa > 1.0) | (Fb > 1.0)
            if np.any(loaded & (np.abs(M[k] - M[k - 1]).max(axis=1) > route_jump_m)):
                causes.append("route change")
            sat_a, sat_b = Fa >= 0.999 * fmax, Fb >= 0.999 * fmax
            if np.any((sat_a != sat_b) & (fmax > 0)):
                causes.append("saturation")
            if m == "asfe":
                on_a, on_b = a.rc_supplement_fraction > 0, b.rc_supplement_fraction > 0
            else:
                on_a = a.stable and a.stability_ratio >= 0.995 * a.stability_limit
                on_b = b.stable and b.stability_ratio >= 0.995 * b.stability_limit
            if on_a != on_b:
                causes.append("stability limit")
            if m == "asfe":
                if sols[k - 1].detail("threshold") != sols[k].detail("threshold"):
                    causes.append("asfe threshold switch")
                if sols[k - 1].detail("completion_fraction", 0.0) > 0 or sols[k].detail("completion_fraction", 0.0) > 0:
                    causes.append("asfe completion")
            if m == "min-max-stress":
                pcsa = fmax / max(float(np.max(fmax)), 1e-300)  # stress up to a constant (Fmax ~ PCSA)
                sa, sb = Fa / np.where(pcsa > 0, pcsa, np.inf), Fb / np.where(pcsa > 0, pcsa, np.inf)
                if not np.array_equal(sa >= 0.999 * sa.max(), sb >= 0.999 * sb.max()):
                    causes.append("min-max set change")
            out.append(Jump(method=m, elevation_from_rad=a.elevation_rad, elevation_to_rad=b.elevation_rad,
                            joint_reaction_from_N=a.joint_reaction_N, joint_reaction_to_N=b.joint_reaction_N,
                            reaction_jump=bool(r_jump), segment=ids[j], segment_change_fraction=float(rel[j]),
                            causes=tuple(causes) or ("unexplained",)))
    return tuple(out)


__all__ = ["Jump", "find_jumps", "REAL_CAUSES"]
