"""Muscle paths at poses: :func:`wrap` for one pose, :func:`wrap_many` for sweeps.

:func:`wrap` reaches its pose by continuation from rest (see :mod:`.wrapper`).
Sweeps (:func:`wrap_many`) warm-start each pose from its predecessor and
restart the continuation from rest every ``WrapOptions.anchor_every``
poses.  Those blocks are independent, so they are shared out to worker
processes (:func:`shoulder_drake._pool.map_jobs`, the prepared
:class:`.Wrapper` as the workers' state) and the results do not depend on
the number of processes.

Route events.  A path whose length changes by more than its moment arms
predict (virtual work, see :func:`flag_route_events`) is flagged with
``route_event = "route_change"``; a change in the set of bodies it touches
with ``"contact_change"`` (lift-off or new contact).  Events are relative
to the previous pose of the sweep, across block boundaries too.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Iterable, Sequence

import numpy as np
from scipy.spatial.transform import Rotation

from .._checks import lock_arrays, positive
from .._log import Bar, get_logger
from .._pool import map_jobs
from ..anatomy.frames import Pose
from ..anatomy.model import Anatomy
from ..errors import InputError
from .types import MusclePath, MusclePaths, WrapOptions
from .wrapper import Wrapper, get_wrapper

log = get_logger(__name__)


def flag_route_events(path: MusclePath, prev: MusclePath, o: WrapOptions, rotvec: np.ndarray) -> MusclePath:
    """``path`` with its ``route_event`` set relative to ``prev``, the same segment at the previous pose.

    On one route dL = -m . rotvec to third order (m averaged over the two
    poses), so a length change the moment arms do not explain (above
    ``route_tol_m``) means the path jumped.  Two routes of almost equal
    length but different lines of action are caught by the moment arms
    themselves: a continuous change gives |(m2 - m1) . rotvec| ~ |dm/dtheta|
    dtheta^2, so a value above ``route_ma_rate_m * dtheta^2`` (0.5 m/rad is
    8.7 mm per degree, far steeper than any continuous wrapping change seen)
    means a jump.  Designed for steps of 1-2 deg.

    Parameters
    ----------
    path, prev : MusclePath
    o : WrapOptions
    rotvec : (3,) float, rad
        Rotation vector (in J) of the humerus from the previous pose to this one.
    """
    return _flag_pairs([path], [prev], o, rotvec)[0]


def _flag_pairs(paths: Sequence[MusclePath], prevs: Sequence[MusclePath], o: WrapOptions,
                rotvec: np.ndarray) -> list[MusclePath]:
    """:func:`flag_route_events` for pairs of paths at once (whole-batch arrays instead of 3-vectors)."""
    L1 = np.array([q.length_m for q in prevs])
    L2 = np.array([p.length_m for p in paths])
    m1 = np.array([q.moment_arm_vector_m for q in prevs]).reshape(-1, 3)
    m2 = np.array([p.moment_arm_vector_m for p in paths]).reshape(-1, 3)
    predicted = (-0.5 * (m1 + m2)) @ rotvec
    dtheta2 = float(rotvec @ rotvec)
    route = (np.abs(L2 - L1 - predicted) > o.route_tol_m) | (np.abs((m2 - m1) @ rotvec) > o.route_ma_rate_m * dtheta2)
    out = list(paths)
    for j, (p, q) in enumerate(zip(paths, prevs)):
        event = "route_change" if route[j] else "contact_change" if set(p.contact_bodies) != set(q.contact_bodies) \
            else ""
        if event:
            out[j] = dataclasses.replace(p, route_event=event)
    return out


def _flag_all(paths: list[MusclePath], previous: MusclePaths | None, pose: Pose,
              o: WrapOptions, rotvec: np.ndarray | None = None) -> list[MusclePath]:
    """Route events of ``paths`` relative to ``previous`` (``rotvec``: the humerus's rotation between them,
    computed if not given)."""
    if previous is None:
        return paths
    if rotvec is None:
        rotvec = Rotation.from_matrix(pose.R_JH @ previous.pose.R_JH.T).as_rotvec()
    before = {q.id: q for q in previous.paths}
    pos = [j for j, p in enumerate(paths) if p.id in before]
    if not pos:
        return paths
    flagged = _flag_pairs([paths[j] for j in pos], [before[paths[j].id] for j in pos], o, rotvec)
    out = list(paths)
    for j, p in zip(pos, flagged):
        out[j] = p
    return out


def wrap(anatomy: Anatomy, pose: Pose, muscles: Iterable[str] | str | None = None,
         options: WrapOptions | None = None) -> MusclePaths:
    """Wrapped paths of the muscle segments at one pose.

    Parameters
    ----------
    anatomy : Anatomy
    pose : Pose
    muscles : iterable of str or comma-separated str, optional (segment ids, muscle or group names)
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
    return MusclePaths(pose=pose, anatomy_id=anatomy.identifier, paths=tuple(paths),
                       wall_time_s=time.perf_counter() - t0, warnings=w.pose_warnings(idx, R, paths))


def _sweep(w: Wrapper, idx: list[int], poses: Sequence[Pose], tick=None) -> list[MusclePaths]:
    """One block: continuation from rest to the first pose, then warm starts from the predecessor."""
    out: list[MusclePaths] = []
    X, R_prev, prev, solved = None, None, None, None
    for pose in poses:
        t0 = time.perf_counter()
        R = pose.R_JH
        rotvec = None
        if X is None:
            solved, iters = w.continuation(idx, R)
        else:
            rotvec = Rotation.from_matrix(R @ R_prev.T).as_rotvec()  # the humerus's turn since the last pose, in J
            if float(np.linalg.norm(rotvec)) > 2 * w.options.continuation_step_rad:
                solved, iters = w.continuation(idx, R, X, R_prev)
            else:
                solved = w.solve(idx, R, w.carry(idx, X, R_prev, R, solved.result.phi))
                iters = solved.result.iterations
        paths = _flag_all(w.assemble(idx, pose, R, solved, iters), prev, pose, w.options, rotvec)
        mp_ = MusclePaths(pose=pose, anatomy_id=w.anatomy.identifier, paths=tuple(paths),
                          wall_time_s=time.perf_counter() - t0, warnings=w.pose_warnings(idx, R, paths))
        out.append(mp_)
        X, R_prev, prev = solved.result.nodes, R, mp_
        if tick is not None:
            tick(1)
    return out


def _sweep_block(w: Wrapper, job: tuple[list[int], list[Pose]]) -> list[MusclePaths]:
    """Pool job ``(segment positions, poses)`` with the Wrapper as the shared state."""
    idx, poses = job
    return _sweep(w, idx, poses)


def wrap_many(anatomy: Anatomy, poses: Sequence[Pose], muscles: Iterable[str] | str | None = None,
              options: WrapOptions | None = None, processes: int = 1, progress: bool | None = None
              ) -> list[MusclePaths]:
    """Wrapped paths for a sequence of poses, warm-started from neighbours.

    Parameters
    ----------
    anatomy : Anatomy
    poses : sequence of Pose, or one Pose
        Neighbouring poses should be close (a sweep); far jumps fall back
        to continuation.
    muscles : iterable of str or comma-separated str, optional (segment ids, muscle or group names)
        Segment ids (default all, in table order).
    options : WrapOptions, optional
    processes : int
        Worker processes (blocks of ``anchor_every`` poses are shared out;
        results do not depend on this number).
    progress : bool, optional
        Show a progress bar over the poses (default: when more than 20
        poses); it appears only while the package logger shows INFO.

    Returns
    -------
    list of MusclePaths, one per pose, in order.
    """
    poses = [poses] if isinstance(poses, Pose) else list(poses)  # one pose is a sweep of one
    for i, p in enumerate(poses):
        if not isinstance(p, Pose):
            raise InputError(f"poses[{i}] must be a shoulder_drake.Pose, given {type(p).__name__}.")
    if not poses:
        return []
    processes = int(positive("processes", processes))
    w = get_wrapper(anatomy, options)
    idx = w.indices(muscles)
    w.rest_nodes(idx)  # solved (or loaded) once here, then shared by every block and worker
    n = w.options.anchor_every
    blocks = [poses[s:s + n] for s in range(0, len(poses), n)]
    bar = Bar(len(poses), desc="wrapping", show=len(poses) > 20 if progress is None else bool(progress), logger=log)
    try:
        if processes == 1 or len(blocks) == 1:
            # In this process the bar can move pose by pose.
            results = [_sweep(w, idx, b, bar.advance) for b in blocks]
        else:
            results = map_jobs(_sweep_block, [(idx, b) for b in blocks], state=w, processes=processes,
                               on_result=lambda i, r: bar.advance(len(r)))
            lock_arrays(results)  # pickled back from the workers: read-only again, as in this process
    finally:
        bar.close()
    flat = [mp_ for block in results for mp_ in block]
    # Flag route events across block boundaries too.
    for i in range(n, len(flat), n):
        flat[i] = dataclasses.replace(flat[i], paths=tuple(_flag_all(list(flat[i].paths), flat[i - 1],
                                                                     flat[i].pose, w.options)))
    return flat


__all__ = ["wrap", "wrap_many", "flag_route_events"]
