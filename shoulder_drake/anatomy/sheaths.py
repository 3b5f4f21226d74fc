"""Retinacula and sheaths: tunnels that hold a tendon where anatomy holds it.

A :class:`Sheath` is a straight tunnel fixed to a bone (a centre line from
``p_top`` to ``p_bottom`` and a radius): every node of the named segments
whose projection falls on the tunnel must stay inside it; beyond its ends
the tunnel opens as a funnel, so the string enters and leaves smoothly.
It is general: any segment whose anatomy has a retinaculum or a synovial
sheath can be given one.

The default anatomy has one: the **bicipital groove** with the transverse
humeral ligament over it, which holds the long head of the biceps (BICL)
on the anterior humerus between the greater and lesser tubercles.  It is
found on the humerus mesh (:func:`bicipital_groove`): at levels 15-55 mm
below the head centre, the cross-section's radius is smallest, within the
anterior sector, at the groove floor between the two tubercles; the floor
points are fitted by a line, and the tunnel's centre line runs
``GROOVE_TENDON_RADIUS_M`` above the floor (the tendon lies in the groove).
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


@dataclass(frozen=True, kw_only=True, eq=False, repr=False)
class Sheath:
    """A tunnel fixed to a bone that holds the named segments (body frame, m).

    name : str; body : ``humerus`` (frame H) or ``scapula`` (frame J)
    segments : ids of the segments it holds
    p_top, p_bottom : (3,) ends of its centre line
    radius_m : tunnel radius
    funnel_slope : beyond each end the tunnel opens as a cone, its radius growing by this much per unit
        length along the axis (a cone, not a curved funnel: its linearised constraint is exact along
        the axis, so the solver does not overshoot at the mouths)
    """

    name: str
    body: str
    segments: tuple[str, ...]
    p_top: np.ndarray
    p_bottom: np.ndarray
    radius_m: float
    funnel_slope: float = 0.5

    __repr__ = summary_repr

    @property
    def length_m(self) -> float:
        return float(np.linalg.norm(self.p_bottom - self.p_top))

    def key(self) -> tuple:
        return (self.name, self.body, self.segments, tuple(np.round(self.p_top, 12)),
                tuple(np.round(self.p_bottom, 12)), self.radius_m, self.funnel_slope)

    def evaluate(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """phi (m,) = allowed radius - distance to the centre line (>= 0 inside), and its gradient (m, 3)."""
        p = np.asarray(points, float)
        t = self.p_bottom - self.p_top
        L = float(np.linalg.norm(t))
        t = t / L
        s = (p - self.p_top) @ t
        out = np.maximum(0.0, np.maximum(-s, s - L))  # distance beyond the nearer end
        r = self.radius_m + self.funnel_slope * out
        dr = np.where(out > 0, self.funnel_slope, 0.0) * np.where(s < 0, -1.0, 1.0)
        perp = p - (self.p_top + s[:, None] * t)  # to the (extended) centre line
        dist = np.linalg.norm(perp, axis=1)
        phi = r - dist
        grad = dr[:, None] * t - perp / np.maximum(dist, 1e-12)[:, None]
        return phi, grad


def bicipital_groove(vertices_H: np.ndarray, faces: np.ndarray, segments: tuple[str, ...] = ("BICL",)) -> Sheath:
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
    return Sheath(name="bicipital groove", body="humerus", segments=tuple(segments), p_top=readonly(top + lift),
                  p_bottom=readonly(bottom + lift), radius_m=GROOVE_TUNNEL_RADIUS_M)


__all__ = ["Sheath", "bicipital_groove", "GROOVE_TENDON_RADIUS_M", "GROOVE_TUNNEL_RADIUS_M"]
