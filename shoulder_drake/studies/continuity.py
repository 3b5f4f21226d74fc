"""Jumps between neighbouring poses of a study, and their causes (issue 13).

A study sampled finely should change continuously with pose.  Between two
neighbouring poses of one method a *jump* is a change of the joint reaction
by more than ``reaction_fraction`` of the larger one (or ``reaction_floor_N``,
whichever is larger: the hanging arm is nearly unloaded) or a change of a
segment force by more than ``force_fraction`` of its Fmax.  Each jump is
given every cause found in the data:

* ``route change`` -- a loaded segment's moment arm moves by more than
  ``route_jump_m`` between the poses, or the wrapper flagged its path with
  a route change there (``MusclePath.route_event``): the wrapping took
  another route;
* ``saturation`` -- a segment reaches Fmax at one pose and not the other;
* ``stability limit`` -- the stability limit binds at one pose and not the
  other (a QP's reaction on its limit, to 0.5 %; ASFE's cuff supplement
  switches on or off);
* ``asfe threshold switch`` -- ASFE kept another threshold's run;
* ``asfe completion`` -- ASFE's kept run was completed at one of the poses;
* ``min-max set change`` -- min-max-stress: another set of segments sits at
  the maximum stress (the criterion is not smooth: its optimum moves to
  another face of the feasible set);
* ``min-max tie-break slack`` -- min-max-stress broke its ties within
  another slack at one of the poses (its 1 % QP failed there).

The first three are real discontinuities of the mechanics; the others are
the force method's, and a jump with none of these causes is ``unexplained``.

A change larger than the limits need not be a discontinuity: a reaction
that rises 27 N per degree is flagged at a 2 deg step.  :func:`refine_jumps`
resamples each jump's interval (4 sub-steps by default) and measures, for
the reaction and for every segment over its limit, the largest share of
the change that one sub-step carries; where that exceeds
``REFINED_SHARE_MAX`` (one half, twice the share of an even spread over 4
sub-steps) it follows the quantity into that sub-step and resamples again,
up to 3 levels (2 deg -> 0.03 deg).  A discontinuity keeps (nearly) all of
its change in one sub-step at every level; a continuous change spreads.
A jump whose every quantity spreads gets the cause ``continuous when
refined`` and counts as explained: a steep slope, listed with its share.
A change still in one sub-step at the last level, where the wrapper flags
a loaded segment's route change, gets ``route change``.  A resampled study
whose reactions at the interval's ends differ from the jump's (by more than
0.5 % or 1 N) says nothing about it: the jump keeps its causes, plus
``resampled ends differ``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np

from .._log import get_logger
from .._repr import summary_repr
from ..errors import InputError
from .results import ElevationStudy

log = get_logger(__name__)

#: Causes that are discontinuities of the model itself, not of a force algorithm.
REAL_CAUSES = ("route change", "saturation", "stability limit")
#: Cause given by :func:`refine_jumps` to a change that spreads over the sub-steps (module docstring).
CONTINUOUS = "continuous when refined"
#: Largest share of a jump's change one sub-step may carry for the jump to count as continuous.
REFINED_SHARE_MAX = 0.5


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
    refined_share : float or None
        Largest share of the change carried by one sub-step when the interval
        was resampled (:func:`refine_jumps`); None if it was not.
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
    refined_share: float | None = None

    __repr__ = summary_repr

    @property
    def explained(self) -> bool:
        """True when a real discontinuity of the model (:data:`REAL_CAUSES`) is among the causes, or the
        change is continuous when refined (:func:`refine_jumps`)."""
        return any(c in REAL_CAUSES or c == CONTINUOUS for c in self.causes)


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
            r_jump, rel, f_jump = _over_limits(a.joint_reaction_N, b.joint_reaction_N, Fa, Fb, fmax,
                                               reaction_fraction, reaction_floor_N, force_fraction)
            j = int(np.argmax(rel))
            if not (r_jump or f_jump.any()):
                continue
            causes = []
            loaded = (Fa > 1.0) | (Fb > 1.0)
            if np.any(loaded & (np.abs(M[k] - M[k - 1]).max(axis=1) > route_jump_m)) or \
                    _wrapper_route_change(study, k, loaded):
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
                if sols[k - 1].detail("tie_break") != sols[k].detail("tie_break"):
                    causes.append("min-max tie-break slack")
            out.append(Jump(method=m, elevation_from_rad=a.elevation_rad, elevation_to_rad=b.elevation_rad,
                            joint_reaction_from_N=a.joint_reaction_N, joint_reaction_to_N=b.joint_reaction_N,
                            reaction_jump=bool(r_jump), segment=ids[j], segment_change_fraction=float(rel[j]),
                            causes=tuple(causes) or ("unexplained",)))
    return tuple(out)


def _over_limits(R_a: float, R_b: float, F_a: np.ndarray, F_b: np.ndarray, fmax: np.ndarray,
                 reaction_fraction: float, reaction_floor_N: float, force_fraction: float):
    """The jump rule between two samples: (reaction change over its limit, each segment's change over its
    Fmax (K,), segments over their limit (K,) bool)."""
    rel = np.abs(np.asarray(F_b) - np.asarray(F_a)) / np.where(fmax > 0, fmax, np.inf)
    r_over = abs(R_b - R_a) > max(reaction_fraction * max(R_a, R_b), reaction_floor_N)
    return bool(r_over), rel, rel > force_fraction


def _same(x: float, y: float) -> bool:
    """Two reactions of the same pose from two studies agree (to 0.5 % or 1 N: other warm starts)."""
    return abs(x - y) <= max(1.0, 5e-3 * max(abs(x), abs(y)))


def _wrapper_route_change(study: ElevationStudy, k: int, loaded: np.ndarray) -> bool:
    """Did the wrapper flag a route change of a loaded segment at pose k of the study (relative to the pose
    before: :func:`~shoulder_drake.wrapping.sweep.flag_route_events`)?"""
    if not study.paths or k >= len(study.paths):
        return False
    paths = study.paths[k]
    return any(paths[i].route_event == "route_change" for i, ok in zip(study.ids, loaded) if ok and i in paths.ids)


def refine_jumps(jumps: Sequence[Jump], resample: Callable[[Sequence[str], np.ndarray], ElevationStudy], *,
                 substeps: int = 4, depth: int = 3, fmax_N: Sequence[float] | None = None,
                 reaction_fraction: float = 0.15, reaction_floor_N: float = 40.0,
                 force_fraction: float = 0.10) -> tuple[Jump, ...]:
    """Each jump with its ``refined_share`` and, if the change is continuous, the cause :data:`CONTINUOUS`
    in place of ``unexplained`` (module docstring).

    The interval is resampled in ``substeps`` equal steps; every quantity over its limit between the two
    ends (the reaction, each segment force) whose largest sub-step carries more than
    :data:`REFINED_SHARE_MAX` of its change is followed into that sub-step and resampled again, up to
    ``depth`` levels (2 deg / 4^3 = 0.03 deg).  A discontinuity keeps (nearly) all of its change in one
    sub-step at every level.

    Parameters
    ----------
    jumps : from :func:`find_jumps`
    resample : callable (methods, elevations_rad (n,)) -> ElevationStudy
        The same study (anatomy, load, options) as the one the jumps were found in, at other poses.
    substeps, depth : int, sub-steps per level (>= 2) and levels (>= 1)
    fmax_N : (K,) N, segment Fmax (default: the resampled study's)
    reaction_fraction, reaction_floor_N, force_fraction : the limits the jumps were found with

    Returns
    -------
    tuple of Jump
        ``refined_share``: the largest share left at the last level looked at.
    """
    if int(substeps) < 2 or int(depth) < 1:
        raise InputError(f"substeps must be >= 2 and depth >= 1, given substeps={substeps!r}, depth={depth!r}.")
    n = int(substeps)
    # pending: (jump index, quantity (-1: the reaction, else a segment index; None: not chosen yet), interval)
    pending = [(k, None, (j.elevation_from_rad, j.elevation_to_rad)) for k, j in enumerate(jumps)]
    final: dict[tuple[int, int], float] = {}  # (jump, quantity) -> share at the last level it was looked at
    routed: set[int] = set()  # jumps whose remaining change sits on a route change of the wrapper
    for level in range(int(depth)):
        if not pending:
            break
        methods = list(dict.fromkeys(jumps[k].method for k, _, _ in pending))
        grid = np.unique(np.round(np.concatenate([np.linspace(a, b, n + 1) for _, _, (a, b) in pending]), 12))
        fine = resample(methods, grid)
        fmax = np.asarray(fine.fmax_N if fmax_N is None else fmax_N, float)
        table = {m: {round(r.elevation_rad, 9): r for r in fine.method_rows(m)} for m in methods}
        nxt = []
        for k, q, (a, b) in pending:
            el = np.linspace(a, b, n + 1)
            try:
                sub = [table[jumps[k].method][round(float(e), 9)] for e in el]
            except KeyError:
                raise InputError(f"resample must return {jumps[k].method!r} at the elevations it was given "
                                 f"({np.degrees(el).round(4).tolist()} deg).") from None
            R = np.array([r.joint_reaction_N for r in sub])
            F = np.array([r.forces_N for r in sub])
            j_from, j_to = jumps[k].joint_reaction_from_N, jumps[k].joint_reaction_to_N
            if q is None and not (_same(R[0], j_from) and _same(R[-1], j_to)):
                # The resampled study does not reproduce the jump's ends: it says nothing about this jump.
                log.warning("refine_jumps: %s at %.4g-%.4g deg resampled to %.1f-%.1f N, the jump was %.1f-%.1f N; "
                            "left as it was", jumps[k].method, np.degrees(a), np.degrees(b), R[0], R[-1], j_from, j_to)
                final[k, -2] = float("inf")
                continue
            if q is None:  # first level: the quantities over their limits between the ends
                r_over, _, f_over = _over_limits(R[0], R[-1], F[0], F[-1], fmax, reaction_fraction,
                                                 reaction_floor_N, force_fraction)
                qs = ([-1] if r_over else []) + [int(i) for i in np.flatnonzero(f_over)]
                qs = qs or [-1]
            else:
                qs = [q]
            for qi in qs:
                x = R if qi == -1 else F[:, qi]
                d = np.abs(np.diff(x))
                final[k, qi] = float(d.max()) / max(abs(float(x[-1] - x[0])), 1e-9)
                if final[k, qi] <= REFINED_SHARE_MAX:
                    continue
                w = int(np.argmax(d))
                if level + 1 < int(depth):
                    nxt.append((k, qi, (float(el[w]), float(el[w + 1]))))
                else:  # the change stayed in one sub-step: did a loaded segment's path jump there?
                    loaded = (F[w] > 1.0) | (F[w + 1] > 1.0)
                    pose = int(np.flatnonzero(np.isclose(grid, el[w + 1], rtol=0, atol=1e-9))[0])
                    if _wrapper_route_change(fine, pose, loaded):
                        routed.add(k)
        pending = nxt
    out = []
    for k, j in enumerate(jumps):
        causes = j.causes
        share = max(v for (kk, _), v in final.items() if kk == k)
        if (k, -2) in final:
            causes = causes + ("resampled ends differ",)
        if k in routed and "route change" not in causes:
            causes = tuple(c for c in causes if c != "unexplained") + ("route change",)
        if share <= REFINED_SHARE_MAX and not j.explained:
            causes = tuple(c for c in causes if c != "unexplained") + (CONTINUOUS,)
        out.append(replace(j, refined_share=share, causes=causes))
    return tuple(out)


__all__ = ["Jump", "find_jumps", "refine_jumps", "REAL_CAUSES", "CONTINUOUS",
           "REFINED_SHARE_MAX"]
