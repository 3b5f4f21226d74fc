"""Checks of the wrapping stage: the tendon-excursion identity and smoothness."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
from scipy.spatial.transform import Rotation

from ..anatomy.frames import Pose
from ..anatomy.model import Anatomy
from ..errors import InputError
from .paths import WrapOptions, get_wrapper

AXES = ("elevation", "plane_of_elevation", "axial_rotation")


@dataclass(frozen=True)
class IdentityCheck:
    """Moment arms from the line of action against -dL/dtheta (finite differences).

    poses : tuple of Pose; ids : tuple of str; axis : str
    geometric_m, excursion_m : (P, K) float, m
    transition : (P, K) bool
        The path changes route between -h and +h (its moment arm jumps by
        more than ``jump_m``, or the length change differs from what the
        moment arms at -h and +h predict by more than ``length_tol_m``): the
        length has no derivative there, so the identity is not tested at
        that pose (it is reported instead).
    """

    poses: tuple[Pose, ...]
    ids: tuple[str, ...]
    axis: str
    geometric_m: np.ndarray
    excursion_m: np.ndarray
    transition: np.ndarray

    @property
    def error_m(self) -> np.ndarray:
        return self.geometric_m - self.excursion_m

    def worst(self) -> tuple[float, str, Pose]:
        """(|error| m, segment id, pose) of the worst case away from route transitions."""
        e = np.where(self.transition, 0.0, np.abs(self.error_m))
        p, k = np.unravel_index(np.argmax(e), e.shape)
        return float(e[p, k]), self.ids[k], self.poses[p]

    def transitions(self) -> list[tuple[str, Pose]]:
        """(segment id, pose) of every route transition met."""
        return [(self.ids[k], self.poses[p]) for p, k in zip(*np.nonzero(self.transition))]


def moment_arm_identity(anatomy: Anatomy, poses: Sequence[Pose], axis: str = "elevation",
                        step_rad: float = np.radians(0.2), muscles=None,
                        options: WrapOptions | None = None, jump_m: float = 2e-3,
                        length_tol_m: float = 5e-5) -> IdentityCheck:
    """Compare m . e_axis with -(L(+h) - L(-h)) / 2h, rotating the humerus about e_axis.

    For each pose the humerus is turned by +-h about the pose's motion axis
    (about the joint centre) and the lengths are re-solved warm from the
    pose's own solution, so both sides use the same route.
    """
    if axis not in AXES:
        raise InputError(f"axis must be one of {list(AXES)}, given {axis!r}.")
    w = get_wrapper(anatomy, options)
    idx = w.indices(muscles)
    j = AXES.index(axis)
    geo, exc, jumps = [], [], []
    X, R_prev = None, None
    for pose in poses:
        R = pose.R_JH
        if X is None:
            solved, iters = w.continuation(idx, R)
        else:
            solved, iters = w.continuation(idx, R, X, R_prev)
        paths = w.assemble(idx, pose, R, solved, iters)
        X, R_prev = solved[3].nodes, R
        e_axis = pose.motion_axes.matrix[j]
        L, side_ma = [], []
        for sgn in (+1.0, -1.0):
            R_s = Rotation.from_rotvec(sgn * step_rad * e_axis).as_matrix() @ R
            sol = w._solve(idx, R_s, w._carry(idx, X, R, R_s))
            chain, A, B, res = sol
            side_ma.append(np.array([p.moment_arm_vector_m @ e_axis
                                     for p in w.assemble(idx, pose, R_s, sol, res.iterations)]))
            lens = []
            for q in range(len(idx)):
                s, n = chain.start[q], chain.counts[q]
                pts = np.vstack([A[q], res.nodes[s:s + n], B[q]])
                lens.append(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())
            L.append(np.array(lens))
        exc.append(-(L[0] - L[1]) / (2 * step_rad))
        geo.append(np.array([p.moment_arms_m[j] for p in paths]))
        # A route change between -h and +h shows as a moment-arm jump, or as a
        # length change that the moment arms on either side do not explain.
        predicted = -0.5 * (side_ma[0] + side_ma[1]) * 2 * step_rad
        jumps.append((np.abs(side_ma[0] - side_ma[1]) > jump_m)
                     | (np.abs((L[0] - L[1]) - predicted) > length_tol_m))
    return IdentityCheck(tuple(poses), tuple(w.ids[k] for k in idx), axis, np.array(geo), np.array(exc),
                         np.array(jumps))


__all__ = ["IdentityCheck", "moment_arm_identity"]
