"""One Newton--Broyden iteration for the contact stage's small nonlinear systems.

Every contact solve (the head's seat, the free-rotation seat, the normal and
sideways positions of a stability sweep) is a root of a few equations whose
evaluation costs a Drake contact query (~10 ms), so the Jacobian is formed
by forward differences once (or handed in warm from a previous solve) and
then kept up to date by Broyden's "good" rank-one update.

The callers differ in a few details that their published numbers depend
on, so those are options here rather than one rule for all: how the linear
step is solved (``solve`` or least squares) and what happens when the
Jacobian is singular, per-block step limits, an optional backtracking rule
on the residual norm, a caller's stop rule after each step (e.g. the head
left the socket), and whether the convergence test is applied once more
after the last step.  A residual that is not finite never converges: the
iteration stops at it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Sequence

import numpy as np

from .._repr import summary_repr
from ..errors import InputError

#: Residual function: x (n,) -> (r (m,), aux), aux anything the caller wants back with the final point.
Residual = Callable[[np.ndarray], "tuple[np.ndarray, Any]"]


@dataclass(frozen=True, kw_only=True)
class Backtrack:
    """Halve the step until the residual norm falls (at most ``tries`` trial steps, one more when a
    refresh retried the full step; a refresh also costs its n difference evaluations).

    A trial step lam dx is accepted when |r(x + lam dx)| < |r(x)| or once lam
    has fallen below ``min_fraction`` (then the shortest trial is taken
    anyway: the iteration must move to update the Jacobian).
    """

    shrink: float = 0.5
    tries: int = 8
    min_fraction: float = 0.02
    #: Before halving, form the Jacobian afresh by forward differences at x (once per x) and retry the
    #: full step: a stale Broyden Jacobian (a warm start from another load) otherwise costs a run of
    #: halvings and rank-one updates, where the fresh one usually steps straight to the seat.
    refresh: bool = False
    #: Stop (``why="stalled"``) after this many steps in a row on a fresh Jacobian that each lowered |r|
    #: by less than ``stall_fraction`` (0: never): the iteration is stuck where no seat is near.  A step
    #: shortened by the step limit does not count (the seat is far, not absent).
    stall_steps: int = 0
    stall_fraction: float = 0.01


@dataclass(frozen=True, kw_only=True, eq=False, repr=False)
class NewtonResult:
    """Outcome of :func:`newton_broyden`.

    x : (n,) the last iterate
    r : (m,) the residual there
    J : (m, n) the Broyden Jacobian there (for warm starts); None only when the
        start residual was not finite and no Jacobian was given
    aux : what the residual function returned with ``r``
    iterations : Newton steps taken
    evaluations : residual evaluations, the finite-difference ones included
    converged : the convergence test held at ``x`` (with a finite residual)
    why : ``"converged"``, ``"max_iterations"``, ``"singular"`` (no step could
        be solved for), ``"non_finite"`` (the residual overflowed or became
        NaN: the iteration stops there), ``"stalled"`` (:attr:`Backtrack.stall_steps`)
        or the reason the caller's ``stop`` rule returned
    """

    x: np.ndarray
    r: np.ndarray
    J: np.ndarray | None
    aux: Any
    iterations: int
    evaluations: int
    converged: bool
    why: str

    __repr__ = summary_repr


def _limit(dx: np.ndarray, limits: Sequence[tuple[slice, float]]) -> np.ndarray:
    # Each block's limit scales the whole step, so its direction is kept.
    for block, cap in limits:
        with np.errstate(over="ignore"):  # an overflowing step is caught by the residual check after it
            size = np.linalg.norm(dx[block])
        if size > cap:
            dx = dx * (cap / size)
    return dx


#: The ``aux`` of a start whose residual the caller gave (``r0``): evaluated if the result needs it.
_NOT_EVALUATED = object()


def newton_broyden(residual: Residual, x0: np.ndarray, *, converged: Callable[[np.ndarray], bool],
                   max_iterations: int, jacobian: np.ndarray | None = None,
                   fd_steps: Sequence[float] | np.ndarray | None = None,
                   step_limits: float | Sequence[tuple[slice, float]] = np.inf,
                   linear: str = "solve", singular_step: Callable[[np.ndarray], np.ndarray] | None = None,
                   backtrack: Backtrack | None = None,
                   stop: Callable[[np.ndarray, Any], str | None] | None = None,
                   check_last: bool = True, r0: np.ndarray | None = None,
                   stop_at_start: bool = False) -> NewtonResult:
    """Solve r(x) = 0 by Newton steps on a Broyden-updated Jacobian.

    Parameters
    ----------
    residual : x (n,) -> (r (m,), aux)
    x0 : (n,) start
    converged : r -> bool, the caller's tolerance test (a non-finite r never passes)
    max_iterations : Newton steps at the most
    jacobian : (m, n) start Jacobian; None forms it by forward differences
    fd_steps : (n,) forward-difference steps, in x's units (needed when ``jacobian`` is None or
        ``backtrack.refresh`` is set)
    step_limits : a bound on |dx|, or ``(block, bound)`` pairs applied in turn to
        ``dx[block]`` (the whole step is scaled, so its direction is kept)
    linear : ``"solve"`` (square, LU) or ``"lstsq"`` (least squares)
    singular_step : r -> dx used when ``solve`` finds J singular; None stops with ``why="singular"``
    backtrack : halve steps that do not lower |r| (None: take every full step)
    stop : (x, aux) -> reason or None, checked after each step (e.g. the head left the socket)
    stop_at_start : check ``stop`` at ``x0`` too, before the first step (not with ``r0``)
    check_last : test convergence once more after the last step (otherwise a run that
        used every step reports ``max_iterations`` whatever its last residual)
    r0 : (m,) the residual at ``x0`` when the caller knows it (a warm start from an earlier solve of
        the same function): saves that evaluation; ``x0`` is evaluated after all if the result needs
        its ``aux`` (a start that already passes)

    Returns
    -------
    NewtonResult
    """
    if linear not in ("solve", "lstsq"):
        raise InputError(f"linear must be 'solve' or 'lstsq', given {linear!r}.")
    limits = ((slice(None), float(step_limits)),) if np.isscalar(step_limits) else tuple(step_limits)
    evaluations = 0

    def evaluate(x: np.ndarray):
        nonlocal evaluations
        evaluations += 1
        r, aux = residual(x)
        return np.asarray(r, float), aux

    def done(r: np.ndarray) -> bool:
        if not np.all(np.isfinite(r)):
            return False
        with np.errstate(over="ignore"):  # a norm that overflows is simply not converged
            return bool(np.isfinite(np.linalg.norm(r)) and converged(r))

    x = np.array(x0, float)
    r, aux = evaluate(x) if r0 is None else (np.array(r0, float), _NOT_EVALUATED)
    if aux is _NOT_EVALUATED and done(r):  # a start that passes is the result: its own r and aux, tested again
        r, aux = evaluate(x)
    J = None if jacobian is None else np.array(jacobian, float)

    def result(steps: int, ok: bool, why: str) -> NewtonResult:
        nonlocal r, aux
        if aux is _NOT_EVALUATED:  # r0 stood in for the start's evaluation, and the result is at the start
            r, aux = evaluate(x)
        return NewtonResult(x=x, r=r, J=J, aux=aux, iterations=steps, evaluations=evaluations, converged=ok, why=why)

    if not np.all(np.isfinite(r)):
        return result(0, False, "non_finite")
    if stop_at_start and stop is not None and aux is not _NOT_EVALUATED and not done(r):
        why = stop(x, aux)
        if why:
            return result(0, False, why)
    if (J is None or (backtrack is not None and backtrack.refresh)) and fd_steps is None:
        raise InputError("fd_steps must be given when jacobian is None or the backtracking refreshes it (the "
                         "Jacobian is formed by forward differences), given neither.")

    def fd_jacobian() -> np.ndarray:
        out = np.empty((len(r), len(x)))
        for k, h in enumerate(fd_steps):
            e = np.zeros(len(x))
            e[k] = h
            out[:, k] = (evaluate(x + e)[0] - r) / h
        return out

    fresh = J is None  # J was formed by forward differences at the current x
    if J is None:
        J = fd_jacobian()
    stalled = 0

    clipped = False  # the last step was shortened by the step limits

    def newton_step() -> np.ndarray | None:
        nonlocal clipped
        if linear == "lstsq":
            raw = -np.linalg.lstsq(J, r, rcond=None)[0]
        else:
            try:
                raw = -np.linalg.solve(J, r)
            except np.linalg.LinAlgError:
                if singular_step is None:
                    return None
                raw = singular_step(r)
        dx = _limit(raw, limits)
        clipped = not np.array_equal(dx, raw)
        return dx

    for it in range(max_iterations):
        if done(r):
            return result(it, True, "converged")
        dx = newton_step()
        if dx is None:
            return result(it, False, "singular")
        if backtrack is None:
            x_new = x + dx
            r_new, aux_new = evaluate(x_new)
            s = dx
        else:
            lam = 1.0
            for _ in range(backtrack.tries + backtrack.refresh):
                x_new = x + lam * dx
                r_new, aux_new = evaluate(x_new)
                if np.linalg.norm(r_new) < np.linalg.norm(r) or lam < backtrack.min_fraction:
                    break
                if lam == 1.0 and backtrack.refresh and not fresh:
                    J, fresh = fd_jacobian(), True
                    dx = newton_step()
                    if dx is None:
                        return result(it, False, "singular")
                    continue  # the full step again, on the fresh Jacobian
                lam *= backtrack.shrink
            s = x_new - x  # the step actually taken (backtracked)
            if backtrack.stall_steps:
                small = fresh and not clipped and \
                    np.linalg.norm(r_new) > (1.0 - backtrack.stall_fraction) * np.linalg.norm(r)
                stalled = stalled + 1 if small else 0
        if not np.all(np.isfinite(r_new)):  # nothing to learn from: keep J finite, report where it broke
            x, r, aux = x_new, r_new, aux_new
            return result(it + 1, False, "non_finite")
        if s @ s > 0:
            J = J + np.outer(r_new - r - J @ s, s) / (s @ s)  # Broyden's good update
            fresh = False
        x, r, aux = x_new, r_new, aux_new
        why = stop(x, aux) if stop is not None else None
        if why:
            return result(it + 1, False, why)
        if backtrack is not None and backtrack.stall_steps and stalled >= backtrack.stall_steps and not done(r):
            return result(it + 1, False, "stalled")
    if check_last and done(r):
        return result(max_iterations, True, "converged")
    return result(max_iterations, False, "max_iterations")


__all__ = ["Backtrack", "NewtonResult", "newton_broyden"]
