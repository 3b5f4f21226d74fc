"""Joint-stability criteria: geometric (line of action inside the rim) and stability ratio.

Both take the joint reaction F (force of the humerus on the glenoid, J) and
work in the glenoid frame: compression C = -F . n, shear S = (F . s, F . a).
The shear direction angle is measured in the glenoid plane from superior
towards anterior: superior 0, antero-superior 45 deg, anterior 90 deg, ...,
postero-superior 315 deg (the eight cadaver-protocol directions).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._checks import finite_array
from ..anatomy.glenoid import DIRECTION_NAMES, Glenoid
from ..errors import InputError


#: Default directional limits: the Lippitt-fitted polynomial of Hasan et al.
#: (2025) as tabulated in data/reference/T1_stability_ratios.csv (rows
#: T1-004..T1-011; labels tentative), 50 N compression, labrum intact.  Used
#: when no computed limits are given; the elevation study uses the contact
#: model's own ratios instead (:func:`shoulder_drake.contact.stability.stability_table`).
DEFAULT_LIMITS = (0.509, 0.336, 0.273, 0.427, 0.534, 0.444, 0.296, 0.350)


@dataclass(frozen=True, kw_only=True)
class StabilityEval:
    """Result of a stability test on one joint reaction.

    compression_N, superior_N, anterior_N : glenoid-frame components
    ratio : |shear| / compression (inf if no compression)
    direction_rad : shear direction (0 superior, pi/2 anterior)
    limit : the allowed ratio in that direction (nan for the geometric test)
    stable : bool
    """

    compression_N: float
    superior_N: float
    anterior_N: float
    ratio: float
    direction_rad: float
    limit: float
    stable: bool


def glenoid_components(glenoid: Glenoid, F_J: np.ndarray) -> tuple[float, float, float]:
    """(compression, superior shear, anterior shear) of a force on the glenoid, N."""
    F = np.asarray(F_J, float)
    return float(-F @ glenoid.normal), float(F @ glenoid.superior), float(F @ glenoid.anterior)


def _ratio(glenoid: Glenoid, F_J: np.ndarray) -> tuple[float, float, float, float, float]:
    c, s, a = glenoid_components(glenoid, F_J)
    shear = float(np.hypot(s, a))
    ratio = shear / c if c > 0 else float("inf")
    return c, s, a, ratio, float(np.arctan2(a, s) % (2 * np.pi))


@dataclass(frozen=True)
class RatioCriterion:
    """Stable if shear / compression <= the limit in the shear direction.

    Parameters
    ----------
    limits : (k,) float, k >= 8, ratios at equally spaced directions starting
        superior and turning towards anterior (see module docstring).
        Between two of them the limit is the straight chord joining their
        points in the (superior, anterior) shear-ratio plane, not a linear
        interpolation in angle: the measured limits of the contact model fall
        fast away from superior and inferior, and the angle-linear curve
        overestimated them by up to 8 % in between (it bulges outside the
        chord wherever neighbouring limits differ).
    """

    limits: tuple[float, ...] = DEFAULT_LIMITS
    name: str = "ratio"

    def __post_init__(self) -> None:
        lim = finite_array("limits", self.limits, (None,))
        if len(lim) < 8 or np.any(lim <= 0):
            raise InputError(f"limits must hold 8 or more positive ratios, given {lim.tolist()}.")
        object.__setattr__(self, "limits", tuple(float(x) for x in lim))

    @property
    def angles(self) -> np.ndarray:
        return np.arange(len(self.limits)) * 2 * np.pi / len(self.limits)

    def limit(self, direction_rad: float) -> float:
        """The limit in a shear direction: the ray's distance to the chord of the two neighbouring limits."""
        k = len(self.limits)
        step = 2 * np.pi / k
        t = float(direction_rad) % (2 * np.pi)
        i = min(int(t // step), k - 1)
        l0, l1 = self.limits[i], self.limits[(i + 1) % k]
        u = t - i * step
        # Polar form of the line through (l0, 0) and (l1, step): 1/r = (sin(step - u)/l0 + sin(u)/l1) / sin(step).
        return float(np.sin(step) / (np.sin(step - u) / l0 + np.sin(u) / l1))

    def evaluate(self, glenoid: Glenoid, F_J: np.ndarray) -> StabilityEval:
        c, s, a, ratio, d = _ratio(glenoid, F_J)
        lim = self.limit(d)
        # 1e-6 relative: the QP solvers meet their cone to about that accuracy.
        return StabilityEval(compression_N=c, superior_N=s, anterior_N=a, ratio=ratio, direction_rad=d, limit=lim,
                             stable=bool(c > 0 and ratio <= lim * (1 + 1e-6)))

    def halfspaces(self) -> tuple[np.ndarray, np.ndarray]:
        """The limit polygon's edges: rows (k_s, k_a) and offsets h with
        k_s S_s + k_a S_a <= h C for every edge, C the compression.

        The edges are the chords :meth:`limit` interpolates along, so for a
        convex polygon the constraints are exactly the criterion; at a reflex
        corner they cut a little more (a QP that satisfies them is stable).
        """
        th = self.angles
        lim = np.asarray(self.limits)
        pts = np.column_stack([lim * np.cos(th), lim * np.sin(th)])
        nxt = np.roll(pts, -1, axis=0)
        edge = nxt - pts
        normal = np.column_stack([edge[:, 1], -edge[:, 0]])  # outward for counter-clockwise points
        normal /= np.linalg.norm(normal, axis=1)[:, None]
        return normal, (normal * pts).sum(1)


@dataclass(frozen=True)
class LoadDependentRatioCriterion:
    """Directional limits that depend on the compression (a table over compressions).

    The contact model's stability ratio falls as the compression grows
    (compliant cartilage and labrum), so the limit for a joint reaction is
    taken at that reaction's own compression: linear interpolation between
    the tabulated compressions, clamped at the ends.

    Parameters
    ----------
    compressions_N : (m,) increasing compressions, N
    limits : (m, k) directional limits at each compression (k >= 8)
    """

    compressions_N: tuple[float, ...]
    limits: tuple[tuple[float, ...], ...]
    name: str = "ratio (load-dependent)"

    def __post_init__(self) -> None:
        c = finite_array("compressions_N", self.compressions_N, (None,))
        lim = finite_array("limits", self.limits, (len(c), None))
        if len(c) < 1 or np.any(np.diff(c) <= 0) or lim.shape[1] < 8:
            raise InputError(f"need increasing compressions and >= 8 limits per row, given {c.tolist()}, "
                             f"{lim.shape}.")

    def at(self, compression_N: float) -> RatioCriterion:
        c = np.asarray(self.compressions_N, float)
        lim = np.asarray(self.limits, float)
        row = np.array([np.interp(compression_N, c, lim[:, j]) for j in range(lim.shape[1])])
        return RatioCriterion(tuple(row), name=self.name)

    def evaluate(self, glenoid: Glenoid, F_J: np.ndarray) -> StabilityEval:
        c, _, _ = glenoid_components(glenoid, F_J)
        return self.at(max(c, self.compressions_N[0])).evaluate(glenoid, F_J)


@dataclass(frozen=True)
class GeometricCriterion:
    """Stable if the joint reaction's line, through the head centre, meets the
    glenoid plane inside the rim outline (thesis's geometric criterion); the
    outline is taken as its convex hull."""

    name: str = "geometric"

    def evaluate(self, glenoid: Glenoid, F_J: np.ndarray) -> StabilityEval:
        c, s, a, ratio, d = _ratio(glenoid, F_J)
        if c <= 0:  # pulls away from the glenoid
            return StabilityEval(compression_N=c, superior_N=s, anterior_N=a, ratio=ratio, direction_rad=d,
                                 limit=float("nan"), stable=False)
        # The line through the head centre meets the glenoid plane (at distance
        # D = |bone centre|) at D * shear / compression; same convex cone as the QP constraints (points on the rim count as inside).
        normals, h = self.halfspaces(glenoid)
        S = np.array([s, a]) / c
        return StabilityEval(compression_N=c, superior_N=s, anterior_N=a, ratio=ratio, direction_rad=d,
                             limit=float("nan"), stable=bool(np.max(normals @ S - h) <= 1e-9))

    def halfspaces(self, glenoid: Glenoid) -> tuple[np.ndarray, np.ndarray]:
        """Limits of the equivalent cone: the rim outline seen from the head centre,
        as ratios along its convex hull (a point inside the hull at distance
        D = |bone centre| from the centre subtends shear/compression = r / D)."""
        hull = _hull(glenoid.outline_2d()) / np.linalg.norm(glenoid.bone_center_m)
        nxt = np.roll(hull, -1, axis=0)
        edge = nxt - hull
        normal = np.column_stack([edge[:, 1], -edge[:, 0]])
        normal /= np.linalg.norm(normal, axis=1)[:, None]
        off = (normal * hull).sum(1)
        sign = np.sign(off)
        return normal * sign[:, None], off * sign


def _hull(points: np.ndarray) -> np.ndarray:
    """Convex hull (counter-clockwise) of the rim outline: the jagged mesh boundary
    is replaced by the rim it spans, for both the test and the QP cone."""
    from scipy.spatial import ConvexHull

    return points[ConvexHull(points).vertices]


#: Names of the stability criteria (``make_criterion``, the CLI's ``--stability``).
CRITERIA = ("none", "geometric", "ratio")


def make_criterion(name: str | None, limits=None):
    """``none`` / ``geometric`` / ``ratio`` (optionally with limits) -> criterion or None."""
    if name in (None, "none"):
        return None
    if name == "geometric":
        return GeometricCriterion()
    if name == "ratio":
        return RatioCriterion() if limits is None else RatioCriterion(tuple(limits))
    raise InputError(f"stability must be one of {list(CRITERIA)}, given {name!r}.")


__all__ = ["RatioCriterion", "LoadDependentRatioCriterion", "GeometricCriterion", "StabilityEval", "glenoid_components", "make_criterion",
           "DIRECTION_NAMES", "DEFAULT_LIMITS", "CRITERIA"]
