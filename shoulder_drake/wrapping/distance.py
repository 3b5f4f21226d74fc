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

Fields are built once and kept in the package cache (:mod:`shoulder_drake._cache`)
as ``fields/<body>_<key>.npz``, the key a content hash of everything the
field depends on (:func:`field_key`).  An entry holds what evaluation needs,
the spline coefficients and the grid origin, not the samples (a third of
the bytes a new process reads before its first pose).  A damaged entry
(truncated, garbage, wrong shape, non-finite values) is logged as a warning
and rebuilt.  Build progress goes to the package logger (INFO).
"""

from __future__ import annotations

import time
from typing import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from .. import _cache
from .._log import get_logger
from .._repr import summary_repr
from ..anatomy.bones import BoneMesh
from ..anatomy.regions import CUT_BLEND_M, HalfSpaceRegion, csg_difference, regions_signed_distance
from ..errors import ModelError

log = get_logger(__name__)

#: Bumped whenever the field construction or its cache entry changes, so old caches are ignored.
FIELD_VERSION = 5  # 5: entries keep the coefficients and origin only (the samples were never read back)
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


@dataclass(frozen=True, kw_only=True, eq=False, repr=False)
class DistanceField:
    """A signed distance field on a grid with cubic B-spline interpolation.

    Attributes
    ----------
    name : str
        Body name (``humerus`` or ``scapula``).
    origin : (3,) float, m
        Position of grid node (0, 0, 0) in the body frame.
    spacing : float, m
    values : (nx, ny, nz) float32, m, or None
        Sampled signed distance (negative inside), for a field built with
        ``use_cache=False``; None for a cached one (built into the cache or
        read from it), which keeps only what evaluation needs.
    coeffs : (nx, ny, nz) float64
        Prefiltered spline coefficients.
    key : str
        Content hash the field was built from (:func:`field_key`).
    """

    name: str
    origin: np.ndarray
    spacing: float
    values: np.ndarray | None
    coeffs: np.ndarray
    key: str

    __repr__ = summary_repr

    @property
    def shape(self) -> tuple[int, int, int]:
        return self.coeffs.shape  # type: ignore[return-value]

    @property
    def upper(self) -> np.ndarray:
        """(3,) far corner of the grid, m."""
        return self.origin + (np.array(self.shape) - 1) * self.spacing

    @property
    def outside_phi(self) -> float:
        """Distance lower bound at the edge of the interpolation box, m (see :meth:`evaluate`)."""
        return _MARGIN_M - 3.0 * self.spacing

    def evaluate(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Signed distance and gradient at points (m, 3) in the body frame.

        Points outside the interpolation box (which keeps a 12 mm margin
        around the bone) get a lower bound of their distance, the margin
        less two cells plus the distance to the box, and a zero gradient; a
        lower bound keeps the solver's 1-Lipschitz shortcuts valid.
        Compiled (:mod:`._field_kernel`); :meth:`evaluate_numpy` is the
        readable reference.

        Returns
        -------
        phi : (m,) float, m
        grad : (m, 3) float (unit-ish normal, pointing outward)
        """
        from .. import _aot
        from . import _warm

        evaluate_field = _aot.kernel(".wrapping._field_kernel:evaluate_field")

        _warm.wait()
        p = np.ascontiguousarray(points, dtype=float).reshape(-1, 3)
        return evaluate_field(self.coeffs, self.origin, float(self.spacing), self.outside_phi, p)

    def evaluate_numpy(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`evaluate` in numpy (the reference the compiled kernel is tested against)."""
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


def field_key(bone: BoneMesh, regions: tuple[HalfSpaceRegion, ...], spacing: float, solids: tuple = ()) -> str:
    """Content key of a field: construction version, mesh bytes, excluded regions, spacing, blend and
    the solids united with the bone."""
    parts: list[object] = ["distance_field", FIELD_VERSION, bone.name, float(spacing), CUT_BLEND_M,
                           bone.refined_vertices, bone.refined_faces, len(regions)]
    for r in regions:
        parts += [r.name, np.asarray(r.normals), np.asarray(r.offsets)]
    if solids:  # (no entry without solids: bare-mesh keys stay as they were)
        parts += ["solids"] + [sol.key() for sol in solids]
    return _cache.content_key(*parts)


def _grid(bone: BoneMesh, spacing: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(lo, hi, shape): corners of the interpolation box (margin around the mesh) and node counts."""
    lo = bone.refined_vertices.min(0) - _MARGIN_M
    hi = bone.refined_vertices.max(0) + _MARGIN_M
    return lo, hi, np.ceil((hi - lo) / spacing).astype(int) + 1


def _entry_check(origin: np.ndarray, shape: tuple[int, ...]):
    """The ``check`` of a cached field: the grid it must have and finite numbers throughout."""

    def check(z: dict[str, np.ndarray]) -> None:
        for name, want in (("coeffs", shape), ("origin", (3,))):
            if name not in z:
                raise ValueError(f"missing array {name!r}")
            if z[name].shape != want:
                raise ValueError(f"{name} has shape {z[name].shape}, expected {want}")
            if not np.all(np.isfinite(z[name])):
                raise ValueError(f"{name} holds non-finite values")
        if not np.array_equal(z["origin"], origin):
            raise ValueError(f"origin {z['origin'].tolist()} differs from the mesh's grid {origin.tolist()}")

    return check


#: Largest fraction of samples (farther than 2 mm from the surface) whose
#: winding number is ambiguous (0.25-0.75) before a mesh is refused.
MAX_AMBIGUOUS_FRACTION = 0.01


def _sample(bone: BoneMesh, regions: tuple[HalfSpaceRegion, ...], pts: np.ndarray,
            check: bool = False, solids: tuple = ()) -> np.ndarray:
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
        for sol in solids:  # union with the articular solids (exact signed distances)
            phi = _union(phi, sol, q)
        out[s:s + chunk] = phi
    if check and far and ambiguous / far > MAX_AMBIGUOUS_FRACTION:
        raise ModelError(
            f"the {bone.name} mesh ({bone.source}) has holes large enough to make inside/outside "
            f"unreliable: {100 * ambiguous / far:.1f} % of points 2 mm or more from its surface have an "
            "ambiguous winding number (allowed 1 %). Close the holes or use a more complete mesh.")
    return out


#: Margin of :func:`_union`'s skip test, m.
_UNION_MARGIN_M = 1e-9


def _union(phi: np.ndarray, solid, q: np.ndarray) -> np.ndarray:
    """``min(phi, solid.signed_distance(q))``, the solid evaluated only where it can be the nearer.

    A solid with a ``bounding_ball()`` (centre c, radius r) is at least
    ``|q - c| - r`` away: where that bound is positive and at least ``phi``
    plus :data:`_UNION_MARGIN_M`, the minimum is ``phi`` whatever the solid's
    distance, so the same numbers come out (the socket's exact distance was a
    fifth of the scapula field's build).
    """
    ball = getattr(solid, "bounding_ball", None)
    if ball is None:
        return np.minimum(phi, solid.signed_distance(q))
    c, r = ball()
    bound = np.linalg.norm(q - c, axis=1) - r
    # Skipped only with 1 nm to spare (the bound is tight along a ray through the farthest vertex, and its
    # rounding must not decide the minimum), and only outside the ball (where the solid cannot be "inside").
    near = (bound <= 0) | (bound - _UNION_MARGIN_M < phi)
    out = np.array(phi, dtype=float)
    if near.any():
        out[near] = np.minimum(out[near], solid.signed_distance(q[near]))
    return out


#: Grid planes (along x) interpolated at a time by :func:`_upsample`.
_UPSAMPLE_PLANES = 16


def _upsample(coarse: np.ndarray, axes: list[np.ndarray]) -> np.ndarray:
    """Trilinear values of ``coarse`` (a, b, c) at every node of the grid ``axes`` (3 arrays of coarse
    index coordinates), flat in C order: ``map_coordinates(order=1, mode="nearest")`` of the whole
    grid, a block of x planes at a time.  The same numbers (each node is interpolated alone); the whole
    grid's (3, n) coordinate array, 80 MB for the scapula, cost three times the interpolation itself."""
    yz = np.stack(np.meshgrid(axes[1], axes[2], indexing="ij")).reshape(2, -1)
    n = yz.shape[1]
    out = np.empty(len(axes[0]) * n)
    for i0 in range(0, len(axes[0]), _UPSAMPLE_PLANES):
        xs = axes[0][i0:i0 + _UPSAMPLE_PLANES]
        block = np.empty((3, len(xs) * n))
        block[0] = np.repeat(xs, n)
        block[1:] = np.tile(yz, len(xs))
        out[i0 * n:(i0 + len(xs)) * n] = ndimage.map_coordinates(coarse, block, order=1, mode="nearest")
    return out


def build_field(bone: BoneMesh, regions: tuple[HalfSpaceRegion, ...] = (),
                spacing: float = DEFAULT_SPACING_M, use_cache: bool = True, solids: tuple = ()) -> DistanceField:
    """Build (or load from the cache) the distance field of one wrapping body.

    Parameters
    ----------
    bone : BoneMesh
        The body's mesh, in its body frame.
    regions : tuple of HalfSpaceRegion
        Parts cut out of the body (the scapula's acromion and coracoid).
    spacing : float, m
        Grid spacing.
    use_cache : bool
        Load from / save to the package cache (``fields/<body>_<key>.npz``).
    solids : tuple
        Solids united with the body (objects with ``signed_distance(points)`` and
        ``key()``, in the body frame): the articular surfaces (:mod:`.obstacles`).
        They must lie within the mesh's bounding box plus the 12 mm margin.

    Returns
    -------
    DistanceField

    Raises
    ------
    ModelError
        If the mesh has holes too large for a reliable inside/outside test.
    """
    if use_cache:
        field = _load_field(bone, regions, spacing, solids)
        if field is not None:
            return field
    return _make_field(bone, regions, spacing, use_cache, solids)


def build_fields(bodies: Sequence[tuple[BoneMesh, tuple[HalfSpaceRegion, ...], tuple]],
                 spacing: float = DEFAULT_SPACING_M, use_cache: bool = True) -> tuple[DistanceField, ...]:
    """:func:`build_field` of several bodies, ``(bone, regions, solids)`` each; the cached ones read at once.

    The cache entries are read in parallel threads (the file reads, checksums and checks release the GIL:
    two cached fields, 43 MB, load in about half the time); the missing ones are then built one by one.
    """
    bodies = list(bodies)
    loaded: list[DistanceField | None] = [None] * len(bodies)
    if use_cache:
        if len(bodies) > 1:
            from concurrent.futures import ThreadPoolExecutor

            with ThreadPoolExecutor(len(bodies)) as pool:
                loaded = list(pool.map(lambda b: _load_field(b[0], b[1], spacing, b[2]), bodies))
        else:
            loaded = [_load_field(b[0], b[1], spacing, b[2]) for b in bodies]
    return tuple(f if f is not None else _make_field(bone, regions, spacing, use_cache, solids)
                 for f, (bone, regions, solids) in zip(loaded, bodies))


def _load_field(bone: BoneMesh, regions: tuple[HalfSpaceRegion, ...], spacing: float,
                solids: tuple) -> DistanceField | None:
    """The cached field, or None (none there, or damaged: warned by the cache)."""
    key = field_key(bone, regions, spacing, solids)
    lo, _, shape = _grid(bone, spacing)
    z = _cache.load_arrays(f"fields/{bone.name}_{key}.npz", check=_entry_check(lo, tuple(int(n) for n in shape)))
    if z is None:
        return None
    return DistanceField(name=bone.name, origin=z["origin"], spacing=spacing, values=None,
                         coeffs=z["coeffs"], key=key)


def _make_field(bone: BoneMesh, regions: tuple[HalfSpaceRegion, ...], spacing: float, use_cache: bool,
                solids: tuple) -> DistanceField:
    """Sample and prefilter the field (and store it when ``use_cache``)."""
    key = field_key(bone, regions, spacing, solids)
    rel = f"fields/{bone.name}_{key}.npz"
    lo, hi, shape = _grid(bone, spacing)
    t0 = time.perf_counter()
    where = f"once; cached in {_cache.write_root() / 'fields'}" if use_cache else "not cached"
    log.info("preparing the %s distance field (%s) ...", bone.name, where)
    # Coarse pre-pass over the whole box.
    c_shape = np.ceil((hi - lo) / _COARSE_M).astype(int) + 1
    c_axes = [lo[k] + _COARSE_M * np.arange(c_shape[k]) for k in range(3)]
    c_pts = np.stack(np.meshgrid(*c_axes, indexing="ij"), -1).reshape(-1, 3)
    coarse = _sample(bone, regions, c_pts, check=True, solids=solids).reshape(c_shape)
    log.info("  %s: coarse pass %d points, %.1f s", bone.name, c_pts.shape[0], time.perf_counter() - t0)
    values = _upsample(coarse, [np.arange(shape[k]) * spacing / _COARSE_M for k in range(3)])
    band = np.abs(values) < _BAND_M
    f_pts = lo + spacing * np.stack(np.unravel_index(np.flatnonzero(band), shape), -1)
    values[band] = _sample(bone, regions, f_pts, solids=solids)
    values = values.reshape(shape).astype(np.float32)
    coeffs = ndimage.spline_filter(values.astype(np.float64), order=3, mode="nearest")
    log.info("  %s: fine band %d points, done in %.1f s", bone.name, len(f_pts), time.perf_counter() - t0)
    if use_cache:
        _cache.save_arrays(rel, {"coeffs": coeffs, "origin": lo})
    # A field that goes to the cache keeps no samples, like the same field read back from it.
    return DistanceField(name=bone.name, origin=lo, spacing=spacing, values=None if use_cache else values,
                         coeffs=coeffs, key=key)


__all__ = ["DistanceField", "build_field", "build_fields", "field_key", "DEFAULT_SPACING_M", "FIELD_VERSION"]
