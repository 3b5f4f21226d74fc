"""The string solver for bodies that are distance fields, compiled whole: :func:`solve_fields`.

Same problem, algorithm and steps as :func:`.solver.solve_strings` (the
readable reference, which accepts any body evaluator), with the bodies
described by arrays so that the whole sequential-QP loop runs in
:mod:`._solve_kernel` (issue 14: the solver's share of a 100-pose sweep
fell from 5.5 s to 0.7 s).  The two agree to rounding
(``tests/test_solver_compiled.py``).  :func:`string_path` is the general
one-string form for fixed obstacles.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple, Sequence

import numpy as np

from .solver import _MAX_INNER, Chain, SolverSettings, SolveResult

if TYPE_CHECKING:
    from ..anatomy.sheaths import Sheath
    from .distance import DistanceField


class FieldBody(NamedTuple):
    """A wrapping body for :func:`solve_fields`: a distance field seen from J.

    Attributes
    ----------
    field : DistanceField
    R : (3, 3) float
        Points in the field's frame are ``X_J @ R`` (for the humerus at
        orientation ``R_JH``, ``R = R_JH``); gradients go back as ``g @ R.T``.
    offset_m : float, m
        Subtracted from the distance (the wrapper's skin).
    """

    field: "DistanceField"
    R: np.ndarray
    offset_m: float = 0.0


class Tunnel(NamedTuple):
    """A sheath holding some segments, for :func:`solve_fields`.

    Attributes
    ----------
    sheath : Sheath
    R : (3, 3) float
        Points in the sheath's body frame are ``X_J @ R``.
    members : (K,) bool
        Segments of the batch the sheath holds.
    """

    sheath: "Sheath"
    R: np.ndarray
    members: np.ndarray


def solve_fields(chain: Chain, X0: np.ndarray, A: np.ndarray, B: np.ndarray, bodies: Sequence[FieldBody],
                 settings: SolverSettings = SolverSettings(), holes: Sequence[tuple[int, np.ndarray, float]] = (),
                 tunnels: Sequence[Tunnel] = ()) -> SolveResult:
    """Relax all strings from ``X0`` (M, 3) around field bodies, compiled.

    Parameters and result as :func:`.solver.solve_strings`, with ``bodies``
    given as :class:`FieldBody` and ``tunnels`` as :class:`Tunnel`.
    """
    from .. import _aot
    from . import _warm

    solve_loop = _aot.kernel(".wrapping._solve_kernel:solve_loop")

    _warm.wait()
    K = len(chain.counts)
    X = np.array(X0, dtype=float, order="C")
    coeffs = tuple(b.field.coeffs for b in bodies)
    if len({(c.dtype, c.ndim, c.flags.c_contiguous, c.flags.writeable) for c in coeffs}) > 1:
        coeffs = tuple(np.ascontiguousarray(c, dtype=float) for c in coeffs)  # one array type for the tuple
    f_origin = np.array([b.field.origin for b in bodies], float).reshape(-1, 3)
    f_spacing = np.array([b.field.spacing for b in bodies], float)
    f_outside = np.array([b.field.outside_phi for b in bodies], float)
    f_R = np.array([b.R for b in bodies], float).reshape(-1, 3, 3)
    f_skin = np.array([b.offset_m for b in bodies], float)
    h_body = np.array([h[0] for h in holes], np.int64)
    h_centres = np.array([np.asarray(h[1], float) for h in holes], float).reshape(len(holes), K, 3)
    h_radius = np.array([h[2] for h in holes], float)
    lines = [np.asarray(t.sheath.centre_line, float) for t in tunnels]
    t_pts = np.concatenate(lines) if lines else np.zeros((0, 3))
    t_off = np.r_[0, np.cumsum([len(c) for c in lines])].astype(np.int64)
    t_R = np.array([t.R for t in tunnels], float).reshape(-1, 3, 3)
    t_radius = np.array([t.sheath.radius_m for t in tunnels], float)
    t_slope = np.array([t.sheath.funnel_slope for t in tunnels], float)
    t_flen = np.array([t.sheath.funnel_length_m for t in tunnels], float)
    t_members = np.array([np.asarray(t.members, bool) for t in tunnels], bool).reshape(len(tunnels), K)
    s = settings
    phi, iterations, converged, failed = solve_loop(
        X, np.ascontiguousarray(A, float), np.ascontiguousarray(B, float), chain.first, chain.last, chain.seg, K,
        coeffs, f_origin, f_spacing, f_outside, f_R, f_skin, h_body, h_centres, h_radius, t_pts, t_off, t_R,
        t_radius, t_slope, t_flen, t_members, float(s.tol_m), int(s.max_iterations), float(s.trust_m),
        float(s.penalty), float(s.active_margin_m), _MAX_INNER)
    return SolveResult(nodes=X, phi=phi, iterations=iterations, converged=converged, failed=failed)


def string_path(fields: Sequence["DistanceField"], A: np.ndarray, B: np.ndarray, n_nodes: int = 48,
                via: np.ndarray | None = None, settings: SolverSettings | None = None
                ) -> tuple[np.ndarray, float, bool]:
    """Shortest string from A to B around fixed obstacles given as distance fields.

    The general form of what :func:`.wrap` does for muscles, for any
    obstacles in one frame (used by the analytic tests).

    Parameters
    ----------
    fields : sequence of DistanceField
        Obstacles, in the frame of A and B.
    A, B : (3,) float, m
        End points.
    n_nodes : int
        Interior nodes.
    via : (3,) float, m, optional
        A point the initial guess passes near (picks the side to go round).
    settings : SolverSettings, optional

    Returns
    -------
    points : (n_nodes + 2, 3) float, m
    length : float, m
    converged : bool
    """
    A = np.asarray(A, float)
    B = np.asarray(B, float)
    t = np.linspace(0.0, 1.0, int(n_nodes) + 2)[1:-1, None]
    W = 0.5 * (A + B) if via is None else np.asarray(via, float)
    X0 = (1 - t) ** 2 * A + 2 * t * (1 - t) * (2 * W - 0.5 * (A + B)) + t ** 2 * B
    chain = Chain.from_counts([int(n_nodes)])
    res = solve_fields(chain, X0, A[None], B[None], [FieldBody(f, np.eye(3)) for f in fields],
                       settings or SolverSettings())
    pts = np.vstack([A, res.nodes, B])
    return pts, float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum()), bool(res.converged[0])


__all__ = ["FieldBody", "Tunnel", "solve_fields", "string_path"]
