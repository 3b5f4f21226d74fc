"""The prepared wrapping model of one anatomy: :class:`Wrapper` and :func:`get_wrapper`.

A :class:`Wrapper` holds the distance fields of the two wrapping bodies,
the attachments, the node count of every segment and the rest routes, and
offers the building blocks the sweeps (:mod:`.sweep`) and the checks
(:mod:`.validation`) share: :meth:`Wrapper.solve` (one batched solve at a
humerus orientation), :meth:`Wrapper.carry` (warm start after a rotation),
:meth:`Wrapper.continuation` (from rest to any pose) and
:meth:`Wrapper.assemble` (solver output -> :class:`MusclePath`).

Route control.  The thesis's initial string direction at each insertion
decides which side of the bones a path goes round: the cold start at the
rest pose is a quadratic curve leaving the insertion along that direction
and ending at the origin, which the solver then pulls taut.  Any other pose
is reached by *continuation*: the humerus is turned from rest to the target
along the shortest rotation (slerp) in steps of at most
``WrapOptions.continuation_step_rad``, each step warm-started from the
previous one.  The rest routes are solved once per anatomy and options and
kept in the package cache (``rest_routes/rest_<key>.npz``).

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

import dataclasses
import math
from typing import Iterable

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from .. import _aot, _cache
from .._checks import id_list
from ..anatomy.frames import Pose
from ..anatomy.model import Anatomy
from ..errors import InputError
from . import _warm
from .obstacles import articular_solids
from .distance import DistanceField, build_fields
from .compiled import FieldBody, Tunnel, solve_fields
from .solver import BodyEval, Chain, Solved
from .types import BODY_NAMES, MusclePath, WrapOptions

#: Bumped whenever the rest-route construction changes, so old cache entries are ignored (2: the
#: compiled solver kernels, whose rounding differs from the numpy solver's in the last digits; 3: cycles broken
#: by merit-judged steps, the sheath funnels that end and the biceps pulley; 4: the solver compiled whole,
#: rounding in another order; 5: the sheaths' curvature in the QP, smooth mouths, funnels that reach only near
#: their mouths).
REST_VERSION = 5
#: Radius of the ball cut from the humerus body around an insertion buried in the head cap, m.
INSERTION_CLEARANCE_M = 3e-3


class Wrapper:
    """Prepared wrapping model of an anatomy (fields, node counts, rest routes).

    Build once and reuse; :func:`wrap` and :func:`wrap_many` keep one per
    anatomy and options (:func:`get_wrapper`).  A Wrapper pickles (its
    fields travel with it, ~43 MB), so it can be the shared state of a
    process pool under any start method.

    Parameters
    ----------
    anatomy : Anatomy
    options : WrapOptions, optional
    use_cache : bool
        Load the fields and rest routes from the package cache (and save them there).

    Attributes
    ----------
    anatomy : Anatomy
    options : WrapOptions
    fields : (DistanceField, DistanceField)
        Humerus (in H) and scapula without acromion and coracoid (in J).
    ids : tuple of str
        Segment ids, in table order; ``idx`` arguments index into it.
    A_H : (K, 3) float, m
        Insertions in H.
    B_J : (K, 3) float, m
        Origins in J.
    d_H : (K, 3) float
        Initial string directions at the insertions, in H.
    origin_holes : (K, 3) float, m
        Scapular origins (NaN rows for others): centres of the clearance balls.
    insertion_holes : (K, 3) float, m
        Insertions (in H) inside the humerus's head cap (NaN rows for others): a ball of
        ``INSERTION_CLEARANCE_M`` around each is cut from the humerus for its segment (the cap's taper
        stands up to 2.2 mm proud of the tuberosities at SSP1-2 and SSC1-2; a string cannot start inside).
    counts : (K,) int, interior nodes of each segment
    """

    def __init__(self, anatomy: Anatomy, options: WrapOptions | None = None, use_cache: bool = True):
        self.anatomy = anatomy
        self.options = options or WrapOptions()
        self.use_cache = use_cache
        _warm.start()  # a first run compiles the kernels beside the field build (see _warm)
        h_solids, s_solids = articular_solids(anatomy, self.options.articular)
        self.fields: tuple[DistanceField, DistanceField] = build_fields(  # type: ignore[assignment]
            ((anatomy.humerus, (), h_solids), (anatomy.scapula, anatomy.scapula.exclusions, s_solids)),
            use_cache=use_cache)
        self.ids = anatomy.muscle_ids
        self.A_H = np.array([m.p_H_insertion for m in anatomy.muscles])
        self.B_J = np.array([m.p_J_origin for m in anatomy.muscles])
        self.d_H = np.array([m.initial_direction for m in anatomy.muscles])
        self.sheaths = tuple(anatomy.sheaths) if self.options.sheaths else ()
        self.insertion_holes = np.full_like(self.A_H, np.nan)
        for solid in h_solids:
            buried = solid.signed_distance(self.A_H) < 0
            self.insertion_holes[buried] = self.A_H[buried]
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
        self._chains: dict[tuple[int, ...], Chain] = {}

    # -- geometry helpers ---------------------------------------------------
    def _initial_curve(self, k: int, n_eval: int) -> np.ndarray:
        """(n_eval, 3) the cold start at rest (H = J): a quadratic from the insertion along the table's initial
        direction to the origin; for a segment held by a sheath, the polyline insertion - the sheath's centre
        line - origin (a quadratic through the head left BICL's last chord through the head)."""
        A, B, d = self.A_H[k], self.B_J[k], self.d_H[k]
        t = np.linspace(0.0, 1.0, n_eval)
        held = [sh for sh in self.sheaths if self.ids[k] in sh.segments]
        if not held:
            W = A + 0.5 * np.linalg.norm(B - A) * d
            t = t[:, None]
            return (1 - t) ** 2 * A + 2 * t * (1 - t) * W + t ** 2 * B
        C = np.asarray(held[0].centre_line)
        if np.linalg.norm(C[-1] - A) < np.linalg.norm(C[0] - A):
            C = C[::-1]
        P = np.vstack([A, C, B])
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(P, axis=0), axis=1))])
        return np.column_stack([np.interp(t * s[-1], s, P[:, a]) for a in range(3)])

    def bodies(self, R_JH: np.ndarray) -> tuple[BodyEval, BodyEval]:
        """Evaluators of the humerus (turned by ``R_JH``, (3, 3)) and the scapula, in J.

        Each maps points (m, 3) in J to (phi (m,), gradient (m, 3) in J),
        phi offset by ``options.skin_m``.
        """
        fh, fs = self.fields

        skin = self.options.skin_m

        def humerus(X: np.ndarray):
            phi, g = fh.evaluate(X @ R_JH)  # X_H = R^T X_J, rows: X @ R
            return phi - skin, g @ R_JH.T

        def scapula(X: np.ndarray):
            phi, g = fs.evaluate(X)
            return phi - skin, g

        return (humerus, scapula)

    def _chain(self, idx: list[int]) -> Chain:
        """The solver chain of the segments ``idx`` (kept per selection: sweeps ask for it at every pose)."""
        key = tuple(idx)
        chain = self._chains.get(key)
        if chain is None:
            chain = self._chains[key] = Chain.from_counts(self.counts[idx])
        return chain

    def indices(self, muscles: Iterable[str] | str | None) -> list[int]:
        """Positions in ``ids`` of the selected segments (None: all, in table order).

        Raises
        ------
        InputError
            For an unknown id (the message lists the known ones) or an empty selection.
        """
        if muscles is None:
            return list(range(len(self.ids)))
        from .._muscle_names import expand_muscle_names

        if not id_list("muscles", muscles):
            raise InputError(f"muscles must name at least one segment, given an empty selection ({muscles!r}).")
        # Segment ids, muscle names ("supraspinatus") or group names, as everywhere a user names muscles.
        chosen = expand_muscle_names("muscles", muscles, self.anatomy.muscles)
        if not chosen:
            raise InputError(f"muscles must name at least one segment, given an empty selection ({muscles!r}).")
        return [self.ids.index(m) for m in chosen]

    # -- solving ------------------------------------------------------------
    def solve(self, idx: list[int], R_JH: np.ndarray, X0: np.ndarray, tol_m: float | None = None) -> Solved:
        """One batched solve of the segments ``idx`` at humerus orientation ``R_JH`` (3, 3).

        Parameters
        ----------
        idx : list of int
            Segment positions in ``ids``.
        R_JH : (3, 3) float
        X0 : (M, 3) float, m
            Initial interior nodes in J, stacked in the order of ``idx``.
        tol_m : float, m, optional
            Stopping tolerance instead of ``options.solver.tol_m`` (the intermediate steps of a continuation).

        Returns
        -------
        Solved
        """
        chain, A, B, bodies, holes, tunnels = self.problem(idx, R_JH)
        settings = self.options.solver if tol_m is None else dataclasses.replace(self.options.solver, tol_m=tol_m)
        res = solve_fields(chain, X0, A, B, bodies, settings, holes, tunnels)
        return Solved(chain, A, B, res)

    def problem(self, idx: list[int], R_JH: np.ndarray) -> tuple[Chain, np.ndarray, np.ndarray, tuple[FieldBody, ...],
                                                                  list[tuple[int, np.ndarray, float]], list[Tunnel]]:
        """What :meth:`solve` hands the solver at ``R_JH``: chain, insertions and origins in J (K, 3), the
        two bodies, the clearance balls (origins on the scapula, buried insertions on the humerus) and
        the sheaths as tunnels."""
        chain = self._chain(idx)
        A = self.A_H[idx] @ R_JH.T
        B = self.B_J[idx]
        holes = [(1, self.origin_holes[idx], self.options.origin_clearance_m)] \
            if self.options.origin_clearance_m > 0 else []
        ins = self.insertion_holes[idx]
        if not np.isnan(ins[:, 0]).all():
            holes.append((0, ins @ R_JH.T, INSERTION_CLEARANCE_M))  # NaN rows stay NaN
        skin = self.options.skin_m
        bodies = (FieldBody(self.fields[0], R_JH, skin), FieldBody(self.fields[1], np.eye(3), skin))
        return chain, A, B, bodies, holes, self.tunnels(idx, R_JH)

    def tunnels(self, idx: list[int], R_JH: np.ndarray) -> list[Tunnel]:
        """The sheaths holding any of the segments ``idx`` as solver tunnels (sheath, rotation, member mask)."""
        out = []
        for sh in self.sheaths:
            members = np.array([self.ids[k] in sh.segments for k in idx])
            if members.any():
                out.append(Tunnel(sh, R_JH if sh.body == "humerus" else np.eye(3), members))
        return out

    def _held(self, idx: list[int], R_JH: np.ndarray, X: np.ndarray, chain: Chain) -> np.ndarray:
        """(M,) bool: nodes inside a humerus sheath that holds their segment (they move with the humerus)."""
        held = np.zeros(len(X), bool)
        for sh in self.sheaths:
            if sh.body != "humerus":
                continue
            members = np.array([self.ids[k] in sh.segments for k in idx])
            rows = np.flatnonzero(members[chain.seg])
            if len(rows):
                held[rows] = sh.holds(X[rows] @ R_JH)
        return held

    def rest_key(self) -> str:
        """Content key of the rest routes: fields, options, attachments, directions, sheaths and node counts."""
        return _cache.content_key("rest_routes", REST_VERSION, self.fields[0].key, self.fields[1].key,
                                  dataclasses.astuple(self.options), self.ids, self.A_H, self.B_J, self.d_H,
                                  self.origin_holes, self.insertion_holes, self.counts,
                                  tuple(sh.key() for sh in self.sheaths))

    def _rest_check(self, z: dict[str, np.ndarray]) -> None:
        """``check`` of a cached rest-route entry: every segment, (counts[k], 3), finite."""
        if set(z) != set(self.ids):
            raise ValueError(f"holds segments {sorted(z)}, expected {sorted(self.ids)}")
        for k, mid in enumerate(self.ids):
            if z[mid].shape != (int(self.counts[k]), 3):
                raise ValueError(f"{mid} has shape {z[mid].shape}, expected {(int(self.counts[k]), 3)}")
            if not np.all(np.isfinite(z[mid])):
                raise ValueError(f"{mid} holds non-finite values")

    def rest_nodes(self, idx: list[int]) -> np.ndarray:
        """Interior nodes at the rest pose (cold start along the initial directions), stacked.

        The rest routes of all segments are solved once and kept in the
        package cache (``rest_routes/rest_<key>.npz``, see :meth:`rest_key`).

        Returns
        -------
        (M, 3) float, m
        """
        if not self._rest and self.use_cache:
            rel = f"rest_routes/rest_{self.rest_key()}.npz"
            z = _cache.load_arrays(rel, check=self._rest_check)
            if z is not None:
                self._rest = z
            else:
                self._solve_rest(list(range(len(self.ids))))
                _cache.save_arrays(rel, self._rest)
        self._solve_rest([k for k in idx if self.ids[k] not in self._rest])
        return np.concatenate([self._rest[self.ids[k]] for k in idx])

    def _solve_rest(self, missing: list[int]) -> None:
        if missing:
            X0 = np.concatenate([self._initial_curve(k, self.counts[k] + 2)[1:-1] for k in missing])
            chain, _, _, res = self.solve(missing, np.eye(3), X0)
            for j, k in enumerate(missing):
                self._rest[self.ids[k]] = res.nodes[chain.start[j]:chain.start[j] + chain.counts[j]].copy()

    def carry(self, idx: list[int], X: np.ndarray, R_from: np.ndarray, R_to: np.ndarray,
              phi: np.ndarray | None = None) -> np.ndarray:
        """Warm start for ``R_to`` from nodes ``X`` (M, 3) solved at ``R_from``.

        Nodes up to the last humerus contact move with the humerus; later
        nodes blend back to staying fixed.  ``phi`` (M, n_bodies), the
        solver's distances at ``X`` (:attr:`.SolveResult.phi`), saves
        evaluating the humerus again where its column is the bone's own
        (no insertion clearance ball cut from it).
        """
        chain = self._chain(idx)
        if phi is None or not np.isnan(self.insertion_holes[idx, 0]).all():
            phi_h, _ = self.bodies(R_from)[0](X)
        else:
            phi_h = phi[:, 0]
        phi_h = np.where(self._held(idx, R_from, X, chain), -1.0, phi_h)  # sheath nodes ride with the bone
        dR = R_to @ R_from.T
        # Per segment, nodes up to the last one within 1 mm of the humerus ride with the bone (w = 1); later
        # nodes blend back to staying fixed, w falling linearly (as np.linspace(1, 0, n - last + 2)[1:-1]).
        local = np.arange(chain.n_nodes) - chain.start[chain.seg]
        last = np.zeros(len(idx), np.int64)
        near = phi_h < 1e-3
        np.maximum.at(last, chain.seg[near], local[near] + 1)
        k = local - last[chain.seg] + 1  # position in that linspace
        step = -1.0 / (chain.counts - last + 1).astype(float)
        w = np.where(k <= 0, 1.0, k * step[chain.seg] + 1.0)[:, None]
        return w * (X @ dR.T) + (1 - w) * X

    def continuation(self, idx: list[int], R_target: np.ndarray, X_start: np.ndarray | None = None,
                     R_start: np.ndarray | None = None) -> tuple[Solved, np.ndarray]:
        """Solve at ``R_target`` by stepping from ``R_start`` (default rest) with warm starts.

        Returns
        -------
        solved : Solved
            The solve at ``R_target``.
        iterations : (K,) int
            Solver iterations summed over the steps.
        """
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
            X = self.carry(idx, X, R_prev, R, None if result is None else result.result.phi)
            # The intermediate steps only carry the route: a looser tolerance (the last one uses the solver's).
            result = self.solve(idx, R, X, None if t == 1.0 else self.options.continuation_tol_m)
            X = result.result.nodes
            iters += result.result.iterations
            R_prev = R
        assert result is not None  # n_steps >= 1
        return result, iters

    def assemble(self, idx: list[int], pose: Pose, R_JH: np.ndarray, solved: Solved,
                 iterations: np.ndarray) -> list[MusclePath]:
        """The :class:`MusclePath` of each solved segment (no route events: see :mod:`.sweep`).

        Parameters
        ----------
        idx : list of int
        pose : Pose
            Supplies the motion axes the moment arms are projected on.
        R_JH : (3, 3) float
            The humerus orientation ``solved`` was solved at.
        solved : Solved
        iterations : (K,) int
        """
        chain, A, B, res = solved
        _warm.wait()
        axes = pose.motion_axes.matrix
        K, counts, start = len(idx), chain.counts, chain.start
        # All polylines in one array (segment j at rows start[j] + 2 j ...: insertion, nodes, origin), so the
        # per-segment work below is slices of a few whole-batch array operations.
        p0 = start + 2 * np.arange(K)
        P = np.empty((chain.n_nodes + 2 * K, 3))
        P[p0] = A
        P[p0 + counts + 1] = B
        P[np.arange(chain.n_nodes) + 2 * chain.seg + 1] = res.nodes
        P.flags.writeable = False  # the paths hold views of it
        touch = res.phi < self.options.contact_tol_m
        e, q, at_sheath = _aot.kernel(".wrapping.exits:span_ends")(touch, start, counts)
        fh = self.fields[0]
        r_all, u_all = _aot.kernel(".wrapping.exits:exit_lines")(
            P, p0, np.where(at_sheath, 0, e), q, fh.coeffs, fh.origin, float(fh.spacing), fh.outside_phi, R_JH,
            self.options.skin_m)
        for j in np.flatnonzero(at_sheath):  # leaves from the sheath wall: the node itself (no tangent search)
            u = P[p0[j] + q[j]] - P[p0[j] + e[j]]
            r_all[j], u_all[j] = P[p0[j] + e[j]], u / np.linalg.norm(u)
        m_all = np.cross(r_all, u_all)
        ma_all = m_all @ axes.T
        for arr in (r_all, u_all, m_all, ma_all):
            arr.flags.writeable = False
        chords = np.linalg.norm(np.diff(P, axis=0), axis=1)
        clear = res.phi.min(axis=1)
        node, body = np.nonzero(touch[:, :2])  # row-major: node by node, humerus before scapula
        cut = np.searchsorted(node, np.r_[start, chain.n_nodes])
        cpts = P[node + 2 * chain.seg[node] + 1]
        cpts.flags.writeable = False
        out = []
        for j, k in enumerate(idx):
            s, n = int(start[j]), int(counts[j])
            c0, c1 = cut[j], cut[j + 1]
            out.append(MusclePath(
                id=self.ids[k], points=P[p0[j]:p0[j] + n + 2], length_m=float(chords[p0[j]:p0[j] + n + 1].sum()),
                contact_points=cpts[c0:c1], contact_bodies=tuple(BODY_NAMES[b] for b in body[c0:c1]),
                exit_point_m=r_all[j], line_of_action=u_all[j], moment_arm_vector_m=m_all[j],
                moment_arms_m=ma_all[j], min_clearance_m=float(clear[s:s + n].min()),
                converged=bool(res.converged[j]), iterations=int(iterations[j]),
            ))
        return out

    def pose_warnings(self, idx: list[int], R_JH: np.ndarray, paths: list[MusclePath]) -> tuple[str, ...]:
        """Attachments that lie inside the other bone at ``R_JH``, and unconverged paths."""
        hum, sca = self.bodies(R_JH)
        out = []
        ins = self.A_H[idx] @ R_JH.T
        org = self.B_J[idx]
        d_ins_s, _ = sca(ins)
        d_org_h, _ = hum(org)
        for j, k in enumerate(idx):
            if d_ins_s[j] < -1e-3:
                out.append(f"{self.ids[k]}: insertion lies {-d_ins_s[j] * 1e3:.1f} mm inside the scapula at this pose")
            if d_org_h[j] < -1e-3:
                out.append(f"{self.ids[k]}: origin lies {-d_org_h[j] * 1e3:.1f} mm inside the humerus at this pose")
        out += [f"{p.id}: path did not converge" for p in paths if not p.converged]
        return tuple(out)


_WRAPPERS: dict[tuple, Wrapper] = {}


def get_wrapper(anatomy: Anatomy, options: WrapOptions | None = None) -> Wrapper:
    """The (cached, per process) :class:`Wrapper` of an anatomy and options."""
    o = options or WrapOptions()
    key = (anatomy.identifier, id(anatomy), o)
    if key not in _WRAPPERS:
        _WRAPPERS[key] = Wrapper(anatomy, o)
    return _WRAPPERS[key]


__all__ = ["Wrapper", "get_wrapper", "REST_VERSION"]
