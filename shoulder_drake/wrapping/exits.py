"""Exit point and line of action of a wrapped path (the tangent point on the humerus), compiled (numba).

See :func:`exit_lines`; used by :meth:`shoulder_drake.wrapping.wrapper.Wrapper.assemble`.
"""

from __future__ import annotations

import os

from .._cache import numba_cache_dir

os.environ.setdefault("NUMBA_CACHE_DIR", str(numba_cache_dir()))

import numpy as np  # noqa: E402
from numba import njit  # noqa: E402

from ._field_kernel import field_point  # noqa: E402

#: Samples of the chord on which the tangency condition is bracketed.
SAMPLES = 17


@njit(cache=True)
def _tangent(P0, P1, Q, sv, coeffs, origin, spacing, outside, R, skin, X, w):  # pragma: no cover - compiled
    """The point at fraction ``sv`` of the chord P0 -> P1 projected onto the humerus (3 Newton steps on
    its field, into ``X`` (3,)) and g = grad phi . (Q - X) / |Q - X| there."""
    xb = np.empty(3)
    gb = np.empty((1, 3))
    g = np.empty(3)
    for a in range(3):
        X[a] = P0[a] + sv * (P1[a] - P0[a])
    ph = 0.0
    for it in range(4):
        for a in range(3):
            xb[a] = X[0] * R[0, a] + X[1] * R[1, a] + X[2] * R[2, a]
        gb[0, 0] = 0.0
        gb[0, 1] = 0.0
        gb[0, 2] = 0.0
        ph = field_point(coeffs, origin, spacing, outside, xb[0], xb[1], xb[2], gb, 0, w) - skin
        for a in range(3):
            g[a] = R[a, 0] * gb[0, 0] + R[a, 1] * gb[0, 1] + R[a, 2] * gb[0, 2]
        if it == 3:
            break
        f = ph / max(g[0] * g[0] + g[1] * g[1] + g[2] * g[2], 1e-12)
        for a in range(3):
            X[a] -= f * g[a]
    d0, d1, d2 = Q[0] - X[0], Q[1] - X[1], Q[2] - X[2]
    return (g[0] * d0 + g[1] * d1 + g[2] * d2) / max(np.sqrt(d0 * d0 + d1 * d1 + d2 * d2), 1e-12)


@njit(cache=True)
def exit_lines(P, p0, e, q, coeffs, origin, spacing, outside, R, skin):  # pragma: no cover - compiled
    """Exit point r (K, 3) and line of action u (K, 3) of each path.

    Path j's polyline is ``P[p0[j]:]`` (insertion first); ``e[j]`` is the index in it of its last node on
    the humerus (0 = the insertion, no contact) and ``q[j]`` the far end of the free span that follows.
    The humerus is the field (``coeffs``, ``origin``, ``spacing``, ``outside``) seen from J through ``R``
    (points in H are X @ R) less ``skin``.

    With contact, the discrete exit node is off the true tangent point by up to a node spacing, which
    would make u jump by ~h * curvature whenever the contact set gains or loses a node.  So the tangent
    point T is located on the humerus surface between the exit node's neighbours: points on that chord
    are projected onto the surface (Newton steps on the distance field) and T is where the direction to
    the free span's far end Q becomes tangent, grad phi(T) . (Q - T) = 0 (bracketed on SAMPLES samples,
    then refined by 4 regula falsi steps).  u = (Q - T) / |Q - T|.
    """
    K = p0.shape[0]
    r = np.empty((K, 3))
    u = np.empty((K, 3))
    X = np.empty(3)
    w = np.empty((6, 4))
    gs = np.empty(SAMPLES)
    for j in range(K):
        b0 = p0[j]
        if e[j] == 0:
            for a in range(3):
                r[j, a] = P[b0, a]
                u[j, a] = P[b0 + 1, a] - P[b0, a]
        else:
            P0 = P[b0 + e[j] - 1]
            P1 = P[b0 + min(e[j] + 1, q[j])]
            Q = P[b0 + q[j]]
            lo = 0
            for i in range(SAMPLES):
                gs[i] = _tangent(P0, P1, Q, i / (SAMPLES - 1), coeffs, origin, spacing, outside, R, skin, X, w)
                if gs[i] <= 0.0:
                    lo = i  # the last sample where the direction to Q still points into the surface
            lo = min(lo, SAMPLES - 2)
            sa, sb = lo / (SAMPLES - 1), (lo + 1) / (SAMPLES - 1)
            ga, gb = gs[lo], gs[lo + 1]
            bracketed = ga <= 0 and gb > 0
            if bracketed:
                for _ in range(4):
                    den = gb - ga
                    c = sa - ga * (sb - sa) / (1.0 if den == 0 else den)
                    c = min(max(c, min(sa, sb)), max(sa, sb))
                    gc = _tangent(P0, P1, Q, c, coeffs, origin, spacing, outside, R, skin, X, w)
                    if gc <= 0:
                        sa, ga = c, gc
                    else:
                        sb, gb = c, gc
                _tangent(P0, P1, Q, 0.5 * (sa + sb), coeffs, origin, spacing, outside, R, skin, X, w)
                for a in range(3):
                    r[j, a] = X[a]
            else:
                for a in range(3):
                    r[j, a] = P[b0 + e[j], a]
            for a in range(3):
                u[j, a] = Q[a] - r[j, a]
        n = np.sqrt(u[j, 0] ** 2 + u[j, 1] ** 2 + u[j, 2] ** 2)
        for a in range(3):
            u[j, a] /= n
    return r, u


@njit(cache=True)
def span_ends(touch, start, counts):  # pragma: no cover - compiled
    """Exit and far end of each assembled path (:meth:`.Wrapper.assemble`), as indices into its polyline
    (insertion = 0, node i = i + 1, origin = n + 1).

    ``touch`` (M, nb) bool: node within the contact tolerance of body b (0 humerus, 1 scapula, 2.. sheaths).
    The exit e is the last node on the humerus (0: none), or the last node on a sheath if that comes later
    (``at_sheath``); the far end q is the first node after e touching anything, else the origin.
    """
    K = start.shape[0]
    nb = touch.shape[1]
    e = np.zeros(K, np.int64)
    q = np.zeros(K, np.int64)
    at_sheath = np.zeros(K, np.bool_)
    for j in range(K):
        s = start[j]
        n = counts[j]
        hum = 0
        sh = 0
        for i in range(n):
            if touch[s + i, 0]:
                hum = i + 1
            for b in range(2, nb):
                if touch[s + i, b]:
                    sh = i + 1
        if sh > hum:
            e[j] = sh
            at_sheath[j] = True
        else:
            e[j] = hum
        far = n + 1
        for i in range(e[j], n):  # polyline index i + 1 > e
            hit = False
            for b in range(nb):
                if touch[s + i, b]:
                    hit = True
            if hit:
                far = i + 1
                break
        q[j] = far
    return e, q, at_sheath


__all__: list[str] = []  # private to the wrapper
