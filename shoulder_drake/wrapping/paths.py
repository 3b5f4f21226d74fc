"""Muscle paths: :func:`wrap` for one pose, :func:`wrap_many` for sweeps.

Route control.  The thesis's initial string direction at each insertion
decides which side of the bones a path goes round: the cold start at the
rest pose is a quadratic curve leaving the insertion along that direction
and ending at the origin, which the solver then pulls taut.  Any other pose
is reached by *continuation*: the humerus is turned from rest to the target
along the shortest rotation (slerp) in steps of at most
``WrapOptions.continuation_step_rad``, each step warm-started from the
previous one.  Sweeps (:func:`wrap_many`) warm-start each pose from its
predecessor and restart the continuation from rest every ``anchor_every``
poses, so results do not depend on the number of processes.  A path whose
length changes by more than its moment arms predict (virtual work, see
``_flag``) is flagged with ``route_event = "route_change"``; a change in the set of bodies it touches
with ``"contact_change"`` (lift-off or new contact).

Line of action and moment arm (SPEC §2).  Walking from the insertion, the
last node in contact with the humerus (the insertion itself if none) is the
exit point r; the line of action u points from it to the next node.  Free
nodes of the discrete optimum are collinear, so u is the direction of the
free span.  The moment arm vector is m = r x u (J, about the joint centre):
the moment of a unit tension on the humerus, positive components meaning
the muscle drives the joint in the + direction of that motion axis.  For a
shortest path this equals -dL/dtheta about the same axis.
"""

from __future__ import annotations

import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from typing import Iterable, Sequence

import multiprocessing as mp

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from .._checks import positive, readonly
from ..anatomy.frames import Pose
from ..anatomy.model import Anatomy
from ..errors import InputError
from .distance import DistanceField, build_field
from .solver import Chain, SolverSettings, solve_strings

BODY_NAMES = ("humerus", "scapula")


@dataclass(frozen=True)
class WrapOptions:
    """Discretisation and route-control options (SI units).

    node_spacing_m : target spacing of string nodes.
    min_nodes, max_nodes : bounds on interior nodes per segment.
    contact_tol_m : a node within this distance of a body touches it.
    continuation_step_rad : largest humerus rotation between warm starts.
    anchor_every : in sweeps, restart the continuation from rest every so many poses.
    origin_clearance_m : radius of the ball around each scapular origin that is not
        part of the scapula's wrapping surface for that segment.  Table points
        snapped onto a thin process can sit on the far side of an edge; without
        this the discrete string hooks round the edge in a span it cannot
        resolve (chords up to 3x the node spacing) and its length loses the
        moment-arm identity.  Insertions are never exempted.
    skin_m : nodes are kept this far outside the field's zero level, which
        absorbs the interpolation error of the fields (99th percentile
        0.05 mm on the humerus) so no node ends inside the exact mesh.
    route_tol_m, route_ma_rate_m : thresholds of the route-change test (see ``_flag``).
    solver : SolverSettings
    """

    node_spacing_m: float = 2.5e-3
    min_nodes: int = 16
    max_nodes: int = 120
    contact_tol_m: float = 2e-5
    continuation_step_rad: float = math.radians(3.0)
    anchor_every: int = 50
    route_tol_m: float = 0.05e-3
    route_ma_rate_m: float = 0.5
    origin_clearance_m: float = 5e-3
    skin_m: float = 5e-5
    solver: SolverSettings = field(default_factory=SolverSettings)


@dataclass(frozen=True, eq=False)
class MusclePath:
    """The wrapped path of one segment at one pose (all in J, metres).

    Attributes
    ----------
    id : str
    points : (n + 2, 3) float
        Polyline from insertion to origin.
    length_m : float
    contact_points : (c, 3) float
        Nodes touching a wrapping body; ``contact_bodies`` names the body of each.
    contact_bodies : tuple of str
    exit_point_m : (3,) float
        Last point of contact with the humerus (insertion if none).
    line_of_action : (3,) float
        Unit vector from the exit point towards the next path point.
    moment_arm_vector_m : (3,) float
        r x u about the joint centre, in J.
    moment_arms_m : (3,) float
        Components on the motion axes (elevation, plane of elevation, axial rotation).
    min_clearance_m : float
        Smallest signed distance of the interior nodes to the wrapping bodies
        (0 when wrapping; negative would mean penetration).
    converged : bool
    iterations : int
    route_event : str
        "" or "contact_change" or "route_change" (relative to the previous pose of a sweep).
    """

    id: str
    points: np.ndarray
    length_m: float
    contact_points: np.ndarray
    contact_bodies: tuple[str, ...]
    exit_point_m: np.ndarray
    line_of_action: np.ndarray
    moment_arm_vector_m: np.ndarray
    moment_arms_m: np.ndarray
    min_clearance_m: float
    converged: bool
    iterations: int
    route_event: str = ""

    @property
    def status(self) -> str:
        return "converged" if self.converged else "not_converged"

    @property
    def touches(self) -> tuple[str, ...]:
        """Bodies the path touches, in body order."""
        return tuple(b for b in BODY_NAMES if b in self.contact_bodies)


@dataclass(frozen=True, eq=False)
class MusclePaths:
    """All requested segments at one pose.

    Attributes
    ----------
    pose : Pose
    anatomy_id : str
    paths : tuple of MusclePath (in the requested order)
    wall_time_s : float
    warnings : tuple of str
        Problems found at this pose, e.g. an attachment inside the other
        bone (its path cannot be trusted), or paths that did not converge.
    """

    pose: Pose
    anatomy_id: str
    paths: tuple[MusclePath, ...]
    wall_time_s: float
    warnings: tuple[str, ...] = ()

    @property
    def ids(self) -> tuple[str, ...]:
        return tuple(p.id for p in self.paths)

    def __getitem__(self, muscle_id: str) -> MusclePath:
        for p in self.paths:
            if p.id == muscle_id:
                return p
        raise InputError(f"unknown muscle id {muscle_id!r}; these paths hold {list(self.ids)}.")

    def __len__(self) -> int:
        return len(self.paths)

    def __iter__(self):
        return iter(self.paths)

    @property
    def lengths_m(self) -> np.ndarray:
        """(K,) path lengths, m."""
        return np.array([p.length_m for p in self.paths])

    @property
    def moment_arms_m(self) -> np.ndarray:
        """(K, 3) moment arms on (elevation, plane of elevation, axial rotation), m."""
        return np.array([p.moment_arms_m for p in self.paths])

    @property
    def lines_of_action(self) -> np.ndarray:
        """(K, 3) unit lines of action in J."""
        return np.array([p.line_of_action for p in self.paths])

    @property
    def points_of_application_m(self) -> np.ndarray:
        """(K, 3) exit points on the humerus in J, m."""
        return np.array([p.exit_point_m for p in self.paths])

    @property
    def converged(self) -> bool:
        return all(p.converged for p in self.paths)


# --------------------------------------------------------------------------
# The wrapper: prepared fields and per-segment data for one anatomy.
# --------------------------------------------------------------------------


class Wrapper:
    """Prepared wrapping model of an anatomy (fields, node counts, rest routes).

    Build once and reuse; :func:`wrap` and :func:`wrap_many` keep one per
    anatomy and options.
    """

    def __init__(self, anatomy: Anatomy, options: WrapOptions | None = None, use_cache: bool = True):
        self.anatomy = anatomy
        self.options = options or WrapOptions()
        self.use_cache = use_cache
        self.fields: tuple[DistanceField, DistanceField] = (
            build_field(anatomy.humerus, (), use_cache=use_cache),
            build_field(anatomy.scapula, anatomy.scapula.exclusions, use_cache=use_cache),
        )
        self.ids = anatomy.muscle_ids
        self.A_H = np.array([m.p_H_insertion for m in anatomy.muscles])
        self.B_J = np.array([m.p_J_origin for m in anatomy.muscles])
        self.d_H = np.array([m.initial_direction for m in anatomy.muscles])
        self.origin_holes = np.array([m.p_J_origin if m.origin_body == "scapula" else np.full(3, np.nan)
                                      for m in anatomy.muscles])
        init = [self._initial_curve(k, n_eval=200) for k in range(len(self.ids))]
        o = self.options
        self.counts = np.array([
            int(np.clip(math.ceil(np.linalg.norm(np.diff(c, axis=0), axis=1).sum() / o.node_spacing_m),
                        o.min_nodes, o.max_nodes))
            for c in init
        ])
        self._rest: dict[str, np.ndarray] = {}

    # -- geometry helpers ---------------------------------------------------
    def _initial_curve(self, k: int, n_eval: int) -> np.ndarray:
        A, B, d = self.A_H[k], self.B_J[k], self.d_H[k]
        W = A + 0.5 * np.linalg.norm(B - A) * d
        t = np.linspace(0.0, 1.0, n_eval)[:, None]
        return (1 - t) ** 2 * A + 2 * t * (1 - t) * W + t ** 2 * B

    def bodies(self, R_JH: np.ndarray):
        fh, fs = self.fields

        skin = self.options.skin_m

        def humerus(X: np.ndarray):
            phi, g = fh.evaluate(X @ R_JH)  # X_H = R^T X_J, rows: X @ R
            return phi - skin, g @ R_JH.T

        def scapula(X: np.ndarray):
            phi, g = fs.evaluate(X)
            return phi - skin, g

        return (humerus, scapula)

    def indices(self, muscles: Iterable[str] | None) -> list[int]:
        if muscles is None:
            return list(range(len(self.ids)))
        if isinstance(muscles, str):
            muscles = [s.strip() for s in muscles.split(",") if s.strip()]
        out = []
        for m in muscles:
            if m not in self.ids:
                raise InputError(f"unknown muscle id {m!r}; known ids are {list(self.ids)}.")
            out.append(self.ids.index(m))
        if not out:
            raise InputError("muscles must name at least one segment, given an empty selection.")
        return out

    # -- solving ------------------------------------------------------------
    def _solve(self, idx: list[int], R_JH: np.ndarray, X0: np.ndarray):
        chain = Chain.from_counts(self.counts[idx])
        A = self.A_H[idx] @ R_JH.T
        B = self.B_J[idx]
        holes = [(1, self.origin_holes[idx], self.options.origin_clearance_m)] \
            if self.options.origin_clearance_m > 0 else []
        res = solve_strings(chain, X0, A, B, self.bodies(R_JH), self.options.solver, holes)
        return chain, A, B, res

    def _rest_cache_path(self):
        import hashlib

        from .distance import cache_dir

        h = hashlib.sha256(repr((self.fields[0].key, self.fields[1].key, self.options)).encode())
        for arr in (self.A_H, self.B_J, self.d_H, self.counts):
            h.update(np.ascontiguousarray(arr).tobytes())
        return cache_dir() / f"rest_routes_{h.hexdigest()[:24]}.npz"

    def rest_nodes(self, idx: list[int]) -> np.ndarray:
        """Interior nodes at the rest pose (cold start along the initial directions), stacked.

        The rest routes of all segments are solved once and cached on disk
        beside the distance fields.
        """
        if not self._rest and self.use_cache:
            path = self._rest_cache_path()
            if path.is_file():
                try:
                    with np.load(path) as z:
                        self._rest = {k: z[k] for k in z.files}
                except (OSError, ValueError):
                    self._rest = {}
            if not self._rest:
                self._solve_rest(list(range(len(self.ids))))
                path.parent.mkdir(parents=True, exist_ok=True)
                tmp = path.with_suffix(f".tmp{os.getpid()}.npz")
                np.savez(tmp, **self._rest)
                os.replace(tmp, path)
        self._solve_rest([k for k in idx if self.ids[k] not in self._rest])
        return np.concatenate([self._rest[self.ids[k]] for k in idx])

    def _solve_rest(self, missing: list[int]) -> None:
        if missing:
            X0 = np.concatenate([self._initial_curve(k, self.counts[k] + 2)[1:-1] for k in missing])
            chain, _, _, res = self._solve(missing, np.eye(3), X0)
            for j, k in enumerate(missing):
                self._rest[self.ids[k]] = res.nodes[chain.start[j]:chain.start[j] + chain.counts[j]].copy()

    def _carry(self, idx: list[int], X: np.ndarray, R_from: np.ndarray, R_to: np.ndarray) -> np.ndarray:
        """Warm start: nodes up to the last humerus contact move with the humerus."""
        chain = Chain.from_counts(self.counts[idx])
        phi_h, _ = self.bodies(R_from)[0](X)
        dR = R_to @ R_from.T
        Y = X.copy()
        for j in range(len(idx)):
            s, n = chain.start[j], chain.counts[j]
            touch = np.flatnonzero(phi_h[s:s + n] < 1e-3)
            last = touch.max() + 1 if len(touch) else 0
            # Nodes before the exit ride with the bone; later nodes blend back to fixed.
            w = np.ones(n)
            w[last:] = np.linspace(1.0, 0.0, n - last + 2)[1:-1] if n > last else w[last:]
            rot = X[s:s + n] @ dR.T
            Y[s:s + n] = w[:, None] * rot + (1 - w[:, None]) * X[s:s + n]
        return Y

    def continuation(self, idx: list[int], R_target: np.ndarray, X_start: np.ndarray | None = None,
                     R_start: np.ndarray | None = None):
        """Solve at R_target by stepping from R_start (default rest) with warm starts."""
        R0 = np.eye(3) if R_start is None else R_start
        X = self.rest_nodes(idx) if X_start is None else X_start
        rots = Rotation.from_matrix(np.stack([R0, R_target]))
        angle = float((rots[1] * rots[0].inv()).magnitude())
        n_steps = max(1, math.ceil(angle / self.options.continuation_step_rad))
        slerp = Slerp([0.0, 1.0], rots)
        R_prev = R0
        result = None
        iters = np.zeros(len(idx), np.int64)
        for t in np.linspace(0.0, 1.0, n_steps + 1)[1:]:
            R = slerp([t]).as_matrix()[0] if t < 1.0 else R_target
            X = self._carry(idx, X, R_prev, R)
            result = self._solve(idx, R, X)
            X = result[3].nodes
            iters += result[3].iterations
            R_prev = R
        return result, iters

    def assemble(self, idx: list[int], pose: Pose, R_JH: np.ndarray, solved, iterations,
                 previous: MusclePaths | None = None) -> list[MusclePath]:
        rotvec = None if previous is None else \
            Rotation.from_matrix(R_JH @ previous.pose.R_JH.T).as_rotvec()
        chain, A, B, res = solved
        axes = pose.motion_axes.matrix
        tol = self.options.contact_tol_m
        humerus = self.bodies(R_JH)[0]
        per = []
        for j, k in enumerate(idx):
            s, n = chain.start[j], chain.counts[j]
            nodes = res.nodes[s:s + n]
            pts = np.vstack([A[j], nodes, B[j]])
            phi = res.phi[s:s + n]
            touch = phi < tol
            hum = np.flatnonzero(touch[:, 0])
            e = hum.max() + 1 if len(hum) else 0  # index in pts of the last humerus contact
            any_touch = np.r_[False, touch.any(axis=1), True]
            q = e + 1 + int(np.argmax(any_touch[e + 1:]))  # far end of the free span
            per.append((pts, phi, touch, e, q))
        exits = _exit_lines(humerus, [(p[0], p[3], p[4]) for p in per])
        out = []
        for j, k in enumerate(idx):
            pts, phi, touch, e, q = per[j]
            r, u = exits[j]
            m = np.cross(r, u)
            n = len(phi)
            bodies_i = [BODY_NAMES[b] for i in range(n) for b in range(2) if touch[i, b]]
            cpts = np.array([pts[i + 1] for i in range(n) for b in range(2) if touch[i, b]]).reshape(-1, 3)
            path = MusclePath(
                id=self.ids[k], points=readonly(pts), length_m=float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum()),
                contact_points=readonly(cpts), contact_bodies=tuple(bodies_i), exit_point_m=readonly(r),
                line_of_action=readonly(u), moment_arm_vector_m=readonly(m), moment_arms_m=readonly(axes @ m),
                min_clearance_m=float(phi.min()), converged=bool(res.converged[j]),
                iterations=int(iterations[j]),
            )
            if previous is not None and path.id in previous.ids:
                path = _flag(path, previous[path.id], self.options, rotvec)
            out.append(path)
        return out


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


def _warnings(w: "Wrapper", idx: list[int], R_JH: np.ndarray, paths: list[MusclePath]) -> tuple[str, ...]:
    """Attachments that lie inside the other bone, and unconverged paths."""
    hum, sca = w.bodies(R_JH)
    out = []
    ins = w.A_H[idx] @ R_JH.T
    org = w.B_J[idx]
    d_ins_s, _ = sca(ins)
    d_org_h, _ = hum(org)
    for j, k in enumerate(idx):
        if d_ins_s[j] < -1e-3:
            out.append(f"{w.ids[k]}: insertion lies {-d_ins_s[j] * 1e3:.1f} mm inside the scapula at this pose")
        if d_org_h[j] < -1e-3:
            out.append(f"{w.ids[k]}: origin lies {-d_org_h[j] * 1e3:.1f} mm inside the humerus at this pose")
    out += [f"{p.id}: path did not converge" for p in paths if not p.converged]
    return tuple(out)


def _flag(path: MusclePath, prev: MusclePath, o: WrapOptions, rotvec: np.ndarray) -> MusclePath:
    """Mark contact changes and route changes relative to the previous pose.

    On one route dL = -m . rotvec to third order (m averaged over the two
    poses), so a length change the moment arms do not explain (above
    ``route_tol_m``) means the path jumped.  Two routes of almost equal
    length but different lines of action are caught by the moment arms
    themselves: a continuous change gives |(m2 - m1) . rotvec| ~ |dm/dtheta|
    dtheta^2, so a value above ``route_ma_rate_m * dtheta^2`` (0.5 m/rad is
    8.7 mm per degree, far steeper than any continuous wrapping change seen)
    means a jump.  Designed for steps of 1-2 deg.
    """
    event = ""
    if set(path.touches) != set(prev.touches):
        event = "contact_change"
    m1, m2 = prev.moment_arm_vector_m, path.moment_arm_vector_m
    predicted = -0.5 * (m1 + m2) @ rotvec
    dtheta2 = float(rotvec @ rotvec)
    if abs(path.length_m - prev.length_m - predicted) > o.route_tol_m or \
            abs((m2 - m1) @ rotvec) > o.route_ma_rate_m * dtheta2:
        event = "route_change"
    if not event:
        return path
    return MusclePath(**{**path.__dict__, "route_event": event})


_WRAPPERS: dict[tuple, Wrapper] = {}


def get_wrapper(anatomy: Anatomy, options: WrapOptions | None = None) -> Wrapper:
    """The (cached) :class:`Wrapper` of an anatomy and options."""
    o = options or WrapOptions()
    key = (anatomy.identifier, id(anatomy), o)
    if key not in _WRAPPERS:
        _WRAPPERS[key] = Wrapper(anatomy, o)
    return _WRAPPERS[key]


def wrap(anatomy: Anatomy, pose: Pose, muscles: Iterable[str] | None = None,
         options: WrapOptions | None = None) -> MusclePaths:
    """Wrapped paths of the muscle segments at one pose.

    Parameters
    ----------
    anatomy : Anatomy
    pose : Pose
    muscles : iterable of str or comma-separated str, optional
        Segment ids (default all, in table order).
    options : WrapOptions, optional

    Returns
    -------
    MusclePaths
    """
    if not isinstance(pose, Pose):
        raise InputError(f"pose must be a shoulder_drake.Pose, given {type(pose).__name__}.")
    t0 = time.perf_counter()
    w = get_wrapper(anatomy, options)
    idx = w.indices(muscles)
    R = pose.R_JH
    solved, iters = w.continuation(idx, R)
    paths = w.assemble(idx, pose, R, solved, iters)
    return MusclePaths(pose, anatomy.identifier, tuple(paths), time.perf_counter() - t0,
                       _warnings(w, idx, R, paths))


def _sweep_block(args) -> list[MusclePaths]:
    w, idx, poses, first_prev = args
    out: list[MusclePaths] = []
    X, R_prev, prev = None, None, first_prev
    for pose in poses:
        t0 = time.perf_counter()
        R = pose.R_JH
        if X is None:
            solved, iters = w.continuation(idx, R)
        else:
            rots = Rotation.from_matrix(np.stack([R_prev, R]))
            if float((rots[1] * rots[0].inv()).magnitude()) > 2 * w.options.continuation_step_rad:
                solved, iters = w.continuation(idx, R, X, R_prev)
            else:
                solved = w._solve(idx, R, w._carry(idx, X, R_prev, R))
                iters = solved[3].iterations
        paths = w.assemble(idx, pose, R, solved, iters, prev)
        mp_ = MusclePaths(pose, w.anatomy.identifier, tuple(paths), time.perf_counter() - t0,
                          _warnings(w, idx, R, paths))
        out.append(mp_)
        X, R_prev, prev = solved[3].nodes, R, mp_
    return out


_POOL_WRAPPER: Wrapper | None = None


def _pool_block(args):
    idx, poses = args
    assert _POOL_WRAPPER is not None
    return _sweep_block((_POOL_WRAPPER, idx, poses, None))


def wrap_many(anatomy: Anatomy, poses: Sequence[Pose], muscles: Iterable[str] | None = None,
              options: WrapOptions | None = None, processes: int = 1, progress: bool | None = None
              ) -> list[MusclePaths]:
    """Wrapped paths for a sequence of poses, warm-started from neighbours.

    Parameters
    ----------
    anatomy : Anatomy
    poses : sequence of Pose
        Neighbouring poses should be close (a sweep); far jumps fall back
        to continuation.
    muscles : optional segment ids
    options : WrapOptions
    processes : int
        Worker processes (blocks of ``anchor_every`` poses are shared out;
        results do not depend on this number).
    progress : bool, optional
        Print progress to stderr (default: when more than 20 poses).

    Returns
    -------
    list of MusclePaths, one per pose, in order.
    """
    poses = list(poses)
    for i, p in enumerate(poses):
        if not isinstance(p, Pose):
            raise InputError(f"poses[{i}] must be a shoulder_drake.Pose, given {type(p).__name__}.")
    if not poses:
        return []
    processes = int(positive("processes", processes))
    w = get_wrapper(anatomy, options)
    idx = w.indices(muscles)
    w.rest_nodes(idx)  # shared by every block (and inherited by forked workers)
    n = w.options.anchor_every
    blocks = [poses[s:s + n] for s in range(0, len(poses), n)]
    show = len(poses) > 20 if progress is None else progress
    results: list[list[MusclePaths]] = []
    t0 = time.perf_counter()

    def report(done: int) -> None:
        if show:
            print(f"\rwrapping: {done}/{len(poses)} poses, {time.perf_counter() - t0:.1f} s", end="",
                  file=sys.stderr, flush=True)

    if processes == 1 or len(blocks) == 1:
        done = 0
        for b in blocks:
            results.append(_sweep_block((w, idx, b, None)))
            done += len(b)
            report(done)
    else:
        global _POOL_WRAPPER
        _POOL_WRAPPER = w
        ctx = mp.get_context("fork")
        with ProcessPoolExecutor(max_workers=min(processes, len(blocks)), mp_context=ctx) as ex:
            done = 0
            for r in ex.map(_pool_block, [(idx, b) for b in blocks]):
                results.append(r)
                done += len(r)
                report(done)
        _POOL_WRAPPER = None
    if show:
        print(file=sys.stderr)
    flat = [mp_ for block in results for mp_ in block]
    # Flag route events across block boundaries too.
    for i in range(n, len(flat), n):
        prev = flat[i - 1]
        rv = Rotation.from_matrix(flat[i].pose.R_JH @ prev.pose.R_JH.T).as_rotvec()
        flat[i] = MusclePaths(flat[i].pose, flat[i].anatomy_id,
                              tuple(_flag(p, prev[p.id], w.options, rv) for p in flat[i].paths), flat[i].wall_time_s,
                              flat[i].warnings)
    return flat


def string_path(fields: Sequence[DistanceField], A: np.ndarray, B: np.ndarray, n_nodes: int = 48,
                via: np.ndarray | None = None, settings: SolverSettings | None = None) -> tuple[np.ndarray, float, bool]:
    """Shortest string from A to B around fixed obstacles given as distance fields.

    The general form of what :func:`wrap` does for muscles, for any
    obstacles in one frame (used by the analytic tests).

    Parameters
    ----------
    fields : sequence of DistanceField (obstacles, same frame as A and B)
    A, B : (3,) float, m, end points
    n_nodes : int, interior nodes
    via : (3,) float, optional
        A point the initial guess passes near (picks the side to go round).
    settings : SolverSettings, optional

    Returns
    -------
    points : (n_nodes + 2, 3) float, length : float (m), converged : bool
    """
    A = np.asarray(A, float)
    B = np.asarray(B, float)
    t = np.linspace(0.0, 1.0, int(n_nodes) + 2)[1:-1, None]
    W = 0.5 * (A + B) if via is None else np.asarray(via, float)
    X0 = (1 - t) ** 2 * A + 2 * t * (1 - t) * (2 * W - 0.5 * (A + B)) + t ** 2 * B
    chain = Chain.from_counts([int(n_nodes)])
    res = solve_strings(chain, X0, A[None], B[None], [f.evaluate for f in fields], settings or SolverSettings())
    pts = np.vstack([A, res.nodes, B])
    return pts, float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum()), bool(res.converged[0])


__all__ = ["MusclePath", "MusclePaths", "WrapOptions", "Wrapper", "wrap", "wrap_many", "get_wrapper",
           "string_path"]
