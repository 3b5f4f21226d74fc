"""Retinacula and sheaths: tunnels that hold a tendon where anatomy holds it.

A :class:`Sheath` is a tunnel fixed to a bone: a centre polyline (straight
for a groove, bent where a pulley turns the tendon) and a radius.  Every node
of the named segments whose nearest piece of the tunnel it lies along must
stay inside it; beyond its ends the tunnel opens as a funnel that lets go
within ``funnel_length_m``, so the string enters and leaves smoothly and is
not held far from the sheath.  It is general: any segment whose anatomy has
a retinaculum or a synovial sheath can be given one.

The default anatomy has one: the **bicipital groove** with the transverse
humeral ligament over it, which holds the long head of the biceps (BICL)
on the anterior humerus between the greater and lesser tubercles.  It is
found on the humerus mesh (:func:`bicipital_groove`): at levels 15-55 mm
below the head centre, the cross-section's radius is smallest, within the
anterior sector, at the groove floor between the two tubercles; the floor
points are fitted by a line, and the tunnel's centre line runs
``GROOVE_TENDON_RADIUS_M`` above the floor (the tendon lies in the groove).
Above the groove's top the **biceps pulley** (the coracohumeral and superior
glenohumeral ligaments, which turn the tendon into the joint) carries the
tunnel over the head, at the head's radius plus the tendon's, along the
great circle that continues the groove, for ``PULLEY_ARC_RAD``.  Without it
the tendon leaving the groove's top, nearly antipodal on the head to its
supraglenoid origin, can take the medial way round the head instead of
the way over it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._checks import readonly
from .._repr import summary_repr
from ..errors import ModelError

#: Levels (below the head centre, along the shaft) searched for the groove, m.
GROOVE_LEVELS_M = tuple(np.arange(-0.015, -0.0551, -0.005))
#: Angular sector searched, rad, about the anterior direction (+Y), positive towards lateral (+X).
GROOVE_SECTOR_RAD = (float(np.radians(-40.0)), float(np.radians(50.0)))
#: The tendon's radius: the tunnel's centre lies this far above the groove floor, m.
GROOVE_TENDON_RADIUS_M = 2.0e-3
#: Radius of the tunnel the tendon's centre line may move in (the groove's width and the ligament), m.
GROOVE_TUNNEL_RADIUS_M = 2.5e-3
#: Arc of the biceps pulley over the head, rad: beyond the groove's top the tunnel follows the head
#: (at its radius plus the tendon's) along the great circle that continues the groove, this far.
PULLEY_ARC_RAD = float(np.radians(30.0))
#: Beyond an end the funnel also lets go of points farther than this many ``funnel_length_m`` from the
#: mouth's centre: its wall (``r`` growing without bound towards ``funnel_length_m``) is nearly the end's
#: plane far from the axis, and a string curving back towards that plane (BICL round the head, near its
#: origin) was held by it 50 mm from the tunnel.
FUNNEL_REACH = 2.0


@dataclass(frozen=True, kw_only=True, eq=False, repr=False)
class Sheath:
    """A tunnel fixed to a bone that holds the named segments (body frame, m).

    name : str; body : ``humerus`` (frame H) or ``scapula`` (frame J)
    segments : ids of the segments it holds
    centre_line : (n, 3), n >= 2, the tunnel's centre line as a polyline from its top to its bottom
        (straight for a groove, bent where a pulley turns the tendon)
    radius_m : tunnel radius
    funnel_slope : beyond each end the tunnel opens as a funnel, ``r = R + slope * o^2 / (funnel_length_m - o)``
        at a distance ``o`` beyond the end: it leaves the tube with zero slope (a mouth without a rim
        edge, which a string bending out of the tunnel caught on and cycled) and opens at ``slope`` times
        ``o (2 L - o) / (L - o)^2``
    funnel_length_m : the funnel's radius becomes infinite this far beyond each end, m (``L`` above), so
        the sheath lets the tendon go continuously; further out, and farther than
        :data:`FUNNEL_REACH` ``* funnel_length_m`` from the mouth's centre, it holds nothing.  Defaults
        (0.25, 12 mm) let BICL leave its groove and pulley without a route change over the whole range.
        A cone without an end would hold the tendon far from the sheath, e.g. BICL across the whole
        humeral head.
    """

    name: str
    body: str
    segments: tuple[str, ...]
    centre_line: np.ndarray
    radius_m: float
    funnel_slope: float = 0.25
    funnel_length_m: float = 12e-3

    __repr__ = summary_repr

    def __post_init__(self) -> None:
        c = np.asarray(self.centre_line, float)
        if c.ndim != 2 or c.shape[1] != 3 or len(c) < 2 or not np.all(np.isfinite(c)):
            raise ModelError(f"Sheath {self.name!r}: centre_line must be (n >= 2, 3) finite, given shape {c.shape}.")
        if np.any(np.linalg.norm(np.diff(c, axis=0), axis=1) <= 0):
            raise ModelError(f"Sheath {self.name!r}: centre_line has repeated points.")
        object.__setattr__(self, "centre_line", readonly(c))

    @property
    def length_m(self) -> float:
        return float(np.linalg.norm(np.diff(self.centre_line, axis=0), axis=1).sum())

    def key(self) -> tuple:
        return (self.name, self.body, self.segments, tuple(np.round(self.centre_line, 12).ravel()), self.radius_m,
                self.funnel_slope, self.funnel_length_m)

    def _pieces(self, p: np.ndarray):
        """Per polyline piece k: phi (m, k) of its tube (capsule; the end pieces open as funnels) and the
        gradient (m, k, 3), and whether the point lies beyond the end of an end piece (m, k)."""
        C = self.centre_line
        a = C[:-1]
        t = C[1:] - a
        L = np.linalg.norm(t, axis=1)
        t = t / L[:, None]
        n = len(a)
        s = np.einsum("mkj,kj->mk", p[:, None, :] - a[None], t)
        lo = np.zeros(n)
        hi = L.copy()
        lo[0], hi[-1] = -np.inf, np.inf  # the end pieces extend along their axis into the funnels
        sc = np.clip(s, lo, hi)
        out = np.maximum(0.0, np.maximum(-sc, sc - L))  # distance beyond the nearer end, on an end piece
        perp = p[:, None, :] - (a[None] + sc[..., None] * t[None])
        dist = np.linalg.norm(perp, axis=2)
        free = (out >= self.funnel_length_m) | ((out > 0) & (dist >= FUNNEL_REACH * self.funnel_length_m))
        u = out / self.funnel_length_m
        q = np.maximum(np.where(free, 0.0, 1.0 - u), 1e-12)
        r = self.radius_m + self.funnel_slope * out * u / q
        dr = np.where(out > 0, self.funnel_slope * u * (2.0 - u) / (q * q), 0.0) * np.where(sc < 0, -1.0, 1.0)
        grad = dr[..., None] * t[None] - perp / np.maximum(dist, 1e-12)[..., None]
        # Beyond the funnel a piece holds nothing: a large distance, no gradient.
        phi = np.where(free, 1.0, r - dist)
        grad[free] = 0.0
        return phi, grad, out > 0

    def evaluate(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """phi (m,) = allowed radius - distance to the centre line (>= 0 inside), and its gradient (m, 3).

        The tunnel is the union of its pieces' tubes, so phi is their largest."""
        p = np.asarray(points, float)
        phi, grad, _ = self._pieces(p)
        k = np.argmax(phi, axis=1)
        i = np.arange(len(p))
        return phi[i, k], grad[i, k]

    def holds(self, points: np.ndarray) -> np.ndarray:
        """(m,) bool: the point lies along the tunnel proper (its nearest piece's span), not in a funnel."""
        p = np.asarray(points, float)
        phi, _, beyond = self._pieces(p)
        return ~beyond[np.arange(len(p)), np.argmax(phi, axis=1)]


def bicipital_groove(vertices_H: np.ndarray, faces: np.ndarray, segments: tuple[str, ...] = ("BICL",),
                     head_radius_m: float | None = None) -> Sheath:
    """The bicipital groove's tunnel, found on a humerus mesh in H (module docstring).

    Raises
    ------
    ModelError
        If no groove (a radius minimum between two higher tubercles) is found at enough levels.
    """
    import trimesh

    m = trimesh.Trimesh(np.asarray(vertices_H, float), np.asarray(faces), process=False)
    floor, centres = [], []
    lo, hi = GROOVE_SECTOR_RAD
    for z in GROOVE_LEVELS_M:
        sec = m.section(plane_origin=[0.0, 0.0, z], plane_normal=[0.0, 0.0, 1.0])
        if sec is None:
            continue
        P = np.asarray(sec.vertices)[:, :2]
        c = P.mean(0)
        d = P - c
        th = np.arctan2(d[:, 0], d[:, 1])  # 0 anterior, + lateral
        r = np.linalg.norm(d, axis=1)
        bins = np.linspace(lo - np.radians(30), hi + np.radians(30), 31)
        prof = np.array([r[(th >= a) & (th < b)].max() if ((th >= a) & (th < b)).any() else np.nan
                         for a, b in zip(bins[:-1], bins[1:])])
        mid = 0.5 * (bins[:-1] + bins[1:])
        sector = (mid >= lo) & (mid <= hi) & np.isfinite(prof)
        if not sector.any():
            continue
        k = int(np.flatnonzero(sector)[np.argmin(prof[sector])])
        left, right = prof[:k], prof[k + 1:]
        # A groove: both neighbouring tubercles stand higher than the floor.
        if np.nanmax(left, initial=0) < prof[k] + 1e-3 or np.nanmax(right, initial=0) < prof[k] + 1e-3:
            continue
        a = mid[k]
        floor.append([c[0] + prof[k] * np.sin(a), c[1] + prof[k] * np.cos(a), z])
        centres.append([c[0], c[1], z])
    if len(floor) < 4:
        raise ModelError(f"no bicipital groove found on the humerus mesh (at {len(floor)} of "
                         f"{len(GROOVE_LEVELS_M)} levels).")
    F = np.array(floor)
    centre = F.mean(0)
    _, _, vt = np.linalg.svd(F - centre)
    axis = vt[0] if vt[0][2] < 0 else -vt[0]  # pointing down the shaft
    s = (F - centre) @ axis
    top, bottom = centre + s.min() * axis, centre + s.max() * axis
    # Outward (away from the shaft axis) at the groove: the tunnel's centre lies above the floor.
    out = (F - np.array(centres)).mean(0)
    out -= (out @ axis) * axis
    out /= np.linalg.norm(out)
    lift = GROOVE_TENDON_RADIUS_M * out
    line = np.array([top + lift, bottom + lift])
    if head_radius_m is not None:
        line = np.vstack([_pulley_arc(top + lift, -axis, float(head_radius_m) + GROOVE_TENDON_RADIUS_M)[::-1],
                          line[1:]])
    return Sheath(name="bicipital groove", body="humerus", segments=tuple(segments), centre_line=line,
                  radius_m=GROOVE_TUNNEL_RADIUS_M)


def _pulley_arc(p0: np.ndarray, up: np.ndarray, radius_m: float, n: int = 8) -> np.ndarray:
    """(n + 1, 3) the pulley's centre line: from the groove's top ``p0`` over the head (centred at H's
    origin) along the great circle that continues the groove's direction ``up``, for
    ``PULLEY_ARC_RAD``; its distance from the centre blends from ``|p0|`` to ``radius_m``."""
    r0 = float(np.linalg.norm(p0))
    nrm = p0 / r0
    v = up - (up @ nrm) * nrm
    v /= np.linalg.norm(v)
    th = np.linspace(0.0, PULLEY_ARC_RAD, n + 1)
    rad = r0 + (radius_m - r0) * th / PULLEY_ARC_RAD
    return rad[:, None] * (np.cos(th)[:, None] * nrm + np.sin(th)[:, None] * v)


__all__ = ["Sheath", "bicipital_groove", "GROOVE_TENDON_RADIUS_M", "GROOVE_TUNNEL_RADIUS_M"]
