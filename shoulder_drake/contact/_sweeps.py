"""The displacement-controlled sweep of one stability direction (:mod:`.stability`'s protocol).

Kept apart from the tables and the force protocol: the sweep's own state (a
row's seat, the delta = 0 solve two opposite directions share) and its
Newton solves.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._repr import summary_repr
from ._newton import newton_broyden
from .plant import ContactPlant

#: How far below its peak the shear must fall (in units of C) for a sweep to end there.
FALL = 0.02


def _frame(cp: ContactPlant, frame) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    if frame is None:
        return cp.articular.normal, cp.articular.superior, cp.articular.anterior
    n, s, a = (np.asarray(v, float) for v in frame)
    return n, s, a


def _direction(cp: ContactPlant, angle: float, frame=None) -> np.ndarray:
    _, s, a = _frame(cp, frame)
    return np.cos(angle) * s + np.sin(angle) * a


@dataclass(frozen=True, kw_only=True, eq=False, repr=False)
class _Seat:
    """The head's seat under a compression alone (no shear): where a row's sweeps start.

    p_J_m : (3,) m; jacobian : (3, 3) N/m or None (the seat solve's Broyden Jacobian of the contact
    force); force_J_N : (3,) N, the contact force there; queries : its contact evaluations; seated : it
    converged
    """

    p_J_m: np.ndarray
    jacobian: np.ndarray | None
    force_J_N: np.ndarray
    queries: int
    seated: bool

    __repr__ = summary_repr


@dataclass(frozen=True, kw_only=True, eq=False, repr=False)
class _Start:
    """A sweep's converged solve at delta = 0, mirrored into the opposite direction's sweep.

    Directions d and -d meet at delta = 0 at one pose: (z, w) there is the same
    point with w along e = n x d for one and along -e for the other.
    x_start, x : (2,) (z, w) m, where the solve started and where it converged; J : (2, 2) its Broyden
    Jacobian; F_J_N : (3,) N, the contact force there
    """

    x_start: np.ndarray
    x: np.ndarray
    J: np.ndarray
    F_J_N: np.ndarray

    __repr__ = summary_repr

    def mirrored(self) -> _Start:
        """The same solve seen from the opposite direction (w and the residual along e change sign:
        exact, as the opposite sweep's own solve from the mirrored seat would be)."""
        D = np.array([1.0, -1.0])
        return _Start(x_start=self.x_start * D, x=self.x * D, J=self.J * np.outer(D, D), F_J_N=self.F_J_N)


def _displacement_sweep(cp: ContactPlant, d: np.ndarray, C: float, step_m: float, max_translation_m: float,
                        frame, seat: _Seat, start: _Start | None = None) -> tuple[float, float, int, _Start | None]:
    """:func:`displacement_ratio`'s (ratio, peak translation m) along the unit in-plane direction ``d``
    from ``seat``, the contact queries the sweep made (the seat's not included) and its delta = 0 solve
    when that converged at once (for the opposite direction's sweep, which then starts from it:
    ``start``)."""
    n = _frame(cp, frame)[0]
    e = np.cross(n, d)
    queries = 0

    def g(delta: float, x: np.ndarray):
        nonlocal queries
        queries += 1
        cp.set_pose(np.eye(3), delta * d + x[0] * n + x[1] * e)
        F, _ = cp.contact()
        return np.array([F @ n - C, F @ e]), F

    def confirmed_fall(_x, F: np.ndarray) -> str | None:
        # Past the peak, a solve only has to show that the curve has fallen.  Shown when even the
        # shear plus the residual left is below the stop line: Newton's steps from here move the shear
        # by less than the residual (0.01-0.03 at 1-5 % of C, measured), so they would confirm it.
        # Saves 2-4 queries of each sweep's last solve; every ratio is unchanged.
        left = max(abs(F @ n - C), abs(F @ e)) / C
        return "fallen" if left < 0.1 and -(F @ d) / C + left < best - FALL else None

    def solve(delta: float, x0: np.ndarray, J0, stop=None):
        return newton_broyden(lambda y: g(delta, y), x0, converged=lambda r: abs(r[0]) < 1e-3 * C and abs(r[1]) < 1e-3 * C,
                              max_iterations=30, jacobian=J0, fd_steps=(5e-6, 5e-6), step_limits=5e-4,
                              check_last=False, stop=stop, stop_at_start=stop is not None)

    if seat.seated and seat.jacobian is not None:  # the seat, held at delta = 0 (its d component dropped)
        B = np.column_stack([n, e])
        x, J = np.array([seat.p_J_m @ n, seat.p_J_m @ e]), B.T @ seat.jacobian @ B
    else:
        x, J = np.array([-2e-5, 0.0]), None
    x_prev = None
    x_ok = x.copy()  # the last converged (z, w): a failed solve restarts from it, not from where it stopped
    delta_ok = 0.0
    best, best_delta, delta = 0.0, 0.0, 0.0
    first = None

    def past_peak() -> bool:
        # At least 0.5 mm past a peak.  (Not before one: a turned socket can push the head forwards at
        # first, ratio < 0.)
        return best > 0 and delta > best_delta + 5e-4

    def falling(F: np.ndarray) -> bool:
        # Past a peak and fallen below it: the head is riding over the rim.
        return past_peak() and -(F @ d) / C < best - FALL

    while delta <= max_translation_m:
        x_last = x.copy()
        if start is not None:  # delta = 0, solved by the opposite direction's sweep
            x_last, x, J, F = start.x_start.copy(), start.x.copy(), start.J.copy(), start.F_J_N
            converged = True
        else:
            if x_prev is not None:  # secant predictor along the path: saves Newton steps
                x = x + (x - x_prev)
            res = solve(delta, x, J, confirmed_fall if past_peak() else None)
            if not res.converged and falling(res.aux) and abs(res.aux @ n - C) <= 0.25 * C:
                # Past the peak and falling already, with the head pressing near C (not lost): the sweep
                # ends at this delta, so the retries below (which keep a failure from poisoning later
                # deltas) have nothing to protect.  (They cost 118 queries at 1200 N superior; the default,
                # no-labrum and -10 deg version tables are identical without them, 7-8 % fewer queries.)
                break
            if delta == 0.0 and res.converged:
                first = _Start(x_start=x_last.copy(), x=res.x.copy(), J=res.J.copy(), F_J_N=np.array(res.aux))
            # A stale Broyden Jacobian or a predictor past a kink (the head
            # leaving the cartilage for the labrum) sends Newton astray, and one
            # failure used to poison every later delta (a ratio of 0 at 50 N
            # antero-superior).  Retry from the last converged point with fresh
            # finite-difference Jacobians: in one step, then in four sub-steps
            # (high compressions, where the head sinks half a millimetre in).
            for fracs in ((1.0,), (0.25, 0.5, 0.75, 1.0)):
                if res.converged:
                    break
                y = x_ok
                for frac in fracs:
                    res = solve(delta_ok + frac * (delta - delta_ok) if frac < 1.0 else delta, y, None)
                    if not res.converged:
                        break
                    y = res.x
            x, J, F, converged = res.x, res.J, res.aux, res.converged
        start = None
        if converged:
            x_ok, delta_ok = x.copy(), delta
        else:  # carry nothing of a failed solve into the next delta
            x, J, x_last = x_ok.copy(), None, x_ok.copy()
        x_prev = x_last
        ratio = -(F @ d) / C
        if converged and ratio > best:
            best, best_delta = ratio, delta
        elif falling(F):
            break
        delta += step_m
    return best, best_delta, queries, first


def _pairs(angles: np.ndarray) -> list[tuple[int, ...]]:
    """Indices of ``angles`` grouped into opposite pairs (i, j), angles[j] = angles[i] + pi, and
    singles (i,): the jobs of a displacement row."""
    left, out = list(range(len(angles))), []
    while left:
        i = left.pop(0)
        j = next((j for j in left if abs(np.angle(np.exp(1j * (angles[j] - angles[i] - np.pi)))) < 1e-9), None)
        if j is None:
            out.append((i,))
        else:
            left.remove(j)
            out.append((i, j))
    return out
