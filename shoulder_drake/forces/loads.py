"""External loads on the humerus: a force at a point, a pure torque, the arm weight.

Loads are given in J at the pose (use :func:`thorax_load` to rotate a
thorax-frame load with the scapulohumeral rhythm).  Points of application
are in the humerus frame H, so they move with the arm.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .._checks import finite_array, finite_scalar
from ..anatomy.frames import Pose, thorax_to_joint

#: Arm weight used by the thesis's abduction study: 35 N at 0.3 m from the
#: head centre along the humerus (SPEC §3).
ARM_WEIGHT_N = 35.0
ARM_WEIGHT_DISTANCE_M = 0.3
#: Distance from the head centre to the hand along the (straight) arm, m,
#: used for hand loads and the thesis's 15 N x 0.6 m worked cases.
HAND_DISTANCE_M = 0.6


@dataclass(frozen=True, kw_only=True)
class PointForce:
    """A force F_J (3,) N, in J, applied at p_H (3,) m in the humerus frame."""

    force_J_N: np.ndarray
    p_H: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "force_J_N", finite_array("force_J_N (N)", self.force_J_N, (3,)))
        object.__setattr__(self, "p_H", finite_array("p_H (m)", self.p_H, (3,)))


@dataclass(frozen=True, kw_only=True)
class Load:
    """External load on the humerus at one pose.

    Attributes
    ----------
    forces : tuple of PointForce
    torque_J_Nm : (3,) float, N m, a pure torque in J
    label : str
    """

    forces: tuple[PointForce, ...] = ()
    torque_J_Nm: np.ndarray = field(default_factory=lambda: np.zeros(3))
    label: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "torque_J_Nm", finite_array("torque_J_Nm (N m)", self.torque_J_Nm, (3,)))
        object.__setattr__(self, "forces", tuple(self.forces))

    def __add__(self, other: "Load") -> "Load":
        return Load(forces=self.forces + other.forces, torque_J_Nm=self.torque_J_Nm + other.torque_J_Nm,
                    label=" + ".join(x for x in (self.label, other.label) if x))

    def force_J_N(self) -> np.ndarray:
        """(3,) resultant external force in J, N."""
        return np.sum([f.force_J_N for f in self.forces], axis=0) if self.forces else np.zeros(3)

    def moment_J_Nm(self, pose: Pose) -> np.ndarray:
        """(3,) external moment about the joint centre in J, N m."""
        m = np.array(self.torque_J_Nm, dtype=float)
        for f in self.forces:
            m = m + np.cross(pose.R_JH @ f.p_H, f.force_J_N)
        return m


def force_at(force_J_N, p_H, label: str = "force") -> Load:
    """A force (3,) N in J applied at p_H (3,) m in the humerus frame."""
    return Load(forces=(PointForce(force_J_N=np.asarray(force_J_N, float), p_H=np.asarray(p_H, float)),), label=label)


def torque(torque_J_Nm, label: str = "torque") -> Load:
    """A pure torque (3,) N m in J."""
    return Load(torque_J_Nm=np.asarray(torque_J_Nm, float), label=label)


def thorax_load(force_T_N, p_H, pose: Pose, rhythm: float = 0.5, label: str = "force") -> Load:
    """A force given in the thorax frame (e.g. gravity), rotated into J by the rhythm."""
    return force_at(thorax_to_joint(np.asarray(force_T_N, float), pose.elevation, rhythm), p_H, label)


def arm_weight(pose: Pose, weight_N: float = ARM_WEIGHT_N, distance_m: float = ARM_WEIGHT_DISTANCE_M,
               hand_load_N: float = 0.0, hand_distance_m: float = HAND_DISTANCE_M, rhythm: float = 0.5) -> Load:
    """Arm weight (and an optional hand load) as gravity in the thorax, with the 2:1 rhythm.

    Parameters
    ----------
    pose : Pose
    weight_N : float, N; applied at ``distance_m`` along the humeral long axis.
    hand_load_N : float, N; a weight held in the hand at ``hand_distance_m``.
    rhythm : float, scapular upward rotation per GH elevation (0.5 = 2:1).
    """
    w = finite_scalar("weight_N", weight_N)
    h = finite_scalar("hand_load_N", hand_load_N)
    if w < 0 or h < 0:
        from ..errors import InputError

        raise InputError(f"weights must be >= 0 N, given weight_N={w:g}, hand_load_N={h:g}.")
    load = thorax_load([0.0, 0.0, -w], [0.0, 0.0, -finite_scalar("distance_m", distance_m)], pose, rhythm,
                       label=f"arm weight {w:g} N")
    if h > 0:
        load = load + thorax_load([0.0, 0.0, -h], [0.0, 0.0, -finite_scalar("hand_distance_m", hand_distance_m)],
                                  pose, rhythm, label=f"hand load {h:g} N")
    return load


def tangential_load(pose: Pose, axis: str, moment_Nm: float, distance_m: float = HAND_DISTANCE_M) -> Load:
    """A force at ``distance_m`` along the humerus whose moment is ``moment_Nm`` about a motion axis.

    Used for the thesis's worked cases (15 N at 0.6 m = 9 N m).  ``axis`` is
    ``elevation`` or ``plane_of_elevation``; the force is perpendicular to
    the humerus and to that axis.
    """
    ax = pose.motion_axes
    axes = {"elevation": ax.elevation, "plane_of_elevation": ax.plane_of_elevation}
    if axis not in axes:
        from ..errors import InputError

        raise InputError(f"axis must be one of {list(axes)}, given {axis!r}.")
    e = axes[axis]
    r = pose.shaft_direction * distance_m
    f_dir = np.cross(e, r)
    f_dir /= np.linalg.norm(f_dir)
    magnitude = finite_scalar("moment_Nm", moment_Nm) / distance_m
    return force_at(magnitude * f_dir, np.array([0.0, 0.0, -distance_m]), label=f"{moment_Nm:+g} N m on {axis}")


__all__ = ["Load", "PointForce", "force_at", "torque", "thorax_load", "arm_weight", "tangential_load",
           "ARM_WEIGHT_N", "ARM_WEIGHT_DISTANCE_M", "HAND_DISTANCE_M"]
