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


@njit(cache=True)
def _weights(t, w, dw):  # pragma: no cover - compiled
    """Cubic B-spline weights w (4,) and derivatives dw (4,) at the fraction t in [0, 1)."""
    t2 = t * t
    t3 = t2 * t
    w[0] = (1.0 - 3.0 * t + 3.0 * t2 - t3) / 6.0
    w[1] = (4.0 - 6.0 * t2 + 3.0 * t3) / 6.0
    w[2] = (1.0 + 3.0 * t + 3.0 * t2 - 3.0 * t3) / 6.0
    w[3] = t3 / 6.0
    dw[0] = (-3.0 + 6.0 * t - 3.0 * t2) / 6.0
    dw[1] = (-12.0 * t + 9.0 * t2) / 6.0
    dw[2] = (3.0 + 6.0 * t - 9.0 * t2) / 6.0
    dw[3] = 3.0 * t2 / 6.0


@njit(cache=True)
def evaluate_field(coeffs, origin, spacing, outside_phi, points):  # pragma: no cover - compiled
    """phi (m,) and gradient (m, 3) of the field with spline coefficients ``coeffs`` (nx, ny, nz).

    Points whose 4 x 4 x 4 stencil leaves the grid get ``outside_phi`` plus
    their distance to the grid box and a zero gradient (the lower bound of
    :meth:`.distance.DistanceField.evaluate`); a point with a NaN coordinate
    gets NaN, one with an infinite coordinate +inf, both a zero gradient.
    """
    nx, ny, nz = coeffs.shape
    m = points.shape[0]
    phi = np.empty(m)
    grad = np.zeros((m, 3))
    wx = np.empty(4)
    dx = np.empty(4)
    wy = np.empty(4)
    dy = np.empty(4)
    wz = np.empty(4)
    dz = np.empty(4)
    n = (nx, ny, nz)
    for p in range(m):
        x0, x1, x2 = points[p, 0], points[p, 1], points[p, 2]
        if not (np.isfinite(x0) and np.isfinite(x1) and np.isfinite(x2)):
            # As the numpy reference: NaN for NaN, infinitely far for an infinite coordinate.
            phi[p] = np.nan if (np.isnan(x0) or np.isnan(x1) or np.isnan(x2)) else np.inf
            continue
        d2 = 0.0
        for a in range(3):
            lo = origin[a]
            hi = origin[a] + (n[a] - 1) * spacing
            x = points[p, a]
            e = lo - x if lo - x > x - hi else x - hi
            if e > 0.0:
                d2 += e * e
        phi[p] = outside_phi + np.sqrt(d2)
        ux = (points[p, 0] - origin[0]) / spacing
        uy = (points[p, 1] - origin[1]) / spacing
        uz = (points[p, 2] - origin[2]) / spacing
        bx = int(np.floor(ux))
        by = int(np.floor(uy))
        bz = int(np.floor(uz))
        if bx < 1 or by < 1 or bz < 1 or bx > nx - 3 or by > ny - 3 or bz > nz - 3:
            continue
        _weights(ux - bx, wx, dx)
        _weights(uy - by, wy, dy)
        _weights(uz - bz, wz, dz)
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
                    cw += c * wz[k]
                    cd += c * dz[k]
                a00 += cw * wy[j]
                a01 += cw * dy[j]
                a10 += cd * wy[j]
            v += a00 * wx[i]
            gx += a00 * dx[i]
            gy += a01 * wx[i]
            gz += a10 * wx[i]
        phi[p] = v
        grad[p, 0] = gx / spacing
        grad[p, 1] = gy / spacing
        grad[p, 2] = gz / spacing
    return phi, grad
