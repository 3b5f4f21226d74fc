"""Exit point and line of action of a wrapped path (the tangent point on the humerus).

See :func:`_exit_lines`; used by :meth:`shoulder_drake.wrapping.wrapper.Wrapper.assemble`.
"""

from __future__ import annotations

import numpy as np


def _exit_lines(humerus, items, samples: int = 17) -> list[tuple[np.ndarray, np.ndarray]]:
    """Exit point r and line of action u for each path.

    ``items`` holds (points, e, q): the polyline, the index of its last node
    on the humerus (0 = the insertion, no contact) and the far end of the
    free span that follows.  With contact, the discrete exit node is off the
    true tangent point by up to a node spacing, which would make u jump by
    ~h * curvature whenever the contact set gains or loses a node.  So the
    tangent point T is located on the humerus surface between the exit
    node's neighbours: points on that chord are projected onto the surface
    (Newton steps on the distance field) and T is where the direction to
    the free span's far end Q becomes tangent, grad phi(T) . (Q - T) = 0
    (bracketed on samples, then refined by secant steps).  u = (Q - T)/|Q - T|.
    """
    out: list[tuple[np.ndarray, np.ndarray] | None] = [None] * len(items)
    todo = []
    for j, (pts, e, q) in enumerate(items):
        if e == 0:
            u = pts[1] - pts[0]
            out[j] = (pts[0], u / np.linalg.norm(u))
        else:
            todo.append(j)
    if todo:
        P0 = np.array([items[j][0][items[j][1] - 1] for j in todo])
        P1 = np.array([items[j][0][min(items[j][1] + 1, items[j][2])] for j in todo])
        Q = np.array([items[j][0][items[j][2]] for j in todo])
        s = np.linspace(0.0, 1.0, samples)

        def tangency(sv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            # sv (T, S) -> surface points (T, S, 3) and g (T, S)
            X = P0[:, None] + sv[..., None] * (P1 - P0)[:, None]
            flat = X.reshape(-1, 3)
            for _ in range(3):
                ph, gr = humerus(flat)
                flat = flat - (ph / np.maximum((gr * gr).sum(1), 1e-12))[:, None] * gr
            ph, gr = humerus(flat)
            X = flat.reshape(X.shape)
            d = Q[:, None] - X
            g = (gr.reshape(X.shape) * d).sum(-1) / np.maximum(np.linalg.norm(d, axis=-1), 1e-12)
            return X, g

        S = np.tile(s, (len(todo), 1))
        X, g = tangency(S)
        # Last sample where the direction to Q still points into the surface (g <= 0).
        neg = g <= 0.0
        lo = np.where(neg.any(1), samples - 1 - np.argmax(neg[:, ::-1], axis=1), 0)
        lo = np.minimum(lo, samples - 2)
        a, b = s[lo], s[lo + 1]
        ga, gb = g[np.arange(len(todo)), lo], g[np.arange(len(todo)), lo + 1]
        bracketed = (ga <= 0) & (gb > 0)
        for _ in range(4):
            c = np.where(bracketed, a - ga * (b - a) / np.where(gb - ga == 0, 1.0, gb - ga), a)
            c = np.clip(c, np.minimum(a, b), np.maximum(a, b))
            _, gc = tangency(c[:, None])
            gc = gc[:, 0]
            left = gc <= 0
            a, ga = np.where(left, c, a), np.where(left, gc, ga)
            b, gb = np.where(left, b, c), np.where(left, gb, gc)
        T, _ = tangency(np.where(bracketed, 0.5 * (a + b), 0.5)[:, None])
        T = T[:, 0]
        for i, j in enumerate(todo):
            pts, e, q = items[j]
            r = T[i] if bracketed[i] else pts[e]
            u = Q[i] - r
            out[j] = (r, u / np.linalg.norm(u))
    return out  # type: ignore[return-value]


__all__: list[str] = []  # private to the wrapper
