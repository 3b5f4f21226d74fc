"""The muscle-force problem at one pose: moment arms, lines of action, capacities, load."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Iterable, Mapping

import numpy as np

from .._checks import finite_array, readonly
from .._repr import summary_repr
from ..anatomy.frames import Pose
from ..anatomy.glenoid import Glenoid
from ..anatomy.model import Anatomy
from ..anatomy.muscles import SPECIFIC_TENSION_PA
from ..errors import InputError
from .loads import Load

if TYPE_CHECKING:
    from ..wrapping import MusclePaths


@dataclass(frozen=True, kw_only=True, eq=False, repr=False)
class ForceProblem:
    """Everything a force method needs, in SI units.

    Attributes
    ----------
    pose : Pose
    ids : tuple of str, K segments (disabled ones included, with zero capacity)
    moment_arms_m : (K, 3) float, m, on the motion axes (elevation, plane, axial)
    lines_of_action : (K, 3) float, unit vectors in J (humerus towards origin)
    pcsa_m2 : (K,) float, m^2, after weakening
    fmax_N : (K,) float, N, zero for disabled segments
    rotator_cuff : (K,) bool
    enabled : (K,) bool
    load : Load
    external_moment_Nm : (3,) float, N m, on the motion axes
    external_moment_J_Nm : (3,) float, N m, in J
    external_force_J_N : (3,) float, N, in J
    axes : (3, 3) float, rows = motion axes in J
    glenoid : Glenoid or None
        The socket the joint reaction is judged against (the contact stage's
        socket frame for version/inclination what-ifs); None: no stability.
    """

    pose: Pose
    ids: tuple[str, ...]
    moment_arms_m: np.ndarray
    lines_of_action: np.ndarray
    pcsa_m2: np.ndarray
    fmax_N: np.ndarray
    rotator_cuff: np.ndarray
    enabled: np.ndarray
    load: Load
    external_moment_Nm: np.ndarray
    external_moment_J_Nm: np.ndarray
    external_force_J_N: np.ndarray
    axes: np.ndarray
    glenoid: Glenoid | None = None

    __repr__ = summary_repr

    def __post_init__(self) -> None:
        K = len(self.ids)
        if K == 0:
            raise InputError("a force problem needs at least one muscle segment, given none.")
        for name, shape in (("moment_arms_m", (K, 3)), ("lines_of_action", (K, 3)), ("pcsa_m2", (K,)),
                            ("fmax_N", (K,)), ("external_moment_Nm", (3,)), ("external_moment_J_Nm", (3,)),
                            ("external_force_J_N", (3,)), ("axes", (3, 3))):
            object.__setattr__(self, name, readonly(finite_array(name, getattr(self, name), shape)))
        for name in ("rotator_cuff", "enabled"):
            v = np.asarray(getattr(self, name))
            if v.shape != (K,):
                raise InputError(f"{name} must hold one flag per segment ({K}), given shape {v.shape}.")
            object.__setattr__(self, name, readonly(v, bool))
        if np.any(self.fmax_N < 0):
            raise InputError(f"fmax_N must be >= 0, given {self.fmax_N.tolist()}.")

    @property
    def n(self) -> int:
        return len(self.ids)

    def muscle_moment(self, forces: np.ndarray) -> np.ndarray:
        """(3,) muscle moment on the motion axes, N m, for forces (K,) N."""
        return np.asarray(forces, float) @ self.moment_arms_m

    def residual(self, forces: np.ndarray) -> np.ndarray:
        """(3,) imbalance M_ext + sum F_i m_i on the motion axes, N m."""
        return self.external_moment_Nm + self.muscle_moment(forces)

    def joint_reaction_J_N(self, forces: np.ndarray) -> np.ndarray:
        """(3,) force of the humerus on the glenoid in J, N (SPEC §3 Equ. 23)."""
        return np.asarray(forces, float) @ self.lines_of_action + self.external_force_J_N

    @classmethod
    def from_arrays(cls, pose: Pose, ids, moment_arms_m, lines_of_action, pcsa_m2, load: Load, *,
                    rotator_cuff=None, fmax_N=None, glenoid: Glenoid | None = None) -> "ForceProblem":
        """Build a problem from raw arrays (hand-built problems, tests).

        Parameters
        ----------
        pose : Pose
        ids : K segment ids
        moment_arms_m : (K, 3) float, m, on the motion axes
        lines_of_action : (K, 3) float, unit vectors in J
        pcsa_m2 : (K,) float, m^2, each > 0
        load : Load
        rotator_cuff : (K,) bool, optional (default none)
        fmax_N : (K,) float, N, optional (default specific tension x PCSA)
        glenoid : Glenoid, optional
        """
        ids = tuple(ids)
        K = len(ids)
        if K == 0:
            raise InputError("ids must name at least one segment, given none.")
        pcsa = finite_array("pcsa_m2", pcsa_m2, (K,))
        if np.any(pcsa <= 0):
            raise InputError(f"pcsa_m2 must be positive, given {pcsa.tolist()}.")
        fmax = SPECIFIC_TENSION_PA * pcsa if fmax_N is None else finite_array("fmax_N", fmax_N, (K,))
        rc = np.zeros(K, bool) if rotator_cuff is None else np.asarray(rotator_cuff, bool)
        if rc.shape != (K,):
            raise InputError(f"rotator_cuff must hold one flag per segment ({K}), given shape {rc.shape}.")
        return cls._build(pose, ids, finite_array("moment_arms_m", moment_arms_m, (K, 3)),
                          finite_array("lines_of_action", lines_of_action, (K, 3)), pcsa, fmax, rc,
                          np.ones(K, bool), load, glenoid)

    @classmethod
    def from_paths(cls, anatomy: Anatomy, paths: "MusclePaths", load: Load, *, disable: Iterable[str] = (),
                   pcsa_scale: Mapping[str, float] | None = None,
                   glenoid: Glenoid | None = None) -> "ForceProblem":
        """Build the problem from wrapped paths.

        Parameters
        ----------
        anatomy : Anatomy
        paths : MusclePaths at the pose of interest
        load : Load
        disable : segments that cannot act (e.g. a supraspinatus tear): ids, muscle names (``"supraspinatus"``)
            or groups, as a list or a comma-separated string
        pcsa_scale : id -> factor on PCSA (and so on Fmax), e.g. {"SSP1": 0.5}
        glenoid : the socket to judge stability against; default ``anatomy.glenoid``.  A
            version or inclination what-if passes the contact stage's turned socket
            (:attr:`shoulder_drake.contact.plant.ContactPlant.socket_glenoid`).
        """
        from .._muscle_names import expand_muscle_names  # "supraspinatus" = SSP1, SSP2 (issue 16)

        off = set(expand_muscle_names("disable", disable, anatomy.muscles))
        scale = dict(pcsa_scale or {})
        for mid in off | set(scale):
            if mid not in paths.ids:
                raise InputError(f"unknown muscle id {mid!r}; known ids are {list(paths.ids)}.")
        for mid, f in scale.items():
            if not np.isfinite(f) or f <= 0:
                raise InputError(f"pcsa_scale[{mid!r}] must be a positive finite factor, given {f!r}.")
        segs = [anatomy.muscle(i) for i in paths.ids]
        pcsa = np.array([s.pcsa_m2 * scale.get(s.id, 1.0) for s in segs])
        enabled = np.array([s.id not in off for s in segs])
        # The segment's own Fmax (a table may give it), scaled with its PCSA.
        fmax = np.where(enabled, np.array([s.fmax_N * scale.get(s.id, 1.0) for s in segs]), 0.0)
        return cls._build(paths.pose, paths.ids, paths.moment_arms_m, paths.lines_of_action, pcsa, fmax,
                          np.array([s.is_rotator_cuff for s in segs]), enabled, load,
                          anatomy.glenoid if glenoid is None else glenoid)

    @classmethod
    def _build(cls, pose, ids, m, u, pcsa, fmax, rc, enabled, load: Load, glenoid) -> "ForceProblem":
        if not isinstance(load, Load):
            raise InputError(f"load must be a shoulder_drake Load, given {type(load).__name__}.")
        axes = pose.motion_axes.matrix
        M_J = load.moment_J_Nm(pose)
        return cls(pose=pose, ids=tuple(ids), moment_arms_m=m, lines_of_action=u, pcsa_m2=pcsa, fmax_N=fmax,
                   rotator_cuff=rc, enabled=enabled, load=load, external_moment_Nm=axes @ M_J,
                   external_moment_J_Nm=M_J, external_force_J_N=load.force_J_N(), axes=axes, glenoid=glenoid)


__all__ = ["ForceProblem"]
