"""The thesis's worked loading cases and the method-comparison sweep (SPEC §3 table)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..anatomy.frames import Pose
from .loads import Load, arm_weight, tangential_load, torque
from .problem import ForceProblem
from .results import ForceSolution

#: Thesis worked cases at 30 deg scapular-plane elevation (SPEC §3): name ->
#: (muscular action, thesis resultant N, thesis dominant segments).
THESIS_CASES = {
    "+elevation": ("abduction", 450.0, "DEL3, DEL4 (~1/2 of resultant), then BICL, SSP, ISP"),
    "-elevation": ("adduction", 204.0, "TMAJ, then TRI, DEL5-6, LAT, PEC3, ISP, BICS, COR, TMIN"),
    "+plane": ("anterior flexion", 316.0, "DEL1, then PEC, DEL2-3, TMIN, ISP1, SSP, SSC, BICS, COR; RC 1.6 %"),
    "-plane": ("posterior flexion", 466.0, "DEL3, DEL4 (~2/3 of total force), TMAJ, LAT, DEL5-6, TRI, ISP"),
    "+axial": ("internal rotation", 642.0, "SSC1-3 (~3/4), DEL3-4, LAT"),
    "-axial": ("external rotation", 478.0, "ISP2-3, TMIN, then COR, BICS, SSP"),
}


def worked_case_load(name: str, pose: Pose, moment_Nm: float = 9.0) -> Load:
    """External load of a worked case: the muscles must produce ``moment_Nm`` in the named action.

    Elevation and plane cases: 15 N at 0.6 m perpendicular to the humerus
    (9 N m); axial cases: a pure 9 N m torque.  The external moment is
    opposite to the muscular action.
    """
    sign = 1.0 if name[0] == "+" else -1.0
    axis = name[1:]
    if axis == "elevation":
        return tangential_load(pose, "elevation", -sign * moment_Nm)
    if axis == "plane":
        return tangential_load(pose, "plane_of_elevation", -sign * moment_Nm)
    if axis == "axial":
        return torque(-sign * moment_Nm * pose.motion_axes.axial_rotation, label=f"{-sign * moment_Nm:+g} N m axial")
    raise ValueError(name)


@dataclass(frozen=True, kw_only=True)
class Summary:
    """Per-solution figures for comparison tables."""

    method: str
    stability: str
    case: str
    status: str
    joint_reaction_N: float
    stability_ratio: float
    stable: bool
    active: int
    rc_supplement: float
    co_contraction: tuple[float, float, float]
    dominant: str
    wall_time_s: float


def co_contraction(problem: ForceProblem, sol: ForceSolution) -> tuple[float, float, float]:
    """Co-contraction per motion axis: the muscle moment that cancels itself on that axis,
    min(sum of positive, sum of negative muscle moments), divided by |M_ext| (N m / N m).

    0 means every muscle acting about that axis pulls the same way; it is
    defined on every axis (also where the external moment is zero) and NaN
    only when there is no external moment at all.
    """
    contrib = sol.forces_N[:, None] * problem.moment_arms_m  # (K, 3)
    ext = float(np.linalg.norm(problem.external_moment_Nm))
    if ext == 0:
        return (float("nan"),) * 3  # type: ignore[return-value]
    pos = np.where(contrib > 0, contrib, 0.0).sum(0)
    neg = -np.where(contrib < 0, contrib, 0.0).sum(0)
    return tuple(float(v) for v in np.minimum(pos, neg) / ext)  # type: ignore[return-value]


def summarize(problem: ForceProblem, sol: ForceSolution, case: str, stability: str) -> Summary:
    order = np.argsort(-sol.forces_N)
    dom = ", ".join(f"{sol.ids[k]} {sol.forces_N[k]:.0f}" for k in order[:5] if sol.forces_N[k] > 1.0)
    return Summary(method=sol.method, stability=stability, case=case, status=sol.status,
                   joint_reaction_N=sol.joint_reaction_N, stability_ratio=sol.stability_ratio, stable=bool(sol.stable),
                   active=sol.active_count, rc_supplement=sol.rotator_cuff_supplement_fraction,
                   co_contraction=co_contraction(problem, sol), dominant=dom, wall_time_s=sol.wall_time_s)


def elevation_load(pose: Pose) -> Load:
    return arm_weight(pose)


__all__ = ["THESIS_CASES", "worked_case_load", "Summary", "summarize", "co_contraction", "elevation_load"]
