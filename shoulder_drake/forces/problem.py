"""The muscle-force problem at one pose: moment arms, lines of action, capacities, load."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable, Mapping

import numpy as np

from .._checks import finite_array
from ..anatomy.frames import Pose
from ..anatomy.glenoid import Glenoid
from ..anatomy.model import Anatomy
from ..anatomy.muscles import SPECIFIC_TENSION_PA
from ..errors import InputError
from .loads import Load


@dataclass(frozen=True, eq=False)
class ForceProblem:
    """Everything a force method needs, in SI units.

    Attributes
    ----------
    pose : Pose
    ids : tuple of str, K segments (disabled ones included, with zero capacity)
    moment_arms : (K, 3) float, m, on the motion axes (elevation, plane, axial)
    lines_of_action : (K, 3) float, unit vectors in J (humerus towards origin)
    pcsa_m2 : (K,) float, m^2, after weakening
    fmax_N : (K,) float, N, zero for disabled segments
    rotator_cuff : (K,) bool
    enabled : (K,) bool
    load : Load
    external_moment : (3,) float, N m, on the motion axes
    external_moment_J : (3,) float, N m, in J
    external_force_J : (3,) float, N, in J
    axes : (3, 3) float, rows = motion axes in J
    glenoid : Glenoid or None
    """

    pose: Pose
    ids: tuple[str, ...]
    moment_arms: np.ndarray
    lines_of_action: np.ndarray
    pcsa_m2: np.ndarray
    fmax_N: np.ndarray
    rotator_cuff: np.ndarray
    enabled: np.ndarray
    load: Load
    external_moment: np.ndarray
    external_moment_J: np.ndarray
    external_force_J: np.ndarray
    axes: np.ndarray
    glenoid: Glenoid | None = None

    @property
    def n(self) -> int:
        return len(self.ids)

    def muscle_moment(self, forces: np.ndarray) -> np.ndarray:
        """(3,) muscle moment on the motion axes, N m, for forces (K,) N."""
        return np.asarray(forces, float) @ self.moment_arms

    def residual(self, forces: np.ndarray) -> np.ndarray:
        """(3,) imbalance M_ext + sum F_i m_i on the motion axes, N m."""
        return self.external_moment + self.muscle_moment(forces)

    def joint_reaction_J(self, forces: np.ndarray) -> np.ndarray:
        """(3,) force of the humerus on the glenoid in J, N (SPEC §3 Equ. 23)."""
        return np.asarray(forces, float) @ self.lines_of_action + self.external_force_J

    @classmethod
    def from_arrays(cls, pose: Pose, ids, moment_arms, lines_of_action, pcsa_m2, load: Load, *,
                    rotator_cuff=None, fmax_N=None, glenoid: Glenoid | None = None) -> "ForceProblem":
        """Build a problem from raw arrays (hand-built problems, tests)."""
        ids = tuple(ids)
        K = len(ids)
        m = finite_array("moment_arms (m)", moment_arms, (K, 3))
        u = finite_array("lines_of_action", lines_of_action, (K, 3))
        pcsa = finite_array("pcsa_m2", pcsa_m2, (K,))
        if np.any(pcsa <= 0):
            raise InputError(f"pcsa_m2 must be positive, given {pcsa.tolist()}.")
        fmax = SPECIFIC_TENSION_PA * pcsa if fmax_N is None else finite_array("fmax_N", fmax_N, (K,))
        rc = np.zeros(K, bool) if rotator_cuff is None else np.asarray(rotator_cuff, bool)
        axes = pose.motion_axes.matrix
        M_J = load.moment_J(pose)
        return cls(pose, ids, m, u, pcsa, fmax, rc, np.ones(K, bool), load, axes @ M_J, M_J, load.force_J(),
                   axes, glenoid)

    @classmethod
    def from_paths(cls, anatomy: Anatomy, paths, load: Load, *, disable: Iterable[str] = (),
                   pcsa_scale: Mapping[str, float] | None = None) -> "ForceProblem":
        """Build the problem from wrapped paths (:class:`~shoulder_drake.MusclePaths`).

        Parameters
        ----------
        anatomy : Anatomy
        paths : MusclePaths at the pose of interest
        load : Load
        disable : ids of segments that cannot act (e.g. a supraspinatus tear)
        pcsa_scale : id -> factor on PCSA (and so on Fmax), e.g. {"SSP1": 0.5}
        """
        if isinstance(disable, str):
            disable = [s.strip() for s in disable.split(",") if s.strip()]
        disable = set(disable)
        scale = dict(pcsa_scale or {})
        for mid in disable | set(scale):
            if mid not in paths.ids:
                raise InputError(f"unknown muscle id {mid!r}; known ids are {list(paths.ids)}.")
        for mid, f in scale.items():
            if not np.isfinite(f) or f <= 0:
                raise InputError(f"pcsa_scale[{mid!r}] must be a positive finite factor, given {f!r}.")
        segs = [anatomy.muscle(i) for i in paths.ids]
        pcsa = np.array([s.pcsa_m2 * scale.get(s.id, 1.0) for s in segs])
        enabled = np.array([s.id not in disable for s in segs])
        fmax = np.where(enabled, SPECIFIC_TENSION_PA * pcsa, 0.0)
        pose = paths.pose
        axes = pose.motion_axes.matrix
        M_J = load.moment_J(pose)
        return cls(pose, paths.ids, paths.moment_arms_m, paths.lines_of_action, pcsa, fmax,
                   np.array([s.is_rotator_cuff for s in segs]), enabled, load, axes @ M_J, M_J,
                   load.force_J(), axes, anatomy.glenoid)


__all__ = ["ForceProblem"]
