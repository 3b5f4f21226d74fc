"""Joint frame J, ISB pose angles, motion axes and the scapulohumeral rhythm.

Frame J (SPEC §1): origin at the glenohumeral rotation centre (the centre of
the sphere fitted to the humeral head), **X lateral** along the scapular
plane, **Y anterior** (normal to the scapular plane), **Z superior**; right
shoulder; the scapula is fixed in J.  The humerus frame H coincides with J
at rest (arm hanging, shaft along -Z) and moves with the humerus.

Pose (ISB sequence, humerus relative to scapula)::

    R_JH(alpha, beta, gamma) = Rz(alpha) @ E(beta) @ Rz(gamma),  E(beta) = Ry(-beta)

* ``alpha`` plane of elevation, + moves the elevation plane anteriorly
  (0 = scapular plane);
* ``beta`` elevation, + lifts the arm (E is a rotation about -Y, so at
  (0, 90 deg, 0) the shaft points along +X, at (90 deg, 90 deg, 0) along +Y);
* ``gamma`` axial rotation about the humeral long axis, + is internal
  rotation (for the right arm a rotation about +Z_H turns the anterior
  surface of the humerus medially).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._checks import finite_array, finite_scalar
from ..errors import InputError

# Supported ranges (radians).  Wider than the thesis (0-120 deg elevation) so
# users can explore, narrow enough that the Euler sequence stays meaningful.
PLANE_RANGE = (-np.pi / 2, np.pi)
ELEVATION_RANGE = (0.0, np.pi)
AXIAL_RANGE = (-np.pi / 2, np.pi / 2)

#: Elevation (rad, 10 deg) below which the plane of elevation counts towards
#: the axial rotation limit (see :attr:`Pose.effective_axial_rotation`).
AXIAL_COUPLING_ELEVATION = np.radians(10.0)

# Slack on every range test, so that values computed from degrees land inside.
_TOL = 1e-12


def rot_x(angle: float) -> np.ndarray:
    """Rotation matrix (3, 3) about +X by ``angle`` rad."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(angle: float) -> np.ndarray:
    """Rotation matrix (3, 3) about +Y by ``angle`` rad."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(angle: float) -> np.ndarray:
    """Rotation matrix (3, 3) about +Z by ``angle`` rad."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class MotionAxes:
    """Orthonormal triad on which moments about the joint centre are reported.

    All vectors are unit vectors in J.  Components are ordered as the thesis
    orders them: elevation, plane of elevation, axial rotation.

    Attributes
    ----------
    elevation : (3,) float
        Elevation rotation axis, normal to the plane of elevation; a moment
        with positive component on it elevates the arm.
    plane_of_elevation : (3,) float
        ``axial x elevation``; a positive component moves the humerus
        anteriorly (horizontal flexion at 90 deg, forward flexion at rest).
    axial_rotation : (3,) float
        Humeral long axis pointing proximally; positive = internal rotation.
    """

    elevation: np.ndarray
    plane_of_elevation: np.ndarray
    axial_rotation: np.ndarray

    @property
    def matrix(self) -> np.ndarray:
        """(3, 3) array whose rows are the axes; ``matrix @ v`` gives components."""
        return np.vstack([self.elevation, self.plane_of_elevation, self.axial_rotation])

    def components(self, vectors_J: np.ndarray) -> np.ndarray:
        """Components of vectors (..., 3) in J on the triad, shape (..., 3)."""
        return np.asarray(vectors_J, dtype=float) @ self.matrix.T


@dataclass(frozen=True)
class Pose:
    """Glenohumeral pose in ISB angles, radians (see module docstring).

    Parameters
    ----------
    plane_of_elevation : float, rad, in [-pi/2, pi]
    elevation : float, rad, in [0, pi]
    axial_rotation : float, rad, in [-pi/2, pi/2]; + = internal rotation

    Notes
    -----
    Supported poses.  Besides the three ranges above, the *effective axial
    rotation* (:attr:`effective_axial_rotation`) must lie in
    :data:`AXIAL_RANGE`::

        axial + w * plane,   w = max(0, 1 - elevation / AXIAL_COUPLING_ELEVATION)

    Why: at zero elevation the ISB sequence degenerates,
    ``R_JH = Rz(plane + axial)``, so the plane angle is itself a turn of
    the humerus about its long axis; ``(pi, 0, 0)`` is a 180 deg axial
    rotation that the axial range alone would let through.  Within a few
    degrees of rest the same holds nearly (the humerus is twisted by
    ``plane + axial`` relative to the rest pose, whatever ISB calls its
    axial angle).  The weight w makes that constraint exact at rest and
    fades it out linearly up to :data:`AXIAL_COUPLING_ELEVATION` (10 deg),
    above which the three ranges are independent, as before.  So the set of
    supported orientations has no gap: no pose close to rest hides a large
    twist.  Every pose with plane 0, and every pose at 10 deg elevation or
    more that lies in the three ranges, is supported.

    At elevation pi (arm overhead) the sequence degenerates too
    (``R_JH = Rz(plane - axial) Ry(-pi)``), but there the long axis points
    the other way and no rest reference exists; no extra rule applies.

    Examples
    --------
    >>> import numpy as np
    >>> Pose(0.0, np.pi / 2, 0.0).shaft_direction.round(6).tolist()
    [1.0, 0.0, 0.0]
    """

    plane_of_elevation: float = 0.0
    elevation: float = 0.0
    axial_rotation: float = 0.0

    def __post_init__(self) -> None:
        for name, rng in (
            ("plane_of_elevation", PLANE_RANGE),
            ("elevation", ELEVATION_RANGE),
            ("axial_rotation", AXIAL_RANGE),
        ):
            v = finite_scalar(f"Pose.{name} (rad)", getattr(self, name))
            # Users passing degrees by mistake are the common case: say "radians".
            if not rng[0] - _TOL <= v <= rng[1] + _TOL:
                raise InputError(
                    f"Pose.{name} must lie in [{rng[0]:.4f}, {rng[1]:.4f}] rad, given {v!r} rad. "
                    "Angles are in radians at the Python API."
                )
            object.__setattr__(self, name, v)
        eff = self.effective_axial_rotation
        lo, hi = AXIAL_RANGE
        if not lo - _TOL <= eff <= hi + _TOL:
            raise InputError(
                f"Pose.axial_rotation: the effective axial rotation {eff:.4f} rad (axial_rotation "
                f"{self.axial_rotation:.4f} + {self._coupling:.4f} x plane_of_elevation {self.plane_of_elevation:.4f}"
                f" rad at elevation {self.elevation:.4f} rad) must lie in [{lo:.4f}, {hi:.4f}] rad: below "
                f"{AXIAL_COUPLING_ELEVATION:.4f} rad elevation the plane of elevation also turns the humerus about "
                "its long axis (at rest it is one with the axial rotation). Angles are in radians at the Python API."
            )

    @property
    def _coupling(self) -> float:
        return max(0.0, 1.0 - self.elevation / AXIAL_COUPLING_ELEVATION)

    @property
    def effective_axial_rotation(self) -> float:
        """``axial + w * plane``, rad: the axial rotation the limit applies to (class Notes).

        At zero elevation (w = 1) this is the true turn of the humerus about
        its long axis from rest; at 10 deg elevation or more (w = 0) it is
        the ISB axial rotation.
        """
        return self.axial_rotation + self._coupling * self.plane_of_elevation

    @classmethod
    def from_degrees(cls, plane_of_elevation: float = 0.0, elevation: float = 0.0,
                     axial_rotation: float = 0.0) -> "Pose":
        """Build a pose from angles in degrees (CLI and figure convenience)."""
        return cls(np.radians(finite_scalar("plane_of_elevation (deg)", plane_of_elevation)),
                   np.radians(finite_scalar("elevation (deg)", elevation)),
                   np.radians(finite_scalar("axial_rotation (deg)", axial_rotation)))

    @property
    def degrees(self) -> tuple[float, float, float]:
        """(plane, elevation, axial) in degrees."""
        return tuple(float(np.degrees(a)) for a in (self.plane_of_elevation, self.elevation,
                                                    self.axial_rotation))  # type: ignore[return-value]

    @property
    def R_JH(self) -> np.ndarray:
        """(3, 3) rotation of the humerus frame H in J."""
        return rot_z(self.plane_of_elevation) @ rot_y(-self.elevation) @ rot_z(self.axial_rotation)

    @property
    def shaft_direction(self) -> np.ndarray:
        """(3,) unit vector in J along the humeral shaft, pointing distally."""
        return self.R_JH @ np.array([0.0, 0.0, -1.0])

    @property
    def motion_axes(self) -> MotionAxes:
        """The moment triad of SPEC §1 at this pose (no gimbal lock at rest)."""
        e_axial = self.R_JH @ np.array([0.0, 0.0, 1.0])
        e_elev = rot_z(self.plane_of_elevation) @ np.array([0.0, -1.0, 0.0])
        e_plane = np.cross(e_axial, e_elev)
        return MotionAxes(e_elev, e_plane, e_axial)

    def to_joint(self, p_H: np.ndarray) -> np.ndarray:
        """Map points (..., 3) in the humerus frame H (m) to J (m)."""
        return np.asarray(p_H, dtype=float) @ self.R_JH.T


def rhythm_rotation(elevation: float, ratio: float = 0.5) -> np.ndarray:
    """Rotation R_TJ (3, 3) of J in the thorax frame T for a GH elevation.

    With the 2:1 scapulohumeral rhythm (``ratio`` = scapular upward rotation
    per unit of GH elevation = 0.5) the scapula has turned upward by
    ``ratio * elevation`` about the scapular-plane normal (J's Y).  Upward
    rotation turns the glenoid (+X) towards superior (+Z), i.e. Ry(-angle).
    At rest T and J coincide (gravity along -Z).
    """
    e = finite_scalar("elevation (rad)", elevation)
    r = finite_scalar("ratio", ratio)
    return rot_y(-r * e)


def thorax_to_joint(v_T: np.ndarray, elevation: float, ratio: float = 0.5) -> np.ndarray:
    """Express vectors (..., 3) given in the thorax frame T in J.

    Parameters
    ----------
    v_T : (..., 3) float
        Vectors in the thorax frame (e.g. gravity (0, 0, -35) N).
    elevation : float, rad
        Glenohumeral elevation; the scapula has rotated by ``ratio * elevation``.
    ratio : float
        Scapular upward rotation per GH elevation (0.5 = the 2:1 rhythm).

    Returns
    -------
    (..., 3) float, the same vectors in J.
    """
    v = np.asarray(v_T, dtype=float)
    if v.shape[-1] != 3 or not np.all(np.isfinite(v)):
        finite_array("v_T", v, (3,))
    return v @ rhythm_rotation(elevation, ratio)  # v_J = R_TJ^T v_T


__all__ = [
    "Pose", "MotionAxes", "rot_x", "rot_y", "rot_z", "rhythm_rotation", "thorax_to_joint",
    "PLANE_RANGE", "ELEVATION_RANGE", "AXIAL_RANGE", "AXIAL_COUPLING_ELEVATION",
]
