"""Convex regions bounded by planes, used to exclude bone processes from wrapping."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._repr import summary_repr


@dataclass(frozen=True, kw_only=True, eq=False, repr=False)
class HalfSpaceRegion:
    """The convex set {p : normals @ p <= offsets} in a body frame (m).

    Attributes
    ----------
    name : str
    normals : (k, 3) float, unit outward normals of the bounding planes
    offsets : (k,) float, m
    """

    name: str
    normals: np.ndarray
    offsets: np.ndarray

    __repr__ = summary_repr

    def signed_distance(self, points: np.ndarray) -> np.ndarray:
        """(n,) max over planes of n.p - d: negative inside, exact inside and
        a lower bound of the distance outside (enough for a CSG difference)."""
        p = np.asarray(points, dtype=float)
        return (p @ self.normals.T - self.offsets).max(axis=1)

    def contains(self, points: np.ndarray) -> np.ndarray:
        return self.signed_distance(points) < 0.0


def regions_signed_distance(regions: tuple[HalfSpaceRegion, ...], points: np.ndarray) -> np.ndarray:
    """Signed distance (n,) to the union of regions (min over regions); +inf if none."""
    p = np.asarray(points, dtype=float)
    if not regions:
        return np.full(len(p), np.inf)
    return np.min([r.signed_distance(p) for r in regions], axis=0)


#: Radius over which the cut edges of excluded regions are rounded, m.  A sharp
#: cut edge caught strings in spurious local minima (two routes for SSP1 at
#: 120 deg elevation); rounding it removes them.
CUT_BLEND_M = 3e-3


def csg_difference(phi_body: np.ndarray, phi_region: np.ndarray, blend: float = CUT_BLEND_M) -> np.ndarray:
    """Signed distance of body minus region, with the cut edge rounded.

    ``max(phi_body, -phi_region)`` blended by the quadratic smooth maximum
    ``max(a, b) + h^2 blend / 4``, ``h = max(blend - |a - b|, 0) / blend``: C1,
    and equal to the sharp difference wherever the two are ``blend`` apart.
    """
    a = np.asarray(phi_body, dtype=float)
    b = -np.asarray(phi_region, dtype=float)
    if blend <= 0:
        return np.maximum(a, b)
    h = np.maximum(blend - np.abs(a - b), 0.0) / blend
    return np.maximum(a, b) + h * h * blend / 4.0


__all__ = ["HalfSpaceRegion", "regions_signed_distance", "csg_difference", "CUT_BLEND_M"]
