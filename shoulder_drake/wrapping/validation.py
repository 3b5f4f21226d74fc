"""Checks of the wrapping stage: the tendon-excursion identity (:func:`moment_arm_identity`).

For a shortest path the moment arm about an axis equals -dL/dtheta about
that axis; :func:`moment_arm_identity` compares the geometric moment arms
of :meth:`.Wrapper.assemble` with central differences of the length,
solved with :meth:`.Wrapper.solve` / :meth:`.Wrapper.carry` on either side.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable, Sequence

import numpy as np
from scipy.spatial.transform import Rotation

from ..anatomy.frames import Pose
from ..anatomy.model import Anatomy
from .._repr import summary_repr
from ..errors import InputError
from .types import MOTION_AXIS_NAMES, WrapOptions
from .wrapper import get_wrapper

#: The axes :func:`moment_arm_identity` accepts (the motion axes, in moment-arm order).
AXES = MOTION_AXIS_NAMES


@dataclass(frozen=True, kw_only=True, eq=False, repr=False)
class IdentityCheck:
    """Moment arms from the line of action against -dL/dtheta (finite differences).

    Attributes
    ----------
    poses : tuple of Pose, length P
    ids : tuple of str, length K
    axis : str
    geometric_m, excursion_m : (P, K) float, m
    transition : (P, K) bool
        The path changes route between -h and +h (its moment arm jumps by
        more than ``jump_m``, or the length change differs from what the
        moment arms at -h and +h predict by more than ``length_tol_m``, or
        the two halves' length changes differ by more than ``hop_tol_m``):
        the length has no derivative there, so the identity is not tested at
        that pose (it is reported instead).  The last test finds the small
        hops the others miss: a 28 um jump within +-0.2 deg is 4 mm of
        apparent moment-arm error, while a smooth length's second difference
        there, rate x h^2, is below 1 um for moment arms changing by less
        than 1.4 mm/deg.
    """

    poses: tuple[Pose, ...]
    ids: tuple[str, ...]
    axis: str
    geometric_m: np.ndarray
    excursion_m: np.ndarray
    transition: np.ndarray

    __repr__ = summary_repr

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
                        step_rad: float = np.radians(0.2), muscles: Iterable[str] | str | None = None,
                        options: WrapOptions | None = None, jump_m: float = 2e-3,
                        length_tol_m: float = 5e-5, hop_tol_m: float = 1e-5) -> IdentityCheck:
    """Compare m . e_axis with -(L(+h) - L(-h)) / 2h, rotating the humerus about e_axis.

    For each pose the humerus is turned by +-h about the pose's motion axis
    (about the joint centre) and the lengths are re-solved warm from the
    pose's own solution, so both sides use the same route.

    Parameters
    ----------
    anatomy : Anatomy
    poses : sequence of Pose, length P
        Swept in order (each solved warm from the previous one).
    axis : str
        One of :data:`AXES`.
    step_rad : float, rad
        Half-width h of the central difference.
    muscles : iterable of str or comma-separated str, optional
    options : WrapOptions, optional
    jump_m, length_tol_m, hop_tol_m : float, m
        Thresholds of the route-transition test (see :class:`IdentityCheck`).

    Returns
    -------
    IdentityCheck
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
        X, R_prev = solved.result.nodes, R
        e_axis = pose.motion_axes.matrix[j]
        L, side_ma = [], []
        for sgn in (+1.0, -1.0):
            R_s = Rotation.from_rotvec(sgn * step_rad * e_axis).as_matrix() @ R
            sol = w.solve(idx, R_s, w.carry(idx, X, R, R_s))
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
        jumps.append(route_transition(side_ma, L, np.array([p.length_m for p in paths]), step_rad,
                                      jump_m, length_tol_m, hop_tol_m))
    return IdentityCheck(poses=tuple(poses), ids=tuple(w.ids[k] for k in idx), axis=axis,
                         geometric_m=np.array(geo), excursion_m=np.array(exc), transition=np.array(jumps))


def route_transition(side_ma: Sequence[np.ndarray], side_L: Sequence[np.ndarray], L0: np.ndarray, step_rad: float,
                     jump_m: float, length_tol_m: float, hop_tol_m: float) -> np.ndarray:
    """(K,) bool: the route changes between -h and +h (the tests of :class:`IdentityCheck`).

    Parameters
    ----------
    side_ma : (moment arms at +h, at -h), each (K,) m, about the check's axis
    side_L : (lengths at +h, at -h), each (K,) m
    L0 : (K,) m, lengths at the pose
    step_rad : float, rad, h
    jump_m, length_tol_m, hop_tol_m : float, m
    """
    (ma_p, ma_m), (L_p, L_m) = side_ma, side_L
    # A moment-arm jump; a length change the moment arms on either side do not explain; or halves
    # whose length changes differ by more than a smooth length's curvature allows (a small hop).
    predicted = -0.5 * (ma_p + ma_m) * 2 * step_rad
    return ((np.abs(ma_p - ma_m) > jump_m) | (np.abs((L_p - L_m) - predicted) > length_tol_m)
            | (np.abs((L_p - L0) - (L0 - L_m)) > hop_tol_m))


__all__ = ["IdentityCheck", "moment_arm_identity", "route_transition"]
