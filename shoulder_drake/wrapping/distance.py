"""Signed distance fields of the wrapping bodies on a grid, with C2 interpolation.

Each wrapping body gets a signed distance field phi (m; negative inside) on
a regular grid in its body frame (humerus: H, scapula: J), sampled from the
refined mesh: exact point-to-mesh distance, sign from the generalised
winding number.  Cells far from the surface (|phi| > 7 mm on a 4 mm pre-pass)
take trilinearly upsampled coarse values; only the band near the surface
is computed at full resolution, which cuts the build to ~2 s per bone.

The scapula's wrapping body excludes the acromion and coracoid (SPEC §2):
``phi = max(phi_scapula, -phi_region)`` with ``phi_region`` the signed
distance to the union of the excluded half-space regions, a continuous CSG
difference whose cut edges are rounded over ``CUT_BLEND_M``.

Interpolation is a cubic B-spline on prefiltered coefficients (an
interpolating spline, C2, so the solver sees continuous normals); the
prototype found trilinear interpolation gave 2-5x larger moment-arm errors.
Fields are cached on disk (``platformdirs`` user cache), keyed by the
content hash of the inputs, and built once with a progress message.
"""

from __future__ import annotations

import hashlib
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy import ndimage

from ..anatomy.bones import BoneMesh
from ..errors import ModelError
from ..anatomy.regions import CUT_BLEND_M, HalfSpaceRegion, csg_difference, regions_signed_distance

#: Bumped whenever the field construction changes, so old caches are ignored.
FIELD_VERSION = 4
DEFAULT_SPACING_M = 1.0e-3
_MARGIN_M = 0.012
_COARSE_M = 0.004
_BAND_M = 0.007

# B-spline weight polynomials (value and derivative) for t in [0, 1).


_BSPLINE = np.array([[1.0, 4.0, 1.0, 0.0], [-3.0, 0.0, 3.0, 0.0], [3.0, -6.0, 3.0, 0.0], [-1.0, 3.0, -3.0, 1.0]]) / 6.0


def _bspline_weights(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cubic B-spline weights (m, 4) and their derivatives for fractions t (m,)."""
    t2 = t * t
    one = np.ones_like(t)
    w = np.column_stack([one, t, t2, t2 * t]) @ _BSPLINE
    dw = np.column_stack([np.zeros_like(t), one, 2.0 * t, 3.0 * t2]) @ _BSPLINE
    return w, dw


@dataclass(frozen=True, eq=False)
class DistanceField:
    """A signed distance field on a grid with cubic B-spline interpolation.

    Attributes
    ----------
    name : str
        Body name (``humerus`` or ``scapula``).
    origin : (3,) float, m
        Position of grid node (0, 0, 0) in the body frame.
    spacing : float, m
    values : (nx, ny, nz) float32, m
        Sampled signed distance (negative inside).
    coeffs : (nx, ny, nz) float64
        Prefiltered spline coefficients.
    key : str
        Content hash the field was built from.
    """

    name: str
    origin: np.ndarray
    spacing: float
    values: np.ndarray
    coeffs: np.ndarray
    key: str

    @property
    def shape(self) -> tuple[int, int, int]:
        return self.values.shape  # type: ignore[return-value]

    @property
    def upper(self) -> np.ndarray:
        """(3,) far corner of the grid, m."""
        return self.origin + (np.array(self.shape) - 1) * self.spacing

    def evaluate(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Signed distance and gradient at points (m, 3) in the body frame.

        Points outside the interpolation box (which keeps a 12 mm margin
        around the bone) get a lower bound of their distance, the margin
        less two cells plus the distance to the box, and a zero gradient; a
        lower bound keeps the solver's 1-Lipschitz shortcuts valid.

        Returns
        -------
        phi : (m,) float, m
        grad : (m, 3) float (unit-ish normal, pointing outward)
        """
        p = np.asarray(points, dtype=float)
        outside = np.maximum(np.maximum(self.origin - p, p - self.upper), 0.0)
        phi = (_MARGIN_M - 3.0 * self.spacing) + np.sqrt((outside * outside).sum(1))
        grad = np.zeros((len(p), 3))
        u = (p - self.origin) / self.spacing
        base = np.floor(u).astype(np.int64)
        n = np.array(self.shape)
        ok = np.all((base >= 1) & (base <= n - 3), axis=1)
        if not ok.any():
            return phi, grad
        b = base[ok]
        t = u[ok] - b
        wx, dx = _bspline_weights(t[:, 0])
        wy, dy = _bspline_weights(t[:, 1])
        wz, dz = _bspline_weights(t[:, 2])
        sy, sz = n[1] * n[2], n[2]
        flat = (b[:, 0] - 1) * sy + (b[:, 1] - 1) * sz + (b[:, 2] - 1)
        m = len(b)
        C = self.coeffs.reshape(-1)[flat[:, None] + _OFFSETS(sy, sz)].reshape(m, 16, 4)
        # Separable contraction as three batched matmuls: z, then y, then x,
        # each against (weight, derivative) pairs.
        T = (C @ np.stack([wz, dz], -1)).reshape(m, 4, 4, 2)  # [i, j, cz]
        U = (T.transpose(0, 1, 3, 2).reshape(m, 8, 4) @ np.stack([wy, dy], -1)).reshape(m, 4, 2, 2)  # [i, cz, cy]
        V = U.reshape(m, 4, 4).transpose(0, 2, 1) @ np.stack([wx, dx], -1)  # [(cz, cy), cx]
        phi[ok] = V[:, 0, 0]
        g = np.column_stack([V[:, 0, 1], V[:, 1, 0], V[:, 2, 0]])
        grad[ok] = g / self.spacing
        return phi, grad


_OFFSET_CACHE: dict[tuple[int, int], np.ndarray] = {}


def _OFFSETS(sy: int, sz: int) -> np.ndarray:
    key = (sy, sz)
    if key not in _OFFSET_CACHE:
        i, j, k = np.meshgrid(np.arange(4), np.arange(4), np.arange(4), indexing="ij")
        _OFFSET_CACHE[key] = (i * sy + j * sz + k).reshape(-1)
    return _OFFSET_CACHE[key]


def cache_dir() -> Path:
    """Folder for prepared fields: ``$SHOULDER_DRAKE_CACHE`` or the user cache folder."""
    env = os.environ.get("SHOULDER_DRAKE_CACHE")
    if env:
        return Path(env)
    import platformdirs

    return Path(platformdirs.user_cache_dir("shoulder_drake"))


def field_key(bone: BoneMesh, regions: tuple[HalfSpaceRegion, ...], spacing: float) -> str:
    h = hashlib.sha256()
    h.update(f"v{FIELD_VERSION}:{bone.name}:{spacing:.6e}:{CUT_BLEND_M:.6e}".encode())
    h.update(np.ascontiguousarray(bone.refined_vertices).tobytes())
    h.update(np.ascontiguousarray(bone.refined_faces).tobytes())
    for r in regions:
        h.update(r.name.encode())
        h.update(np.ascontiguousarray(r.normals).tobytes())
        h.update(np.ascontiguousarray(r.offsets).tobytes())
    return h.hexdigest()[:24]


def _progress(msg: str) -> None:
    if os.environ.get("SHOULDER_DRAKE_QUIET"):
        return
    print(msg, file=sys.stderr, flush=True)


#: Largest fraction of samples (farther than 2 mm from the surface) whose
#: winding number is ambiguous (0.25-0.75) before a mesh is refused.
MAX_AMBIGUOUS_FRACTION = 0.01


def _sample(bone: BoneMesh, regions: tuple[HalfSpaceRegion, ...], pts: np.ndarray,
            check: bool = False) -> np.ndarray:
    out = np.empty(len(pts))
    chunk = 200_000
    ambiguous = 0
    far = 0
    for s in range(0, len(pts), chunk):
        q = pts[s:s + chunk]
        _, d, _ = bone.closest(q)
        w = bone.winding_number(q)
        phi = np.where(w > 0.5, -d, d)
        if check:
            away = d > 2e-3
            far += int(away.sum())
            ambiguous += int((away & (w > 0.25) & (w < 0.75)).sum())
        if regions:
            phi = csg_difference(phi, regions_signed_distance(regions, q))
        out[s:s + chunk] = phi
    if check and far and ambiguous / far > MAX_AMBIGUOUS_FRACTION:
        raise ModelError(
            f"the {bone.name} mesh ({bone.source}) has holes large enough to make inside/outside "
            f"unreliable: {100 * ambiguous / far:.1f} % of points 2 mm or more from its surface have an "
            "ambiguous winding number (allowed 1 %). Close the holes or use a more complete mesh.")
    return out


def build_field(bone: BoneMesh, regions: tuple[HalfSpaceRegion, ...] = (),
                spacing: float = DEFAULT_SPACING_M, use_cache: bool = True) -> DistanceField:
    """Build (or load from the cache) the distance field of one wrapping body."""
    key = field_key(bone, regions, spacing)
    path = cache_dir() / f"field_{bone.name}_{key}.npz"
    if use_cache and path.is_file():
        try:
            with np.load(path) as z:
                values, coeffs, origin = z["values"], z["coeffs"], z["origin"]
            return DistanceField(bone.name, origin, spacing, values, coeffs, key)
        except (OSError, KeyError, ValueError):
            pass  # a damaged cache file is rebuilt below
    t0 = time.perf_counter()
    where = f"once; cached in {path.parent}" if use_cache else "not cached"
    _progress(f"shoulder_drake: preparing the {bone.name} distance field ({where}) ...")
    lo = bone.refined_vertices.min(0) - _MARGIN_M
    hi = bone.refined_vertices.max(0) + _MARGIN_M
    shape = np.ceil((hi - lo) / spacing).astype(int) + 1
    # Coarse pre-pass over the whole box.
    c_shape = np.ceil((hi - lo) / _COARSE_M).astype(int) + 1
    c_axes = [lo[k] + _COARSE_M * np.arange(c_shape[k]) for k in range(3)]
    c_pts = np.stack(np.meshgrid(*c_axes, indexing="ij"), -1).reshape(-1, 3)
    coarse = _sample(bone, regions, c_pts, check=True).reshape(c_shape)
    _progress(f"  {bone.name}: coarse pass {c_pts.shape[0]} points, {time.perf_counter() - t0:.1f} s")
    idx = np.stack(np.meshgrid(*[np.arange(shape[k]) * spacing / _COARSE_M for k in range(3)], indexing="ij"))
    values = ndimage.map_coordinates(coarse, idx.reshape(3, -1), order=1, mode="nearest")
    band = np.abs(values) < _BAND_M
    f_pts = lo + spacing * np.stack(np.unravel_index(np.flatnonzero(band), shape), -1)
    values[band] = _sample(bone, regions, f_pts)
    values = values.reshape(shape).astype(np.float32)
    coeffs = ndimage.spline_filter(values.astype(np.float64), order=3, mode="nearest")
    _progress(f"  {bone.name}: fine band {len(f_pts)} points, done in {time.perf_counter() - t0:.1f} s")
    if use_cache:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".tmp{os.getpid()}.npz")
        np.savez(tmp, values=values, coeffs=coeffs, origin=lo)
        os.replace(tmp, path)
    return DistanceField(bone.name, lo, spacing, values, coeffs, key)


__all__ = ["DistanceField", "build_field", "cache_dir", "field_key", "DEFAULT_SPACING_M"]
