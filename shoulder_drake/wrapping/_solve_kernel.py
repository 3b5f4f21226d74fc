"""The string solver's whole sequential-QP loop, compiled (numba), for bodies that are distance fields.

:func:`.solver.solve_strings` runs the loop in Python around two compiled
pieces (the inner QP, the field evaluation) and accepts any body evaluator;
per iteration it spends most of its time on numpy calls over a few hundred
rows (issue 14: 1.2 s of a 100-pose sweep's 5.5 s in the loop itself, 1.2 s
more in the evaluators' bookkeeping).  Here the same loop -- the same
steps, trust radii, projections, cycle test and merit, in the same order --
runs compiled, with the bodies given as arrays: B-spline fields turned into
J by a rotation and offset by a skin, per-segment clearance balls cut from
them, and sheaths (polyline tubes with funnels,
:class:`shoulder_drake.anatomy.sheaths.Sheath`) as tunnels.
:func:`.solver.solve_strings` stays the readable reference and the test
oracle; :func:`.compiled.solve_fields` is the entry point.
"""

from __future__ import annotations

import os

from .._cache import numba_cache_dir

os.environ.setdefault("NUMBA_CACHE_DIR", str(numba_cache_dir()))

import numpy as np  # noqa: E402
from numba import njit  # noqa: E402

from ._field_kernel import field_point  # noqa: E402
from ._string_kernel import inner_qp  # noqa: E402

# The reference's constants (numba freezes them at compile time).
from ..anatomy.sheaths import FUNNEL_REACH  # noqa: E402
from .solver import (_CYCLE_FLIPS, _MERIT_RTOL, _MERIT_SLACK, _MERIT_WEIGHT, _REVERSAL_COS,  # noqa: E402
                     _STALL_STEP_TOLS, _STRICT_ITERATIONS)


@njit(cache=True)
def _tube_point(C, radius, slope, flen, x, g):  # pragma: no cover - compiled
    """phi of a sheath (centre line C (n, 3), the union of its pieces' tubes, funnels at both ends) at
    x (3,) in its body frame, gradient into g[0] (g (1, 3)) -- :meth:`.Sheath.evaluate` for one point."""
    n = C.shape[0] - 1
    best = -np.inf
    for k in range(n):
        t0 = C[k + 1, 0] - C[k, 0]
        t1 = C[k + 1, 1] - C[k, 1]
        t2 = C[k + 1, 2] - C[k, 2]
        L = np.sqrt(t0 * t0 + t1 * t1 + t2 * t2)
        t0 /= L
        t1 /= L
        t2 /= L
        s = (x[0] - C[k, 0]) * t0 + (x[1] - C[k, 1]) * t1 + (x[2] - C[k, 2]) * t2
        lo = -np.inf if k == 0 else 0.0
        hi = np.inf if k == n - 1 else L
        sc = min(max(s, lo), hi)
        out = max(0.0, max(-sc, sc - L))
        p0 = x[0] - (C[k, 0] + sc * t0)
        p1 = x[1] - (C[k, 1] + sc * t1)
        p2 = x[2] - (C[k, 2] + sc * t2)
        dist = np.sqrt(p0 * p0 + p1 * p1 + p2 * p2)
        if out >= flen or (out > 0.0 and dist >= FUNNEL_REACH * flen):
            ph = 1.0  # beyond the funnel a piece holds nothing
            if ph > best:
                best = ph
                g[0, 0] = 0.0
                g[0, 1] = 0.0
                g[0, 2] = 0.0
            continue
        u = out / flen
        q = max(1.0 - u, 1e-12)
        r = radius + slope * out * u / q
        dr = (slope * u * (2.0 - u) / (q * q) if out > 0 else 0.0) * (-1.0 if sc < 0 else 1.0)
        ph = r - dist
        if ph > best:
            best = ph
            dd = max(dist, 1e-12)
            g[0, 0] = dr * t0 - p0 / dd
            g[0, 1] = dr * t1 - p1 / dd
            g[0, 2] = dr * t2 - p2 / dd
    return best


@njit(cache=True)
def _evaluate(X, rows, moved, seg, phi, grad, coeffs, f_origin, f_spacing, f_outside, f_R, f_skin,
              far_margin, h_body, h_centres, h_radius, t_pts, t_off, t_R, t_radius, t_slope, t_flen, t_members,
              w):  # pragma: no cover - compiled
    """:func:`.solver.solve_strings`'s ``evaluate``: refresh phi/grad at nodes ``rows``; given their step
    lengths ``moved`` (an empty array: exact everywhere), bodies keep the 1-Lipschitz lower bound phi - moved
    where it stays beyond ``far_margin``.  (An array, not a flag: a literal flag would compile twice.)"""
    nf = f_R.shape[0]
    nt = t_R.shape[0]
    use_moved = moved.shape[0] > 0
    xb = np.empty(3)
    gb = np.empty((1, 3))
    # Body by body over the rows (each node's values do not depend on the order), so the arrays of one body
    # are taken once per call: a view per node would cost atomic reference counts in the innermost loop.
    for t in range(nt):
        b = nf + t
        C = t_pts[t_off[t]:t_off[t + 1]]
        R = t_R[t]
        for j in range(rows.shape[0]):
            i = rows[j]
            if not t_members[t, seg[i]]:
                phi[i, b] = 1.0
                grad[i, b, 0] = 0.0
                grad[i, b, 1] = 0.0
                grad[i, b, 2] = 0.0
                continue
            for a in range(3):
                xb[a] = X[i, 0] * R[0, a] + X[i, 1] * R[1, a] + X[i, 2] * R[2, a]
            phi[i, b] = _tube_point(C, t_radius[t], t_slope[t], t_flen[t], xb, gb)
            for a in range(3):
                grad[i, b, a] = R[a, 0] * gb[0, 0] + R[a, 1] * gb[0, 1] + R[a, 2] * gb[0, 2]
    for b in range(nf):
        c = coeffs[b]
        o = f_origin[b]
        R = f_R[b]
        sp, out, skin = f_spacing[b], f_outside[b], f_skin[b]
        for j in range(rows.shape[0]):
            i = rows[j]
            if use_moved:
                bound = phi[i, b] - moved[j]
                if bound > far_margin:
                    phi[i, b] = bound
                    continue
            for a in range(3):
                xb[a] = X[i, 0] * R[0, a] + X[i, 1] * R[1, a] + X[i, 2] * R[2, a]
            gb[0, 0] = 0.0
            gb[0, 1] = 0.0
            gb[0, 2] = 0.0
            phi[i, b] = field_point(c, o, sp, out, xb[0], xb[1], xb[2], gb, 0, w) - skin
            for a in range(3):
                grad[i, b, a] = R[a, 0] * gb[0, 0] + R[a, 1] * gb[0, 1] + R[a, 2] * gb[0, 2]
    for h in range(h_body.shape[0]):
        b = h_body[h]
        for j in range(rows.shape[0]):
            i = rows[j]
            k = seg[i]
            if np.isnan(h_centres[h, k, 0]):
                continue
            d0 = X[i, 0] - h_centres[h, k, 0]
            d1 = X[i, 1] - h_centres[h, k, 1]
            d2 = X[i, 2] - h_centres[h, k, 2]
            dist = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
            cut = h_radius[h] - dist
            if cut > phi[i, b]:
                phi[i, b] = cut
                dd = max(dist, 1e-12)
                grad[i, b, 0] = -d0 / dd
                grad[i, b, 1] = -d1 / dd
                grad[i, b, 2] = -d2 / dd


@njit(cache=True)
def _merit(rows, Xr, phir, first, last, seg, A, B, K, tol, out):  # pragma: no cover - compiled
    """:func:`.solver._merit` into ``out`` (K,) for the rows ``rows`` (whole segments in chain order) at
    ``Xr`` (R, 3) with distances ``phir`` (R, nb); other segments get 0."""
    out[:] = 0.0
    R = rows.shape[0]
    nb = phir.shape[1]
    for j in range(R):
        i = rows[j]
        k = seg[i]
        e = 0.0
        for a in range(3):
            nxt = B[k, a] if last[i] else Xr[j + 1, a]
            e += (nxt - Xr[j, a]) ** 2
        if first[i]:
            f = 0.0
            for a in range(3):
                f += (Xr[j, a] - A[k, a]) ** 2
            e += f
        p = 0.0
        for b in range(nb):
            p += max(0.0, -phir[j, b] - tol)
        out[k] += e + _MERIT_WEIGHT * p


@njit(cache=True)
def _project(X, rows, phi, grad, tol, overshoot, out):  # pragma: no cover - compiled
    """Move each node of ``rows`` that lies deeper than ``tol`` inside a body back along that body's gradient
    (one Newton step per body, body by body, with the distances from before the projection, as the reference;
    ``overshoot`` >= 1 scales the step); the moved rows go into ``out``, their count is returned."""
    n = 0
    for j in range(rows.shape[0]):
        i = rows[j]
        moved = False
        for b in range(phi.shape[1]):
            if phi[i, b] < -tol:
                moved = True
                f = phi[i, b] / max(grad[i, b, 0] ** 2 + grad[i, b, 1] ** 2 + grad[i, b, 2] ** 2, 1e-12)
                for a in range(3):
                    X[i, a] -= f * grad[i, b, a] * overshoot
        if moved:
            out[n] = i
            n += 1
    return n


@njit(cache=True)
def solve_loop(X, A, B, first, last, seg, K, coeffs, f_origin, f_spacing, f_outside, f_R, f_skin, h_body,
               h_centres, h_radius, t_pts, t_off, t_R, t_radius, t_slope, t_flen, t_members, tol, max_iterations,
               trust_m, mu, margin, max_inner):  # pragma: no cover - compiled
    """Relax the strings in place (X (M, 3)); returns phi (M, nb), iterations, converged, failed (K,).

    Arguments as :func:`.compiled.solve_fields` packs them: fields f_* (coeffs a tuple of (nx, ny, nz)
    arrays; points in a field's frame are X @ f_R[b]), holes h_* (body, centres (H, K, 3) with NaN rows,
    radius), tunnels t_* (centre lines stacked in t_pts, piece ranges t_off, members (T, K))."""
    M = X.shape[0]
    nf = f_R.shape[0]
    nt = t_R.shape[0]
    nb = nf + nt
    phi = np.empty((M, nb))
    grad = np.empty((M, nb, 3))
    w = np.empty((6, 4))
    far_margin = margin
    iterations = np.zeros(K, np.int64)
    converged = np.zeros(K, np.bool_)
    failed = np.zeros(K, np.bool_)
    everything = np.arange(M)
    nomove = np.zeros(0)
    _evaluate(X, everything, nomove, seg, phi, grad, coeffs, f_origin, f_spacing, f_outside, f_R, f_skin,
              far_margin, h_body, h_centres, h_radius, t_pts, t_off, t_R, t_radius, t_slope, t_flen, t_members, w)
    # Initial projection of penetrating nodes (cold starts begin inside bones).
    deep_rows = np.empty(M, np.int64)
    for _ in range(50):
        n_deep = _project(X, everything, phi, grad, tol, 1.05, deep_rows)
        if n_deep == 0:
            break
        _evaluate(X, deep_rows[:n_deep], nomove, seg, phi, grad, coeffs, f_origin, f_spacing, f_outside,
                  f_R, f_skin, far_margin, h_body, h_centres, h_radius, t_pts, t_off, t_R, t_radius, t_slope,
                  t_flen, t_members, w)
    active = np.empty((M, nb), np.bool_)
    for i in range(M):
        for b in range(nb):
            active[i, b] = phi[i, b] < 1e-9
    trust = np.full(K, trust_m)
    last_step = np.zeros((M, 3))
    cut = np.zeros(K, np.bool_)
    flips = np.zeros(K, np.int64)
    moving = np.empty(K, np.bool_)
    seg_max = np.empty(K)
    scale = np.empty(K)
    dot = np.empty(K)
    prev2 = np.empty(K)
    now2 = np.empty(K)
    ok = np.empty(K, np.bool_)
    need = np.empty(K, np.bool_)
    settled = np.empty(K, np.bool_)
    m_old = np.empty(K)
    m_new = np.empty(K)
    depth = np.empty(K)
    for it in range(max_iterations):
        any_moving = False
        for k in range(K):
            moving[k] = not converged[k] and not failed[k]
            any_moving = any_moving or moving[k]
        if not any_moving:
            break
        R = 0
        for i in range(M):
            if moving[seg[i]]:
                R += 1
        rows = np.empty(R, np.int64)
        r = 0
        for i in range(M):
            if moving[seg[i]]:
                rows[r] = i
                r += 1
        fr = np.empty(R, np.bool_)
        rhs0 = np.empty((R, 3))
        ph = np.empty((R, nb))
        gr = np.empty((R, nb, 3))
        cand = np.empty((R, nb), np.bool_)
        act = np.empty((R, nb), np.bool_)
        X_old = np.empty((R, 3))
        for j in range(R):
            i = rows[j]
            k = seg[i]
            fr[j] = first[i]
            for a in range(3):
                X_old[j, a] = X[i, a]
                prv = A[k, a] if first[i] else X[i - 1, a]
                nxt = B[k, a] if last[i] else X[i + 1, a]
                rhs0[j, a] = -2.0 * (2.0 * X[i, a] - prv - nxt)
            for b in range(nb):
                ph[j, b] = phi[i, b]
                cand[j, b] = phi[i, b] < margin
                act[j, b] = active[i, b]
                for a in range(3):
                    gr[j, b, a] = grad[i, b, a]
        # The sheaths' curvature (:func:`.solver.tunnel_curvature`): lambda (I - g g^T / |g|^2) / r.
        Dx = np.zeros((R, 3, 3))
        for t in range(nt):
            b = nf + t
            for j in range(R):
                if not act[j, b]:
                    continue
                g2 = max(gr[j, b, 0] ** 2 + gr[j, b, 1] ** 2 + gr[j, b, 2] ** 2, 1e-300)
                lam = max(0.0, -(rhs0[j, 0] * gr[j, b, 0] + rhs0[j, 1] * gr[j, b, 1] + rhs0[j, 2] * gr[j, b, 2])) / g2
                c = lam / t_radius[t]
                for a in range(3):
                    for e in range(3):
                        Dx[j, a, e] += c * ((1.0 if a == e else 0.0) - gr[j, b, a] * gr[j, b, e] / g2)
        delta, bad_node = inner_qp(fr, rhs0, ph, gr, cand, act, mu, tol, max_inner, Dx)
        if bad_node >= 0:
            # Only the segment holding the failing pivot is affected: freeze it, redo the others.
            k = seg[rows[bad_node]]
            failed[k] = True
            iterations[k] = it + 1
            continue
        # Per-segment trust radius.
        seg_max[:] = 0.0
        for j in range(R):
            step = np.sqrt(delta[j, 0] ** 2 + delta[j, 1] ** 2 + delta[j, 2] ** 2)
            k = seg[rows[j]]
            if step > seg_max[k]:
                seg_max[k] = step
        for k in range(K):
            scale[k] = min(1.0, trust[k] / max(seg_max[k], 1e-300))
        moved = np.empty(R)
        for j in range(R):
            i = rows[j]
            s = scale[seg[i]]
            for a in range(3):
                delta[j, a] *= s
                X[i, a] += delta[j, a]
            moved[j] = np.sqrt(delta[j, 0] ** 2 + delta[j, 1] ** 2 + delta[j, 2] ** 2)
        _evaluate(X, rows, moved, seg, phi, grad, coeffs, f_origin, f_spacing, f_outside, f_R, f_skin,
                  far_margin, h_body, h_centres, h_radius, t_pts, t_off, t_R, t_radius, t_slope, t_flen, t_members, w)
        # Project nodes that went inside back onto the surface (one Newton step per body).
        in_rows = np.empty(R, np.int64)
        n_in = _project(X, rows, phi, grad, tol, 1.0, in_rows)
        if n_in > 0:
            _evaluate(X, in_rows[:n_in], nomove, seg, phi, grad, coeffs, f_origin, f_spacing, f_outside,
                      f_R, f_skin, far_margin, h_body, h_centres, h_radius, t_pts, t_off, t_R, t_radius, t_slope,
                      t_flen, t_members, w)
        # Cycle test and merit (see the reference).
        dot[:] = 0.0
        prev2[:] = 0.0
        now2[:] = 0.0
        for j in range(R):
            i = rows[j]
            k = seg[i]
            dp = 0.0
            pp = 0.0
            nn = 0.0
            for a in range(3):
                dp += delta[j, a] * last_step[i, a]
                pp += last_step[i, a] * last_step[i, a]
                nn += delta[j, a] * delta[j, a]
            dot[k] += dp
            prev2[k] += pp
            now2[k] += nn
        any_need = False
        for k in range(K):
            rev = dot[k] < -_REVERSAL_COS * np.sqrt(prev2[k] * now2[k])
            if moving[k]:
                flips[k] = flips[k] + 1 if rev else 0
            tiny = seg_max[k] * scale[k] < tol
            strict = cut[k] and it >= _STRICT_ITERATIONS
            ok[k] = (flips[k] < _CYCLE_FLIPS and not strict) or tiny or not moving[k]
            need[k] = moving[k] and not tiny and (flips[k] >= _CYCLE_FLIPS or cut[k])
            settled[k] = False
            any_need = any_need or need[k]
        if any_need:
            n_sub = 0
            for j in range(R):
                if need[seg[rows[j]]]:
                    n_sub += 1
            sub = np.empty(n_sub, np.int64)
            Xs_old = np.empty((n_sub, 3))
            ps_old = np.empty((n_sub, nb))
            Xs_new = np.empty((n_sub, 3))
            ps_new = np.empty((n_sub, nb))
            q = 0
            for j in range(R):
                i = rows[j]
                if need[seg[i]]:
                    sub[q] = i
                    for a in range(3):
                        Xs_old[q, a] = X_old[j, a]
                        Xs_new[q, a] = X[i, a]
                    for b in range(nb):
                        ps_old[q, b] = ph[j, b]
                        ps_new[q, b] = phi[i, b]
                    q += 1
            _merit(sub, Xs_old, ps_old, first, last, seg, A, B, K, tol, m_old)
            _merit(sub, Xs_new, ps_new, first, last, seg, A, B, K, tol, m_new)
            for k in range(K):
                if need[k]:
                    if m_new[k] <= m_old[k] + _MERIT_SLACK:
                        ok[k] = True
                    settled[k] = ok[k] and cut[k] and (m_old[k] - m_new[k] < _MERIT_RTOL * m_old[k]) and \
                        (seg_max[k] < _STALL_STEP_TOLS * tol)
        n_undo = 0
        undo_rows = np.empty(R, np.int64)
        for j in range(R):
            i = rows[j]
            if not ok[seg[i]]:
                undo_rows[n_undo] = i
                n_undo += 1
                for a in range(3):
                    X[i, a] = X_old[j, a]
                # act stays as it was: active[i] is not overwritten below
            else:
                for a in range(3):
                    last_step[i, a] = delta[j, a]
                for b in range(nb):
                    active[i, b] = act[j, b]
        if n_undo > 0:
            _evaluate(X, undo_rows[:n_undo], nomove, seg, phi, grad, coeffs, f_origin, f_spacing,
                      f_outside, f_R, f_skin, far_margin, h_body, h_centres, h_radius, t_pts, t_off, t_R, t_radius,
                      t_slope, t_flen, t_members, w)
        for k in range(K):
            taken = seg_max[k] * scale[k]
            if moving[k] and not ok[k]:
                cut[k] = True
                trust[k] = 0.5 * taken
            elif moving[k] and ok[k] and cut[k] and scale[k] < 1.0:
                trust[k] = min(trust_m, 2.0 * trust[k])
        depth[:] = 0.0
        for j in range(R):
            i = rows[j]
            mn = np.inf
            for b in range(nb):
                mn = min(mn, phi[i, b])
            k = seg[i]
            depth[k] = max(depth[k], max(0.0, -mn))
        for k in range(K):
            if moving[k]:
                iterations[k] = it + 1
                if ok[k] and (seg_max[k] < tol or settled[k]) and depth[k] < 10 * tol:
                    converged[k] = True
    _evaluate(X, everything, nomove, seg, phi, grad, coeffs, f_origin, f_spacing, f_outside, f_R, f_skin,
              far_margin, h_body, h_centres, h_radius, t_pts, t_off, t_R, t_radius, t_slope, t_flen, t_members, w)
    return phi, iterations, converged, failed

