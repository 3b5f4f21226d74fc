"""Options and results of the wrapping stage: :class:`WrapOptions`, :class:`MusclePath`, :class:`MusclePaths`.

Everything here is a frozen, keyword-only dataclass in SI units and the
joint frame J.  Results print as short summaries (arrays by shape) and
turn into the JSON schema of ``shoulder-drake paths --json`` with
``to_dict()``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Iterator

import numpy as np

from .._json import jsonable
from .._repr import summary_repr
from ..anatomy.frames import Pose
from ..errors import InputError
from ..anatomy.articular import ArticularParameters
from .solver import SolverSettings

#: The wrapping bodies, in the order of the fields and of ``phi``'s columns.
BODY_NAMES = ("humerus", "scapula")
#: Names of the motion axes, in the order of ``moment_arms_m``'s components.
MOTION_AXIS_NAMES = ("elevation", "plane_of_elevation", "axial_rotation")
#: Names of the pose angles, in the order of ``Pose.degrees``.
POSE_ANGLE_NAMES = ("plane_of_elevation", "elevation", "axial_rotation")


@dataclass(frozen=True, kw_only=True)
class WrapOptions:
    """Discretisation and route-control options (SI units).

    Attributes
    ----------
    node_spacing_m : float, m
        Target spacing of string nodes.
    min_nodes, max_nodes : int
        Bounds on interior nodes per segment.
    contact_tol_m : float, m
        A node within this distance of a body touches it.
    continuation_step_rad : float, rad
        Largest humerus rotation between warm starts.
    continuation_tol_m : float, m
        Stopping tolerance of the intermediate steps of a continuation
        (every step but the last, which stops at ``solver.tol_m``): they only
        carry the route to the target pose.  10 um (node spacing 2.5 mm)
        keeps the route and cuts a continuation's iterations by ~40 %; the
        solved pose moves by ~1e-7 m, below ``solver.tol_m``.
    anchor_every : int
        In sweeps, restart the continuation from rest every so many poses.
    route_tol_m, route_ma_rate_m : float (m, m/rad)
        Thresholds of the route-change test (see :func:`.sweep.flag_route_events`).
    origin_clearance_m : float, m
        Radius of the ball around each scapular origin that is not part of
        the scapula's wrapping surface for that segment.  Table points
        snapped onto a thin process can sit on the far side of an edge;
        without this the discrete string hooks round the edge in a span it
        cannot resolve (chords up to 3x the node spacing) and its length
        loses the moment-arm identity.  Insertions are never exempted.
        2 mm since the scapula is warped onto the table's origins (it was
        5 mm when origins snapped 9-11 mm onto the rigidly fitted bone);
        without any, DEL5's string from the edge of the spine loses the
        identity by 1.8 mm (0.6 mm with 2 mm).
    skin_m : float, m
        Nodes are kept this far outside the field's zero level, which
        absorbs the interpolation error of the fields (99th percentile
        0.05 mm on the humerus) so no node ends inside the exact mesh.
    articular : ArticularParameters or None
        The joint's articular geometry the paths wrap over, the same the
        contact model uses (:mod:`.obstacles`): the cartilage-covered head
        cap on the humerus, the glenoid cartilage and labrum (filled behind
        to the bone) on the scapula, so nothing passes between head and
        socket.  Default: the contact model's default parameters; a study
        or command with an articular what-if (labrum removed, version)
        wraps with its own parameters, so it changes both stages.  None:
        the bare bone meshes (the model before issue 12, where the biceps
        long head ran through the joint gap).
    sheaths : bool
        Hold segments in the anatomy's sheaths (``Anatomy.sheaths``: the
        bicipital groove and the biceps pulley over the head for the long
        head of the biceps, which then runs over the head and abducts at
        0-60 deg).  Default on.
    solver : SolverSettings
    """

    node_spacing_m: float = 2.5e-3
    min_nodes: int = 16
    max_nodes: int = 120
    contact_tol_m: float = 2e-5
    continuation_step_rad: float = math.radians(3.0)
    continuation_tol_m: float = 1e-5
    anchor_every: int = 50
    route_tol_m: float = 0.05e-3
    route_ma_rate_m: float = 0.5
    origin_clearance_m: float = 2e-3
    skin_m: float = 5e-5
    articular: ArticularParameters | None = field(default_factory=ArticularParameters)
    sheaths: bool = True
    solver: SolverSettings = field(default_factory=SolverSettings)


def _floats(a: np.ndarray) -> list[float]:
    return [float(x) for x in np.asarray(a).ravel()]


@dataclass(frozen=True, kw_only=True, eq=False, repr=False)
class MusclePath:
    """The wrapped path of one segment at one pose (all in J, metres).

    Attributes
    ----------
    id : str
    points : (n + 2, 3) float, m
        Polyline from insertion to origin.
    length_m : float, m
    contact_points : (c, 3) float, m
        Nodes touching a wrapping body; ``contact_bodies`` names the body of each.
    contact_bodies : tuple of str, length c
    exit_point_m : (3,) float, m
        Last point of contact with the humerus (insertion if none).
    line_of_action : (3,) float
        Unit vector from the exit point towards the next path point.
    moment_arm_vector_m : (3,) float, m
        r x u about the joint centre, in J.
    moment_arms_m : (3,) float, m
        Components on the motion axes (elevation, plane of elevation, axial rotation).
    min_clearance_m : float, m
        Smallest signed distance of the interior nodes to the wrapping bodies
        (0 when wrapping; negative would mean penetration).
    converged : bool
    iterations : int
    route_event : str
        "" or "contact_change" or "route_change" (relative to the previous pose of a sweep).
    """

    id: str
    points: np.ndarray
    length_m: float
    contact_points: np.ndarray
    contact_bodies: tuple[str, ...]
    exit_point_m: np.ndarray
    line_of_action: np.ndarray
    moment_arm_vector_m: np.ndarray
    moment_arms_m: np.ndarray
    min_clearance_m: float
    converged: bool
    iterations: int
    route_event: str = ""

    __repr__ = summary_repr

    @property
    def status(self) -> str:
        """"converged" or "not_converged"."""
        return "converged" if self.converged else "not_converged"

    @property
    def touches(self) -> tuple[str, ...]:
        """Bodies the path touches, in body order."""
        return tuple(b for b in BODY_NAMES if b in self.contact_bodies)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (one entry of ``segments`` in ``shoulder-drake paths --json``)."""
        return jsonable({
            "id": self.id, "length_m": self.length_m,
            "moment_arm_m": dict(zip(MOTION_AXIS_NAMES, _floats(self.moment_arms_m))),
            "line_of_action": _floats(self.line_of_action), "exit_point_m": _floats(self.exit_point_m),
            "contact_bodies": list(self.touches), "n_contact_nodes": len(self.contact_points),
            "min_clearance_m": self.min_clearance_m, "status": self.status, "iterations": self.iterations,
        })


@dataclass(frozen=True, kw_only=True, eq=False, repr=False)
class MusclePaths:
    """All requested segments at one pose.

    Attributes
    ----------
    pose : Pose
    anatomy_id : str
    paths : tuple of MusclePath, length K (in the requested order)
    wall_time_s : float, s
    warnings : tuple of str
        Problems found at this pose, e.g. an attachment inside the other
        bone (its path cannot be trusted), or paths that did not converge.
    """

    pose: Pose
    anatomy_id: str
    paths: tuple[MusclePath, ...]
    wall_time_s: float
    warnings: tuple[str, ...] = ()

    __repr__ = summary_repr

    @property
    def ids(self) -> tuple[str, ...]:
        return tuple(p.id for p in self.paths)

    def __getitem__(self, muscle_id: str) -> MusclePath:
        for p in self.paths:
            if p.id == muscle_id:
                return p
        raise InputError(f"unknown muscle id {muscle_id!r}; these paths hold {list(self.ids)}.")

    def __len__(self) -> int:
        return len(self.paths)

    def __iter__(self) -> Iterator[MusclePath]:
        return iter(self.paths)

    @property
    def lengths_m(self) -> np.ndarray:
        """(K,) path lengths, m."""
        return np.array([p.length_m for p in self.paths])

    @property
    def moment_arms_m(self) -> np.ndarray:
        """(K, 3) moment arms on (elevation, plane of elevation, axial rotation), m."""
        return np.array([p.moment_arms_m for p in self.paths])

    @property
    def lines_of_action(self) -> np.ndarray:
        """(K, 3) unit lines of action in J."""
        return np.array([p.line_of_action for p in self.paths])

    @property
    def points_of_application_m(self) -> np.ndarray:
        """(K, 3) exit points on the humerus in J, m."""
        return np.array([p.exit_point_m for p in self.paths])

    @property
    def converged(self) -> bool:
        return all(p.converged for p in self.paths)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary: the ``shoulder-drake paths --json`` schema without ``wall_time_s``.

        Keys: ``anatomy``, ``pose_deg`` (plane_of_elevation, elevation,
        axial_rotation in degrees), ``segments`` (:meth:`MusclePath.to_dict`
        of each path, in order) and ``warnings``.  Non-finite numbers become
        None (strict JSON).
        """
        return {
            "anatomy": self.anatomy_id,
            "pose_deg": jsonable(dict(zip(POSE_ANGLE_NAMES, self.pose.degrees))),
            "segments": [p.to_dict() for p in self.paths],
            "warnings": list(self.warnings),
        }


__all__ = ["WrapOptions", "MusclePath", "MusclePaths", "BODY_NAMES", "MOTION_AXIS_NAMES", "POSE_ANGLE_NAMES"]
