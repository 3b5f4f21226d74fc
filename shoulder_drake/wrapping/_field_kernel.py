"""Compiled evaluation of a distance field's cubic B-spline (numba): value and gradient at points.

The same arithmetic as :meth:`.distance.DistanceField.evaluate_numpy` (the
readable reference and the test oracle), written as one loop per point.
The solver evaluates a few hundred points at a time, thousands of times
per sweep; in numpy those calls spent their time on per-call overhead
(weights, gathers and three batched products of 4-vectors for every
batch), which was half of a 100-pose sweep's profile (issue 14).  The
compiled code is cached in the shoulder_drake user cache folder.
"""

from __future__ import annotations

import os

from .._cache import numba_cache_dir

os.environ.setdefault("NUMBA_CACHE_DIR", str(numba_cache_dir()))

import numpy as np  # noqa: E402
from numba import njit  # noqa: E402


@njit(cache=True, inline="always")
def _weights(t, w, r):  # pragma: no cover - compiled
    """Cubic B-spline weights into w[r] (4,) and their derivatives into w[r + 1] at the fraction t in [0, 1).

    Rows of one work array, indexed in place: a view per call would cost two atomic reference counts."""
    t2 = t * t
    t3 = t2 * t
    w[r, 0] = (1.0 - 3.0 * t + 3.0 * t2 - t3) / 6.0
    w[r, 1] = (4.0 - 6.0 * t2 + 3.0 * t3) / 6.0
    w[r, 2] = (1.0 + 3.0 * t + 3.0 * t2 - 3.0 * t3) / 6.0
    w[r, 3] = t3 / 6.0
    w[r + 1, 0] = (-3.0 + 6.0 * t - 3.0 * t2) / 6.0
    w[r + 1, 1] = (-12.0 * t + 9.0 * t2) / 6.0
    w[r + 1, 2] = (3.0 + 6.0 * t - 9.0 * t2) / 6.0
    w[r + 1, 3] = 3.0 * t2 / 6.0


@njit(cache=True)
def evaluate_field(coeffs, origin, spacing, outside_phi, points):  # pragma: no cover - compiled
    """phi (m,) and gradient (m, 3) of the field with spline coefficients ``coeffs`` (nx, ny, nz).

    Points whose 4 x 4 x 4 stencil leaves the grid get ``outside_phi`` plus
    their distance to the grid box and a zero gradient (the lower bound of
    :meth:`.distance.DistanceField.evaluate`); a point with a NaN coordinate
    gets NaN, one with an infinite coordinate +inf, both a zero gradient.
    """
    m = points.shape[0]
    phi = np.empty(m)
    grad = np.zeros((m, 3))
    w = np.empty((6, 4))
    for p in range(m):
        phi[p] = field_point(coeffs, origin, spacing, outside_phi, points[p, 0], points[p, 1], points[p, 2],
                             grad, p, w)
    return phi, grad


# Inlined into its callers (numba IR): a call would take and drop a reference on each array argument,
# atomically, for every point (8 % of a sweep's time in NRT_incref/decref).
@njit(cache=True, inline="always")
def field_point(coeffs, origin, spacing, outside_phi, x0, x1, x2, g, gi, w):  # pragma: no cover - compiled
    """phi at the point (x0, x1, x2) and its gradient written into row ``gi`` of ``g`` (left as is where it
    is zero: the caller passes zeros); ``w`` (6, 4) is work space.  See :func:`evaluate_field`."""
    nx, ny, nz = coeffs.shape
    if not (np.isfinite(x0) and np.isfinite(x1) and np.isfinite(x2)):
        # As the numpy reference: NaN for NaN, infinitely far for an infinite coordinate.
        return np.nan if (np.isnan(x0) or np.isnan(x1) or np.isnan(x2)) else np.inf
    x = (x0, x1, x2)
    n = (nx, ny, nz)
    d2 = 0.0
    for a in range(3):
        lo = origin[a]
        hi = origin[a] + (n[a] - 1) * spacing
        e = lo - x[a] if lo - x[a] > x[a] - hi else x[a] - hi
        if e > 0.0:
            d2 += e * e
    ux = (x0 - origin[0]) / spacing
    uy = (x1 - origin[1]) / spacing
    uz = (x2 - origin[2]) / spacing
    bx = int(np.floor(ux))
    by = int(np.floor(uy))
    bz = int(np.floor(uz))
    if bx < 1 or by < 1 or bz < 1 or bx > nx - 3 or by > ny - 3 or bz > nz - 3:
        return outside_phi + np.sqrt(d2)
    _weights(ux - bx, w, 0)  # rows: wx, dx, wy, dy, wz, dz
    _weights(uy - by, w, 2)
    _weights(uz - bz, w, 4)
    # Contract z, then y, then x (value and derivative pairs), as the numpy reference does.
    v = 0.0
    gx = 0.0
    gy = 0.0
    gz = 0.0
    for i in range(4):
        a00 = 0.0  # sum_j wy_j * (C . wz)
        a01 = 0.0  # sum_j dy_j * (C . wz)
        a10 = 0.0  # sum_j wy_j * (C . dz)
        for j in range(4):
            cw = 0.0
            cd = 0.0
            for k in range(4):
                c = coeffs[bx - 1 + i, by - 1 + j, bz - 1 + k]
                cw += c * w[4, k]
                cd += c * w[5, k]
            a00 += cw * w[2, j]
            a01 += cw * w[3, j]
            a10 += cd * w[2, j]
        v += a00 * w[0, i]
        gx += a00 * w[1, i]
        gy += a01 * w[0, i]
        gz += a10 * w[0, i]
    g[gi, 0] = gx / spacing
    g[gi, 1] = gy / spacing
    g[gi, 2] = gz / spacing
    return v
