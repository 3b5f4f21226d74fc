"""Stability ratios by the cadaver protocol (concavity-compression; Lippitt et al. 1993).

A compression C (50 N) along -n presses the head into the glenoid; a shear
is applied in one of the glenoid-plane directions (0 = superior, 90 deg =
anterior, ...).  The stability ratio is the peak shear / C.

Displacement-controlled (default): the head centre is moved along the
direction by delta in 0.5 mm steps (the curve is flat at its peak: 0.1 mm
steps change the ratio by < 0.001); at each step the normal and the
perpendicular in-plane positions are solved so the contact force presses
back with C and has no sideways component; the contact force's component
against the direction is the resisting shear.  Its peak over delta is the
ratio; the sweep stops once the curve has fallen 0.02 below its peak at
least 0.5 mm past it (stopping later changed none of 48 ratios checked).
That last solve ends as soon as an iterate shows the fall with room to
spare (the shear plus the residual left below the stop line).  Opposite
directions share their solve at delta = 0, where they meet.

Force-controlled (``method="force"``): bisection on the shear S with full
3-DOF static equilibria under -C n + S d; the largest S that still has an
equilibrium within ``max_translation_m`` is the ratio.  Both agree to a
few hundredths (tested).

Tables of ratios at several compressions (:func:`stability_table`) solve
each row's seat (the head under the compression alone, where its sweeps
start) and then the row's direction sweeps, two opposite directions a job,
all in one process pool (:func:`shoulder_drake._pool.pool`: a row's sweeps
are queued when its seat is in; the plant reaches the workers by pickling
its recipe under ``spawn``) and keep each row in the cache
(``stability/``, a checksummed JSON entry keyed by the plant and the sweep;
a damaged or implausible row is rebuilt).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from .. import _cache
from .._checks import positive
from .._json import jsonable
from .._log import Bar, get_logger
from .._pool import pool
from .._repr import summary_repr
from ..anatomy.glenoid import DIRECTION_NAMES
from ..errors import InputError
from ._sweeps import _direction, _displacement_sweep, _frame, _pairs, _Seat
from .equilibrium import SEATED, solve_equilibrium
from .plant import ContactPlant

log = get_logger(__name__)

ANGLES_DEG = tuple(float(a) for a in np.arange(0, 360, 45))
#: Compression of the cadaver protocol (Lippitt et al. 1993), N: the default of every ratio function.
DEFAULT_COMPRESSION_N = 50.0
METHODS = ("displacement", "force")
#: The default protocol of the ratio functions.
DEFAULT_METHOD = "displacement"
#: m, the displacement sweep's step (the default of :func:`displacement_ratio` and of the tables).
STEP_M = 5e-4
#: m, the displacement sweep's farthest translation.
MAX_TRANSLATION_M = 1.2e-2
#: m, the force bisection's translation bound (the default of :func:`force_ratio` and of the tables).
FORCE_MAX_TRANSLATION_M = 6e-3
#: The force bisection's number of halvings.
FORCE_ITERATIONS = 12


@dataclass(frozen=True, kw_only=True, eq=False, repr=False)
class StabilityRatios:
    """Stability ratios by direction.

    names : tuple of str (the eight protocol directions, or ``dir<deg>``)
    angles_rad : (k,) rad, in the glenoid plane from superior towards anterior
    ratios : (k,) peak shear / compression
    peak_translation_m : (k,) m, tangential translation at the peak (displacement method; NaN for force)
    compression_N : N; method : ``displacement`` or ``force``
    wall_time_s : s (0 for rows read from the cache)
    contact_queries : (k,) int or None, the Drake contact evaluations each direction's sweep made (what
        the ratios cost: about 25 per direction; 0 for rows read from the cache; None: not counted, the
        default for ratios built by hand)
    seat_queries : int, those of the row's seat under the compression alone, where every direction's
        sweep starts (0 for rows read from the cache or not counted)
    """

    names: tuple[str, ...]
    angles_rad: np.ndarray
    ratios: np.ndarray
    peak_translation_m: np.ndarray
    compression_N: float
    method: str
    wall_time_s: float
    contact_queries: np.ndarray | None = None
    seat_queries: int = 0

    __repr__ = summary_repr

    def as_dict(self) -> dict[str, float]:
        """{direction name: ratio}."""
        return {n: float(r) for n, r in zip(self.names, self.ratios)}

    def to_dict(self) -> dict:
        """The ``stability-ratios --json`` fields: ``directions`` ({name: ratio}), ``compression_N``, ``method``."""
        return jsonable({"directions": self.as_dict(), "compression_N": self.compression_N, "method": self.method})

    @property
    def limits(self) -> tuple[float, ...]:
        """The ratios as directional limits for :class:`shoulder_drake.forces.RatioCriterion`."""
        return tuple(float(r) for r in self.ratios)


def displacement_ratio(cp: ContactPlant, angle: float, compression_N: float = DEFAULT_COMPRESSION_N,
                       step_m: float = STEP_M, max_translation_m: float = MAX_TRANSLATION_M,
                       frame=None) -> tuple[float, float]:
    """(peak shear / compression, tangential translation at the peak, m) in one direction.

    At each imposed translation delta along the direction d, the normal
    position z and the perpendicular in-plane position w (e = n x d) are
    solved so that the contact force presses back with C along n and has no
    component along e (the head is free to slide sideways, as in the
    cadaver rigs): Newton on (z, w) with Broyden updates (0.5 mm step limit,
    30 steps, both residuals below 0.1 % of C), warm-started from the
    previous delta.  The first delta starts from the head's seat under the
    compression alone (:func:`_seat`, a 3-DOF equilibrium, shared by every
    direction of a table's row) with that seat's Jacobian restricted to (z,
    w); a seat that fails starts it from 20 um deep with a finite-difference
    Jacobian.  Only deltas whose solve converged count towards the peak.

    ``angle`` is in rad (0 = superior, pi/2 = anterior).  ``frame`` = (n, s,
    a) fixes the compression axis and the shear directions (default: the
    articular model's own glenoid frame).  What-if studies of glenoid
    version or inclination pass the *intact* frame, so the load stays put
    while the socket turns.
    """
    C = positive("compression_N", compression_N)
    seat = _seat(cp, C, _seat_normal(cp, "displacement", frame))
    best, best_delta, _, _ = _displacement_sweep(cp, _direction(cp, angle, frame), C, step_m, max_translation_m,
                                                 frame, seat)
    return best, best_delta


def _seat(cp: ContactPlant, C: float, n: np.ndarray) -> _Seat:
    """The seat under ``C`` N along ``-n`` (a row computes it once for all its directions)."""
    e = solve_equilibrium(cp, np.eye(3), -C * np.asarray(n, float), details=False)
    return _Seat(p_J_m=np.array(e.translation_J_m), jacobian=None if e.jacobian is None else np.array(e.jacobian),
                 force_J_N=np.array(e.contact_force_J_N), queries=int(e.evaluations), seated=e.status == SEATED)


def _seat_normal(cp: ContactPlant, method: str, frame=None) -> np.ndarray:
    """The compression axis of a row's seat: the frame's (displacement) or the articular model's own
    normal (force: that protocol loads along it and takes no frame)."""
    return _frame(cp, frame)[0] if method == "displacement" else cp.articular.normal


def _displacement_pair(cp: ContactPlant, angles: tuple[float, ...], C: float, frame, seat: _Seat
                       ) -> list[tuple[float, float, int]]:
    """(ratio, peak translation m, queries) of one direction or of two opposite ones; the second starts
    from the first's delta = 0 solve (its queries are counted once, with the first)."""
    d = _direction(cp, angles[0], frame)
    best, peak, q, first = _displacement_sweep(cp, d, C, STEP_M, MAX_TRANSLATION_M, frame, seat)
    out = [(best, peak, q)]
    if len(angles) == 2:
        best, peak, q, _ = _displacement_sweep(cp, -d, C, STEP_M, MAX_TRANSLATION_M, frame, seat,
                                               None if first is None else first.mirrored())
        out.append((best, peak, q))
    return out


def force_ratio(cp: ContactPlant, angle: float, compression_N: float = DEFAULT_COMPRESSION_N,
                max_translation_m: float = FORCE_MAX_TRANSLATION_M, iterations: int = FORCE_ITERATIONS) -> float:
    """Largest shear / compression with a static equilibrium (bisection on the shear; ``angle`` in rad)."""
    C = positive("compression_N", compression_N)
    return _force_sweep(cp, angle, C, max_translation_m, iterations, _seat(cp, C, _seat_normal(cp, "force")))[0]


def _force_sweep(cp: ContactPlant, angle: float, C: float, max_translation_m: float, iterations: int,
                 seat: _Seat) -> tuple[float, int]:
    """:func:`force_ratio`'s ratio, bisected from ``seat`` (under ``C`` along the articular normal), and
    the contact queries its equilibria made (the seat's not included)."""
    n = cp.articular.normal
    d = _direction(cp, angle)
    lo, hi = 0.0, 1.5
    p0, J0, F0 = seat.p_J_m, seat.jacobian, seat.force_J_N
    queries = 0
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        e = solve_equilibrium(cp, np.eye(3), -C * n + mid * C * d, p0=p0, J0=J0, details=False,
                              max_translation_m=max_translation_m, max_iterations=60,
                              contact0_J_N=F0 if np.all(np.isfinite(F0)) else None)
        queries += e.evaluations
        if e.status == SEATED:
            lo, p0, J0, F0 = mid, e.translation_J_m, e.jacobian, e.contact_force_J_N
        else:
            hi = mid
    return lo, queries


def _ratio_job(cp: ContactPlant, job: tuple) -> list[tuple[float, float, int]]:
    """The directions of one job of one row (two opposite ones, or one): (ratio, peak translation m or
    NaN, contact queries) each, in a pool worker or here."""
    angles, C, method, frame, seat = job
    if method == "displacement":
        return _displacement_pair(cp, angles, C, frame, seat)
    out = []
    for angle in angles:
        ratio, queries = _force_sweep(cp, angle, C, FORCE_MAX_TRANSLATION_M, FORCE_ITERATIONS, seat)
        out.append((ratio, float("nan"), queries))
    return out


def _table_job(cp: ContactPlant, job: tuple):
    """A stability table's pool job: a row's seat (``("seat", C, n)``) or a :func:`_ratio_job`."""
    if job[0] == "seat":
        return _seat(cp, job[1], job[2])
    return _ratio_job(cp, job[1:])


def _names(angles: np.ndarray) -> tuple[str, ...]:
    return tuple(DIRECTION_NAMES[int(round(np.degrees(a) / 45)) % 8] if abs(np.degrees(a) % 45) < 1e-9
                 else f"dir{np.degrees(a):g}" for a in angles)


def _check_method(method: str) -> None:
    if method not in METHODS:
        raise InputError(f"method must be 'displacement' or 'force', given {method!r}.")


def stability_ratios(cp: ContactPlant, compression_N: float = DEFAULT_COMPRESSION_N, angles_deg=ANGLES_DEG,
                     method: str = "displacement", processes: int = 1, frame=None) -> StabilityRatios:
    """Stability ratios in the given directions (default the eight protocol directions).

    ``compression_N`` in N; ``angles_deg`` in degrees (the CLI's and the
    tables' unit); ``frame`` = (n, s, a): compression axis and shear
    directions (default the articular model's own; see
    :func:`displacement_ratio`; the force protocol always loads along the
    articular model's own normal and shear directions, and ignores it).
    Never cached.
    """
    return stability_table(cp, (positive("compression_N", compression_N),), angles_deg, method, processes, frame,
                           cache=False)[0]


#: Bump when the ratio computation changes, so cached tables are not reused.
# 8: opposite directions share delta = 0 (the ratios move by <= 1e-12, rounding); 7: rows start from their seat
TABLE_VERSION = 8


def _row_entry(cp: ContactPlant, c: float, method: str, angles: np.ndarray, fr) -> str:
    key = _cache.content_key(cp.cache_key, TABLE_VERSION, method, c, tuple(np.round(angles, 12)), fr)
    return f"stability/row_{key}.json"


def _row_check(c: float, method: str, k: int):
    """The ``check`` of a cached row: this compression and method, k finite ratios (and peaks)."""
    def check(payload) -> None:
        if not isinstance(payload, dict) or payload.get("compression_N") != c or payload.get("method") != method:
            raise ValueError(f"not the row of {c} N by {method}")
        ratios = np.asarray(payload["ratios"], float)
        if ratios.shape != (k,) or not np.all(np.isfinite(ratios)):
            raise ValueError(f"ratios must be {k} finite numbers, found {payload['ratios']!r}")
        if method == "displacement":
            peaks = np.asarray(payload["peak_translation_m"], float)
            if peaks.shape != (k,) or not np.all(np.isfinite(peaks)):
                raise ValueError(f"peak translations must be {k} finite numbers, found "
                                 f"{payload['peak_translation_m']!r}")
    return check


def stability_table(cp: ContactPlant, compressions_N, angles_deg=ANGLES_DEG, method: str = "displacement",
                    processes: int = 1, frame=None, cache: bool = True) -> tuple[StabilityRatios, ...]:
    """Stability ratios at several compressions, all directions in one process pool.

    Parameters
    ----------
    cp : ContactPlant
    compressions_N : (m,) float, N, each > 0
    angles_deg, method, frame : as :func:`stability_ratios`
    processes : worker processes for the m x k sweeps
    cache : reuse / store each row in the cache (``stability/``; keyed by the
        plant's :attr:`~.plant.ContactPlant.cache_key`, the frame, the
        angles, the method, the compression and :data:`TABLE_VERSION`); rows
        read from the cache report ``wall_time_s`` 0

    Returns
    -------
    tuple of StabilityRatios, one per compression
    """
    _check_method(method)
    Cs = [positive("compressions_N", c) for c in np.atleast_1d(np.asarray(compressions_N, float))]
    angles = np.radians(np.asarray(angles_deg, float))
    fr = None if frame is None else tuple(tuple(float(x) for x in np.asarray(v, float)) for v in frame)
    names = _names(angles)

    rows: dict[float, StabilityRatios] = {}
    for c in Cs:
        d = _cache.load_json(_row_entry(cp, c, method, angles, fr), check=_row_check(c, method, len(angles))) \
            if cache else None
        if d is not None:
            peaks = d["peak_translation_m"]
            rows[c] = StabilityRatios(names=names, angles_rad=angles, ratios=np.array(d["ratios"], float),
                                      peak_translation_m=np.array(peaks, float) if peaks is not None
                                      else np.full(len(angles), np.nan),
                                      compression_N=c, method=method, wall_time_s=0.0,
                                      contact_queries=np.zeros(len(angles), int), seat_queries=0)
    todo = [c for c in Cs if c not in rows]
    if todo:
        t0 = time.perf_counter()
        # Each row's seat first, once for all its directions (they all start from it), in the pool's
        # workers; a row's sweeps are queued as soon as its seat is in.  Opposite directions share a job:
        # they meet at delta = 0 (see _Start).
        groups = _pairs(angles) if method == "displacement" else [(i,) for i in range(len(angles))]
        n_seat = _seat_normal(cp, method, fr)
        bar = Bar(len(todo) * len(groups), desc="stability table", show=len(todo) > 1, logger=log)
        out: list[list] = []
        try:
            with pool(_table_job, state=cp, processes=min(processes, len(todo) * len(groups))) as submit:
                pending = [submit(("seat", c, n_seat)) for c in todo]
                seats, sweeps = [], []
                for c, fut in zip(todo, pending):
                    seats.append(fut.result())
                    sweeps.append([submit(("sweep", tuple(float(angles[i]) for i in g), c, method, fr, seats[-1]))
                                   for g in groups])
                for futs in sweeps:
                    row = [None] * len(angles)
                    for g, fut in zip(groups, futs):
                        for i, r in zip(g, fut.result()):
                            row[i] = r
                        bar.advance()
                    out.extend(row)
        finally:
            bar.close()
        elapsed = time.perf_counter() - t0
        wall = elapsed / len(todo)
        log.debug("stability table: %d rows, %d directions, %d contact queries in %.2f s", len(todo), len(angles),
                  sum(x[2] for x in out) + sum(st.queries for st in seats), elapsed)
        for i, (c, seat) in enumerate(zip(todo, seats)):
            o = out[i * len(angles):(i + 1) * len(angles)]
            r = StabilityRatios(names=names, angles_rad=angles, ratios=np.array([x[0] for x in o]),
                                peak_translation_m=np.array([x[1] for x in o]), compression_N=c, method=method,
                                wall_time_s=wall, contact_queries=np.array([x[2] for x in o], int),
                                seat_queries=seat.queries)
            rows[c] = r
            if cache:
                payload = {"compression_N": c, "method": method, "ratios": r.ratios.tolist(),
                           "peak_translation_m": r.peak_translation_m.tolist() if method == "displacement" else None}
                try:  # a row the loader would refuse is not stored (it would be rebuilt every time)
                    _row_check(c, method, len(angles))(payload)
                except ValueError as exc:
                    log.warning("stability row at %g N not cached: %s", c, exc)
                    continue
                _cache.save_json(_row_entry(cp, c, method, angles, fr), payload)
    return tuple(rows[c] for c in Cs)


def contact_criterion(cp: ContactPlant, compression_N: float = DEFAULT_COMPRESSION_N, processes: int = 2):
    """The forces stage's :class:`~shoulder_drake.forces.RatioCriterion` with this model's computed limits."""
    from ..forces.stability import RatioCriterion

    return RatioCriterion(stability_ratios(cp, compression_N, processes=processes).limits, name="ratio (contact model)")


__all__ = ["StabilityRatios", "stability_ratios", "stability_table", "displacement_ratio", "force_ratio",
           "contact_criterion", "ANGLES_DEG", "DEFAULT_COMPRESSION_N", "TABLE_VERSION"]
