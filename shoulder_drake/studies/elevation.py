"""The integrated study: muscle-driven glenohumeral stability through scapular-plane elevation.

For each pose: wrap the muscles (warm-started sweep) -> muscle forces by
each method under the arm weight (and an optional hand load), judged or
constrained by the contact model's own stability ratios -> static
equilibrium of the head on the glenoid (warm-started from the nearest
solved force, in two chains over the processes: :mod:`~shoulder_drake.contact.batch`)
for the head translation, contact area and pressure.  Every stage is
timed and logged (logger ``shoulder_drake.studies.elevation``).  Thesis
chapter 5 (Figs. 36-40).

:func:`elevation_study` is the entry point; it is built from four steps:
:func:`_validate` (every argument, before any work), the contact model and
its stability table, :func:`_forces_within_table` (forces, extending the
table when a reaction's compression exceeds it) and :func:`_rows` (the
equilibria and the rows).
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from typing import Callable, Sequence

import numpy as np

from .. import _aot
from .._checks import finite_array, finite_scalar, id_list, lock_arrays, positive, positive_int
from .._log import get_logger, progress
from .._version import __version__
from ..anatomy.articular import ArticularParameters
from ..anatomy.frames import Pose
from ..anatomy.glenoid import Glenoid
from ..anatomy.model import Anatomy
from ..errors import InputError
from ..forces import METHODS, ForceProblem, ForceSolution, Load, arm_weight, solve_forces
from ..forces.loads import ARM_WEIGHT_DISTANCE_M, ARM_WEIGHT_N
from ..forces.stability import LoadDependentRatioCriterion
from .results import ElevationStudy, StudyRow, stress_and_activation_coincide

log = get_logger(__name__)

#: Compressions at which the contact model's stability ratios are tabulated, N
#: (rows are added above the last when a reaction exceeds it).
STABILITY_COMPRESSIONS_N = (50.0, 250.0, 600.0, 1200.0)

#: Rows added, in order, when a reaction's compression exceeds the table (a
#: fixed ladder, so runs with different loads share cached rows), N.
EXTENSION_COMPRESSIONS_N = (1800.0, 2400.0, 3600.0, 4800.0, 7200.0)

#: Fraction of the computed stability ratio that the study enforces.
DEFAULT_STABILITY_MARGIN = 0.95

#: Largest GH elevation the study accepts, rad (120 deg: the wrapping's validated range).
MAX_ELEVATION_RAD = float(np.radians(120.0))

#: Most poses one study accepts (a 0.1 deg grid over the whole range is 1201).
MAX_POSES = 2000

#: Body weight used for %BW figures when none is given, kg.
DEFAULT_BODY_MASS_KG = 75.0
#: Body masses a study accepts, kg (a typo such as 1e300 is refused).
MASS_RANGE_KG = (10.0, 500.0)

#: Worker processes for the wrapping and stability-table sweeps and the equilibria (the figures: the CLI).
DEFAULT_PROCESSES = 2

STABILITY_CHOICES = ("ratio", "none")
#: The study's default: every method enforces the contact model's own ratios.
DEFAULT_STABILITY = "ratio"


@dataclass(frozen=True, kw_only=True)
class _Setup:
    """The validated arguments of one study."""

    methods: tuple[str, ...]
    elevations_rad: np.ndarray
    poses: tuple[Pose, ...]
    load_at: Callable[[Pose], Load]
    load_label: str
    hand_load_N: float
    disable: tuple[str, ...]
    articular: ArticularParameters
    stability: str
    margin: float
    body_weight_N: float
    body_mass_kg: float
    compressions_N: tuple[float, ...]
    extend: bool
    processes: int


def _resolve_load(load, hand_load_N: float) -> tuple[Callable[[Pose], Load], str]:
    """The load as a function of the pose, and its label."""
    if load is not None and hand_load_N:
        raise InputError(f"hand_load_N applies to the default arm-weight load only; given load={load!r} "
                         f"and hand_load_N={hand_load_N!r}.")
    if load is None:
        if hand_load_N < 0:
            raise InputError(f"hand_load_N must be >= 0 N, given {hand_load_N!r}.")

        def load_at(pose: Pose) -> Load:
            return arm_weight(pose, hand_load_N=hand_load_N)

        return load_at, (f"arm weight {ARM_WEIGHT_N:g} N at {ARM_WEIGHT_DISTANCE_M:g} m, hand load "
                         f"{hand_load_N:g} N, 2:1 rhythm")
    if isinstance(load, Load):
        return (lambda pose: load), f"{load.label} (fixed in J)"
    if callable(load):
        return load, getattr(load, "__name__", repr(load))
    raise InputError(f"load must be None, a Load or a callable Pose -> Load, given {type(load).__name__}.")


def _validate(anatomy: Anatomy, elevations_rad, method, *, load, hand_load_N, disable, body_mass_kg, articular,
              stability, stability_margin, stability_compressions_N, processes) -> _Setup:
    """Check every argument before any work (messages name the argument, the value and what is allowed)."""
    if not isinstance(anatomy, Anatomy):
        raise InputError(f"anatomy must be a shoulder_drake Anatomy, given {type(anatomy).__name__}.")
    methods = (method,) if isinstance(method, str) else tuple(method)
    if not methods:
        raise InputError("method must name at least one force method, given an empty sequence.")
    for m in methods:
        if m not in METHODS:
            raise InputError(f"method must be drawn from {list(METHODS)}, given {m!r}.")
    if len(set(methods)) != len(methods):
        raise InputError(f"method lists a method twice: {list(methods)}.")
    if stability not in STABILITY_CHOICES:
        raise InputError(f"stability must be one of {list(STABILITY_CHOICES)}, given {stability!r}.")
    margin = finite_scalar("stability_margin", stability_margin)
    if not 0.0 < margin <= 1.0:
        raise InputError(f"stability_margin must be in (0, 1], given {margin!r}.")
    mass = positive("body_mass_kg", body_mass_kg)
    if not MASS_RANGE_KG[0] <= mass <= MASS_RANGE_KG[1]:
        raise InputError(f"body_mass_kg must lie in {MASS_RANGE_KG[0]:g}..{MASS_RANGE_KG[1]:g} kg, given {mass:g}.")
    bw = mass * 9.81
    elev = finite_array("elevations_rad", np.atleast_1d(np.array(elevations_rad, dtype=object)), (None,))
    if len(elev) == 0:
        raise InputError("elevations_rad must hold at least one elevation, given none.")
    if len(elev) > MAX_POSES:
        raise InputError(f"elevations_rad holds {len(elev)} poses; a study takes at most {MAX_POSES} "
                         "(split the range or use a coarser step).")
    if np.any(elev < 0) or np.any(elev > MAX_ELEVATION_RAD):
        raise InputError(f"elevations_rad must lie in 0..{MAX_ELEVATION_RAD:.4f} rad "
                         f"(0..{np.degrees(MAX_ELEVATION_RAD):g} deg), given {elev.tolist()}.")
    hand = finite_scalar("hand_load_N", hand_load_N)
    load_at, label = _resolve_load(load, hand)
    try:  # ids or a comma-separated string, as ForceProblem takes them
        off = tuple(m.id for m in anatomy.select(id_list("disable", disable))) if disable else ()
    except InputError as exc:
        raise InputError(f"disable: {exc}") from None
    params = ArticularParameters() if articular is None else articular
    if not isinstance(params, ArticularParameters):
        raise InputError(f"articular must be ArticularParameters or None, given {type(articular).__name__}.")
    extend = stability_compressions_N is None
    compressions = STABILITY_COMPRESSIONS_N if extend else tuple(
        float(c) for c in finite_array("stability_compressions_N", stability_compressions_N, (None,)))
    if not compressions or any(c <= 0 for c in compressions) or np.any(np.diff(compressions) <= 0):
        raise InputError(f"stability_compressions_N must be increasing positive compressions, "
                         f"given {list(compressions)}.")
    return _Setup(methods=methods, elevations_rad=elev, poses=tuple(Pose(0.0, float(e), 0.0) for e in elev),
                  load_at=load_at, load_label=label, hand_load_N=hand, disable=off, articular=params,
                  stability=stability, margin=margin, body_weight_N=bw, body_mass_kg=float(body_mass_kg),
                  compressions_N=tuple(compressions), extend=extend,
                  processes=positive_int("processes", processes))


#: The limit of a direction whose stability ratio the contact model could not measure at a compression
#: (no converged seat with positive shear: at 7200 N the head sinks through most of the cartilage and the
#: contact force cannot reach the compression once it slides 0.5 mm; until session 16's sweeps started from
#: the row's seat, 3600 and 4800 N had such directions too).  Such a direction resists (next to) no shear
#: there: a conservative reading, logged, never a crash on a zero limit.
UNMEASURED_LIMIT = 1e-3


def _criterion(compressions: Sequence[float], table, margin: float) -> LoadDependentRatioCriterion:
    rows = []
    for c, row in zip(compressions, table):
        lim = [margin * r for r in row.limits]
        bad = [name for name, v in zip(row.names, lim) if not v > UNMEASURED_LIMIT]
        if bad:
            log.warning("stability ratio not measurable at %g N compression (%s): limit %g used there",
                        c, ", ".join(bad), UNMEASURED_LIMIT)
        rows.append(tuple(max(v, UNMEASURED_LIMIT) for v in lim))
    return LoadDependentRatioCriterion(tuple(compressions), tuple(rows),
                                       name=f"ratio (contact model, load-dependent, x{margin:g})")


def _forces_within_table(cp, s: _Setup, problems: list[ForceProblem], table: list, compressions: list[float],
                         frame, cache: bool, timings: dict[str, float]):
    """Forces by every method, adding stability-table rows until no reaction's compression exceeds the table.

    A reaction beyond the table would be judged by the last row's (too
    generous) limits, so the next row of :data:`EXTENSION_COMPRESSIONS_N` is
    added and the forces solved again.  Returns (solutions by (method, pose
    index) -> (ForceSolution, seconds), the criterion, the largest compression).
    """
    from .._pool import map_jobs
    from ..contact.stability import stability_table

    timings["forces"] = 0.0
    groups = _method_groups(s.methods, s.processes)
    while True:
        crit = _criterion(compressions, table, s.margin)
        t0 = time.perf_counter()
        sols: dict[tuple[str, int], tuple[ForceSolution, float]] = {}
        state = (problems, crit if s.stability == "ratio" else None)
        for group in map_jobs(_solve_methods, groups, state=state, processes=min(s.processes, len(groups))):
            sols.update(group)
        timings["forces"] += time.perf_counter() - t0
        c_max = max((v.compression_N for v, _ in sols.values() if np.isfinite(v.compression_N)), default=0.0)
        ladder = [c for c in EXTENSION_COMPRESSIONS_N if c > compressions[-1]]
        if not s.extend or c_max <= compressions[-1] or not ladder:
            return sols, crit, c_max
        c_new = next((c for c in ladder if c >= c_max), ladder[-1])
        log.info("elevation: compression %.0f N is beyond the table: adding %g N", c_max, c_new)
        t0 = time.perf_counter()
        table += list(stability_table(cp, [c_new], processes=s.processes, frame=frame, cache=cache))
        compressions.append(c_new)
        timings["stability_table"] += time.perf_counter() - t0


#: Relative cost of one solve by each method (main job: ASFE 80 ms, min-max-stress and sum-activation3
#: 25 ms, the QPs 4-9 ms), to share the methods out over two processes.
_METHOD_COST = {"asfe": 80.0, "min-max-stress": 25.0, "sum-activation3": 25.0}


def _method_groups(methods: Sequence[str], processes: int) -> list[tuple[str, ...]]:
    """The methods in (up to) two groups of about equal cost, each in the given order."""
    if processes == 1 or len(methods) == 1:
        return [tuple(methods)]
    load, groups = [0.0, 0.0], [[], []]
    for m in sorted(methods, key=lambda m: -_METHOD_COST.get(m, 8.0)):
        i = int(load[1] < load[0])
        groups[i].append(m)
        load[i] += _METHOD_COST.get(m, 8.0)
    return [tuple(m for m in methods if m in g) for g in groups if g]


def _solve_methods(state, methods: tuple[str, ...]) -> dict[tuple[str, int], tuple[ForceSolution, float]]:
    """(method, pose index) -> (solution, seconds) for ``methods`` at every problem (a worker's share)."""
    problems, crit = state
    out = {}
    for m in methods:
        for k, prob in enumerate(progress(problems, desc=f"forces ({m})")):
            t1 = time.perf_counter()
            out[m, k] = (solve_forces(prob, m, crit), time.perf_counter() - t1)
        log.info("elevation: forces by %s at %d poses", m, len(problems))
    return out


def _wrap(anatomy: Anatomy, job: tuple) -> tuple[list, float]:
    """The study's paths and the seconds they took; ``job`` = (poses, processes, articular parameters): the
    paths wrap over the same articular geometry as the contact model (a labrum or version what-if moves both)."""
    from ..wrapping import WrapOptions, wrap_many

    poses, processes, articular = job
    t0 = time.perf_counter()
    return (wrap_many(anatomy, poses, processes=processes, progress=False, options=WrapOptions(articular=articular)),
            time.perf_counter() - t0)


def _rows(cp, s: _Setup, sols, crit, socket: Glenoid):
    """Equilibria (:func:`~shoulder_drake.contact.batch.solve_equilibria`: pose by pose, every method's
    force warm-started from the nearest solved one, in two chains over the processes) and the study rows."""
    from ..contact.batch import solve_equilibria

    order = [(m, k) for k in range(len(s.poses)) for m in s.methods]
    t0 = time.perf_counter()
    solved = solve_equilibria(cp, np.eye(3), [sols[m, k][0].joint_reaction_J_N for m, k in order],
                              processes=s.processes)
    eqs = dict(zip(order, solved))
    log.info("elevation: %d equilibria in %.1f s", len(order), time.perf_counter() - t0)
    rows, solutions, equilibria = [], [], []
    for m in s.methods:
        for k, pose in enumerate(s.poses):
            sol, t_f = sols[m, k]
            if s.stability == "none":  # judge by the contact model's limits anyway
                ev = crit.evaluate(socket, sol.joint_reaction_J_N)
                stable, limit = bool(ev.stable) and sol.balanced, float(ev.limit)
            else:
                stable, limit = bool(sol.stable), float(sol.stability_limit)
            eq, t_eq = eqs[m, k]
            solutions.append(sol)
            equilibria.append(eq)
            rows.append(StudyRow(
                method=m, elevation_rad=float(pose.elevation), force_status=sol.status,
                forces_N=tuple(float(f) for f in sol.forces_N), joint_reaction_N=sol.joint_reaction_N,
                body_weight_N=s.body_weight_N, compression_N=sol.compression_N,
                shear_N=float(np.hypot(sol.superior_shear_N, sol.anterior_shear_N)),
                superior_shear_N=sol.superior_shear_N, anterior_shear_N=sol.anterior_shear_N,
                stability_ratio=sol.stability_ratio, stability_limit=limit, stable=stable,
                rc_supplement_fraction=sol.rotator_cuff_supplement_fraction, equilibrium_status=eq.status,
                translation_superior_m=1e-3 * eq.translation_mm[0], translation_anterior_m=1e-3 * eq.translation_mm[1],
                translation_lateral_m=1e-3 * eq.translation_mm[2], contact_area_m2=eq.contact_area_m2,
                peak_pressure_Pa=eq.peak_pressure_Pa, time_forces_s=t_f, time_equilibrium_s=t_eq))
    return rows, solutions, equilibria


def elevation_study(anatomy: Anatomy, elevations_rad: Sequence[float] | float, method: str | Sequence[str] = "asfe",
                    *, load=None, hand_load_N: float = 0.0, disable: Sequence[str] | str = (),
                    body_mass_kg: float = DEFAULT_BODY_MASS_KG, articular=None, stability: str = DEFAULT_STABILITY,
                    stability_margin: float = DEFAULT_STABILITY_MARGIN, stability_compressions_N=None,
                    processes: int = DEFAULT_PROCESSES, cache: bool = True) -> ElevationStudy:
    """Run the integrated study (module docstring) through scapular-plane elevation.

    Parameters
    ----------
    anatomy : Anatomy
    elevations_rad : (P,) GH elevations in the scapular plane, rad, within 0..2 pi / 3 (or one elevation)
    method : a force method or a sequence of them (``asfe`` and the QP
        criteria of :data:`shoulder_drake.forces.METHODS`)
    load : external load on the humerus: None (arm weight 35 N at 0.3 m with
        the 2:1 rhythm, plus ``hand_load_N`` in the hand), a
        :class:`~shoulder_drake.forces.Load` (the same at every pose), or a
        callable ``Pose -> Load``
    hand_load_N : weight in the hand, N (only with ``load=None``)
    disable : segments that cannot act (e.g. a cuff tear: ``("SSP1", "SSP2")`` or ``"SSP1,SSP2"``)
    body_mass_kg : for the joint reaction in body weights, kg
    articular : ArticularParameters (labrum, version, defects); default calibrated
    stability : ``ratio``: the contact model's own stability ratios, tabulated
        over compression (:data:`STABILITY_COMPRESSIONS_N`, extended when a
        reaction exceeds it) and taken at each reaction's compression, times
        ``stability_margin``, enforced by every method; ``none``: forces
        unconstrained, judged by the same limits
    stability_margin : fraction of the computed limit that is enforced, in
        (0, 1].  The ratio is the *peak* of the displacement-controlled
        curve, where the tangential stiffness is zero: a reaction exactly on
        it has no seat to spare, so by default 5 % is kept in hand.
    stability_compressions_N : None (default: :data:`STABILITY_COMPRESSIONS_N`,
        extended by :data:`EXTENSION_COMPRESSIONS_N` when a reaction exceeds
        it; beyond the last, limits are clamped and the parameters say so) or
        increasing compressions, N, used as given and clamped at the ends --
        ``(50.0,)`` gives the thesis's fixed limits measured at the cadaver
        protocol's 50 N
    processes : worker processes for the wrapping (beside the contact build), the stability-ratio sweeps,
        the force methods and the equilibria (>= 1; the results do not depend on it)
    cache : reuse stability tables cached on disk (same anatomy, articular
        parameters and frame)

    Returns
    -------
    ElevationStudy
        One :class:`StudyRow` per method x pose (methods outer), per-stage
        ``timings_s`` (``contact_build``, ``stability_table``, ``wrapping``,
        ``forces``, ``equilibrium``, ``total``), the parameters.  With two or
        more processes the wrapping of up to ``anchor_every`` poses runs in a
        worker beside the contact build and the stability table (``wrapping``
        is then the worker's own time, not in addition), and the force methods
        are shared out over two processes.
    """
    from .._pool import beside
    from ..contact.plant import build_plant, import_drake
    from ..contact.stability import stability_table
    from ..wrapping import WrapOptions

    s = _validate(anatomy, elevations_rad, method, load=load, hand_load_N=hand_load_N, disable=disable,
                  body_mass_kg=body_mass_kg, articular=articular, stability=stability,
                  stability_margin=stability_margin, stability_compressions_N=stability_compressions_N,
                  processes=processes)
    timings: dict[str, float] = {}
    t_all = t0 = time.perf_counter()
    # The paths need nothing of the contact model: on two processes a worker wraps while this one builds
    # it.  (A sweep of several blocks is shared out over the processes instead, after the build.)  Drake
    # is imported before the worker starts (see import_drake).
    import_drake()
    one_block = len(s.poses) <= WrapOptions().anchor_every
    job = (s.poses, 1 if one_block else s.processes, s.articular)
    with beside(_wrap, job, state=anatomy, processes=s.processes if one_block else 1) as wrapping:
        cp = build_plant(anatomy, s.articular)
        timings["contact_build"] = time.perf_counter() - t0
        log.info("elevation: contact model built in %.1f s", timings["contact_build"])
        # Stability is judged in the socket's own frame: a version or inclination
        # what-if turns it, and the joint reaction is decomposed and limited
        # relative to the turned socket.
        socket = cp.socket_glenoid
        frame = (socket.normal, socket.superior, socket.anterior)
        compressions = list(s.compressions_N)
        t0 = time.perf_counter()
        table = list(stability_table(cp, compressions, processes=s.processes, frame=frame, cache=cache))
        timings["stability_table"] = time.perf_counter() - t0
        log.info("elevation: stability ratios at %d compressions in %.1f s", len(compressions),
                 timings["stability_table"])
        if s.processes > 1 and "asfe" in s.methods and not _aot.covers(".forces._asfe_kernel:run_one"):
            from ..forces._asfe_kernel import warm_up  # while the worker wraps; the forces' workers inherit it

            warm_up()
        sweep, timings["wrapping"] = wrapping.result()
        sweep = lock_arrays(sweep)  # read-only again after the trip from the worker, as if wrapped here
    log.info("elevation: wrapped %d poses in %.1f s", len(s.poses), timings["wrapping"])
    problems = [ForceProblem.from_paths(anatomy, paths, s.load_at(pose), disable=s.disable, glenoid=socket)
                for pose, paths in zip(s.poses, sweep)]
    sols, crit, c_max = _forces_within_table(cp, s, problems, table, compressions, frame, cache, timings)
    t_eq = time.perf_counter()
    rows, solutions, equilibria = _rows(cp, s, sols, crit, socket)
    timings["equilibrium"] = time.perf_counter() - t_eq
    timings["total"] = time.perf_counter() - t_all
    log.info("elevation: done in %.1f s", timings["total"])
    parameters = {
        "shoulder_drake_version": __version__, "anatomy": anatomy.identifier, "methods": list(s.methods),
        "elevations_deg": [_deg(e) for e in s.elevations_rad], "load": s.load_label, "hand_load_N": s.hand_load_N,
        "disable": list(s.disable), "body_mass_kg": s.body_mass_kg, "stability": s.stability,
        "stability_margin": s.margin,
        "stability_frame": "socket frame (turned by the articular version/inclination)",
        "articular": asdict(s.articular), "stability_compressions_N": [float(c) for c in compressions],
        "stability_table_extended": s.extend,
        "compression_beyond_table": bool(c_max > compressions[-1]),
        "method_notes": _method_notes(s.methods, rows),
    }
    return ElevationStudy(ids=anatomy.muscle_ids, rows=tuple(rows), parameters=parameters,
                          stability_limits=tuple(tuple(float(x) for x in row.limits) for row in table),
                          moment_arms_m=np.array([p.moment_arms_m for p in sweep]), timings_s=timings,
                          paths=tuple(sweep), solutions=tuple(solutions), equilibria=tuple(equilibria),
                          fmax_N=tuple(float(f) for f in anatomy.fmax_N), contact_plant=cp)


def _method_notes(methods, rows) -> dict[str, str]:
    """What a reader of the table must know about the methods run (e.g. two criteria that coincide)."""
    notes = {}
    if "sum-stress2" in methods and "sum-activation2" in methods:
        same = stress_and_activation_coincide(rows)
        notes["sum-stress2 vs sum-activation2"] = (
            "identical forces: every Fmax is 0.8 MPa x PCSA here, so F/PCSA and F/Fmax differ by a constant"
            if same else "they differ: the muscle table gives segments their own Fmax")
    if "sum-activation3" in methods:
        notes["sum-activation3"] = ("sum (F/Fmax)^3 (Crowninshield & Brand 1981), SLSQP from the sum-activation2 "
                                    "solution of the same constraints")
    return notes


def _deg(rad: float) -> float:
    """Degrees for tables, rounded so 30 deg prints as 30, not 29.999999999999996."""
    return round(float(np.degrees(rad)), 9)


__all__ = ["elevation_study", "ElevationStudy", "StudyRow", "DEFAULT_BODY_MASS_KG", "DEFAULT_STABILITY_MARGIN",
           "DEFAULT_PROCESSES", "STABILITY_COMPRESSIONS_N", "EXTENSION_COMPRESSIONS_N", "MAX_ELEVATION_RAD",
           "MAX_POSES", "STABILITY_CHOICES"]
