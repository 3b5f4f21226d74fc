"""Command line: ``shoulder-drake <command>``.  Thin: all work is in the package.

Degrees appear only here (``--elevation-deg``) and errors found here quote
degrees; everything below is SI.  Every default is read from the library.
Exit codes: 0 done, 2 bad input or a named error (one line on stderr, no
traceback), 130 interrupted (Ctrl-C).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from typing import Sequence

import numpy as np

from . import _json, _log
from .errors import InputError, ShoulderDrakeError

#: The main job's elevations (README Quick start): 0-80 deg in 10 deg steps.
MAIN_JOB_ELEVATIONS_DEG = (0.0, 80.0, 10.0)
#: Largest glenoid version/inclination a what-if accepts, deg (clinical range: about +-30).
MAX_GLENOID_TURN_DEG = 45.0


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (exit 2), like every other error of the CLI."""

    def error(self, message: str):  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message}\n")


def _vec(text: str) -> np.ndarray:
    try:
        v = np.array([float(s) for s in text.split(",")])
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected three comma-separated numbers, given {text!r}") from None
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise argparse.ArgumentTypeError(f"expected three finite comma-separated numbers, given {text!r}")
    return v


def _numbers(text: str) -> list[float]:
    try:
        v = [float(s) for s in text.split(",") if s.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, given {text!r}") from None
    if not all(math.isfinite(x) for x in v):
        raise argparse.ArgumentTypeError(f"expected finite numbers, given {text!r}")
    return v


def _finite(name: str, value: float, lo: float = -math.inf, hi: float = math.inf, unit: str = "") -> float:
    """A finite CLI number within [lo, hi] (the message quotes the CLI's own units)."""
    if not math.isfinite(value) or not lo <= value <= hi:
        rng = f" within {lo:g}..{hi:g}{unit}" if math.isfinite(lo) or math.isfinite(hi) else ""
        raise InputError(f"{name} must be a finite number{rng}, given {value:g}{unit}.")
    return float(value)


def _add_common(p: argparse.ArgumentParser) -> None:
    g = p.add_mutually_exclusive_group()
    g.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors (and --json output)")
    g.add_argument("-v", "--verbose", action="store_true", help="print debugging messages")


def _add_anatomy_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("anatomy (default: the packaged thesis model)")
    g.add_argument("--humerus-mesh", metavar="PATH", help="humerus mesh in metres, OpenSim axes")
    g.add_argument("--scapula-mesh", metavar="PATH", help="scapula mesh in metres, OpenSim axes")
    g.add_argument("--muscle-table", metavar="CSV", help="muscle table in the packaged CSV schema")
    g.add_argument("--scapula-joint-center-m", metavar="X,Y,Z", type=_vec,
                   help="glenohumeral centre in the scapula mesh frame, m")
    g.add_argument("--accept-poor-registration", action="store_true",
                   help="use the anatomy even when the registration misses its quality gates")


def _anatomy(args: argparse.Namespace):
    from .anatomy import load_anatomy

    from .errors import RegistrationError

    try:
        return load_anatomy(args.humerus_mesh, args.scapula_mesh, args.muscle_table,
                            scapula_joint_center=args.scapula_joint_center_m,
                            allow_poor_registration=bool(args.accept_poor_registration))
    except RegistrationError as exc:
        msg = str(exc).replace("pass allow_poor_registration=True", "pass --accept-poor-registration")
        raise RegistrationError(msg) from None


def _add_pose_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("pose (ISB angles of the humerus relative to the scapula)")
    g.add_argument("--plane-deg", metavar="DEG", type=float, default=0.0,
                   help="plane of elevation, deg (0 = scapular plane, + anterior)")
    g.add_argument("--elevation-deg", metavar="DEG", type=float, default=0.0, help="elevation, deg")
    g.add_argument("--axial-deg", metavar="DEG", type=float, default=0.0,
                   help="axial rotation, deg (+ = internal)")


def _pose(args: argparse.Namespace):
    from .anatomy import frames

    deg = []
    for name, rng in (("--plane-deg", frames.PLANE_RANGE), ("--elevation-deg", frames.ELEVATION_RANGE),
                      ("--axial-deg", frames.AXIAL_RANGE)):
        value = getattr(args, name[2:].replace("-", "_"))
        deg.append(_finite(name, value, math.degrees(rng[0]), math.degrees(rng[1]), " deg"))
    # Near rest the plane of elevation also turns the humerus about its long axis (Pose Notes):
    # the axial limit applies to axial + w * plane.  Checked here too, to say it in degrees.
    w = max(0.0, 1.0 - math.radians(deg[1]) / frames.AXIAL_COUPLING_ELEVATION)
    eff, (lo, hi) = deg[2] + w * deg[0], (math.degrees(a) for a in frames.AXIAL_RANGE)
    if not lo - 1e-9 <= eff <= hi + 1e-9:
        raise InputError(f"pose (plane {deg[0]:g} deg, elevation {deg[1]:g} deg, axial {deg[2]:g} deg) turns the "
                         f"humerus {eff:g} deg about its long axis (axial + {w:.2f} x plane below "
                         f"{math.degrees(frames.AXIAL_COUPLING_ELEVATION):g} deg elevation); allowed {lo:g}..{hi:g} "
                         "deg.")
    return frames.Pose.from_degrees(*deg)


def _add_what_if_args(p: argparse.ArgumentParser, hand_load: bool = True) -> None:
    g = p.add_argument_group("what-ifs")
    g.add_argument("--disable", default="", metavar="IDS", help="segments that cannot act, e.g. SSP1,SSP2 (a tear)")
    g.add_argument("--no-labrum", action="store_true", help="remove the labrum")
    g.add_argument("--glenoid-version-deg", type=float, default=0.0, metavar="DEG", help="+ = anteversion")
    if hand_load:
        g.add_argument("--hand-load-N", type=float, default=0.0, metavar="N", help="weight in the hand, N")


def _articular(args: argparse.Namespace):
    from .contact.articular import ArticularParameters

    version = _finite("--glenoid-version-deg", args.glenoid_version_deg, -MAX_GLENOID_TURN_DEG,
                      MAX_GLENOID_TURN_DEG, " deg")
    return ArticularParameters(labrum=not args.no_labrum, version_rad=math.radians(version))


def _hand_load(args: argparse.Namespace) -> float:
    return _finite("--hand-load-N", args.hand_load_N, 0.0, math.inf, " N")


def _add_load_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("load (default: arm weight, 35 N at 0.3 m, 2:1 rhythm)")
    x = g.add_mutually_exclusive_group()
    x.add_argument("--force-N", metavar="FX,FY,FZ", type=_vec, help="force on the humerus, N (needs --point-m)")
    x.add_argument("--torque-Nm", metavar="TX,TY,TZ", type=_vec, help="pure torque on the humerus, N m")
    g.add_argument("--point-m", metavar="X,Y,Z", type=_vec, help="point of the force in the humerus frame, m")
    g.add_argument("--frame", choices=["thorax", "joint"], default="thorax",
                   help="frame of --force-N/--torque-Nm (thorax: gravity down, 2:1 rhythm applied)")
    g.add_argument("--hand-load-N", metavar="N", type=float, default=0.0,
                   help="weight in the hand, N (with the default arm-weight load only)")
    g.add_argument("--disable", metavar="IDS", default="", help="segments that cannot act, e.g. SSP1,SSP2")


def _load_from_args(args: argparse.Namespace, pose):
    from .anatomy.frames import thorax_to_joint
    from .forces import loads

    hand = _hand_load(args)
    if hand and (args.torque_Nm is not None or args.force_N is not None):
        raise InputError("--hand-load-N goes with the default arm-weight load; it cannot be combined with "
                         "--torque-Nm or --force-N (add the hand weight to --force-N instead).")
    if args.point_m is not None and args.force_N is None:
        raise InputError("--point-m gives the point of --force-N; it was given without --force-N.")
    joint = args.frame == "joint"
    if args.torque_Nm is not None:
        t = args.torque_Nm if joint else thorax_to_joint(args.torque_Nm, pose.elevation)
        return loads.torque(t, label=f"torque {args.torque_Nm.tolist()} N m ({args.frame})")
    if args.force_N is not None:
        if args.point_m is None:
            raise InputError("--force-N needs --point-m X,Y,Z (the point of the force in the humerus frame, m).")
        if joint:
            return loads.force_at(args.force_N, args.point_m, label="force (joint frame)")
        return loads.thorax_load(args.force_N, args.point_m, pose, label="force (thorax frame)")
    return loads.arm_weight(pose, hand_load_N=hand)


def _add_method_args(p: argparse.ArgumentParser, method_help: str | None = None) -> None:
    from .forces import METHODS
    from .forces.stability import CRITERIA

    p.add_argument("--method", choices=METHODS, default="asfe", help=method_help)
    p.add_argument("--stability", choices=CRITERIA, default="none", help="stability criterion of the forces")


def _print_json(rep: dict) -> None:
    print(_json.dumps(rep))


def _pose_deg(pose) -> dict:
    return dict(zip(("plane_of_elevation", "elevation", "axial_rotation"), pose.degrees))


# -- commands -----------------------------------------------------------------

def cmd_anatomy(args: argparse.Namespace) -> int:
    from .report import print_anatomy

    t0 = time.perf_counter()
    rep = _anatomy(args).to_dict()
    rep["wall_time_s"] = time.perf_counter() - t0
    _print_json(rep) if args.json else print_anatomy(rep)
    return 0


def cmd_paths(args: argparse.Namespace) -> int:
    from .report import print_paths
    from .wrapping import wrap

    a = _anatomy(args)
    pose = _pose(args)
    t0 = time.perf_counter()
    rep = wrap(a, pose, muscles=args.muscles).to_dict()
    rep["wall_time_s"] = time.perf_counter() - t0
    _print_json(rep) if args.json else print_paths(rep)
    return 0


def _forces_for(args, a, pose):
    """(ForceSolution, Load, MusclePaths) at the pose: solved with --method, or given by --forces-json."""
    from .forces import ForceProblem, given_solution, read_forces_json, solve_forces
    from .wrapping import wrap

    forces_json = getattr(args, "forces_json", None)
    if forces_json and args.disable:
        raise InputError("--disable cannot be combined with --forces-json: the forces are given as they are "
                         "(leave the disabled segments out of the file instead).")
    load = _load_from_args(args, pose)
    paths = wrap(a, pose)
    problem = ForceProblem.from_paths(a, paths, load, disable=args.disable)
    if forces_json:
        return given_solution(problem, read_forces_json(forces_json, problem.ids)), load, paths
    return solve_forces(problem, args.method, args.stability), load, paths


def cmd_forces(args: argparse.Namespace) -> int:
    from .report import print_forces

    t0 = time.perf_counter()
    a = _anatomy(args)
    pose = _pose(args)
    sol, load, _ = _forces_for(args, a, pose)
    rep = sol.to_dict()
    rep.update(pose_deg=_pose_deg(pose), load=load.label, stability_requested=args.stability,
               wall_time_s=time.perf_counter() - t0)
    _print_json(rep) if args.json else print_forces(rep)
    return 0


def cmd_equilibrium(args: argparse.Namespace) -> int:
    from .contact.articular import ArticularParameters
    from .contact.equilibrium import MuscleMomentModel, solve_equilibrium, solve_equilibrium_free
    from .contact.plant import build_plant
    from .report import print_equilibrium

    t0 = time.perf_counter()
    a = _anatomy(args)
    pose = _pose(args)
    sol, load, paths = _forces_for(args, a, pose)
    cp = build_plant(a, ArticularParameters(labrum=not args.no_labrum))
    if args.free_rotations:
        eq = solve_equilibrium_free(cp, pose.R_JH, MuscleMomentModel.from_solution(paths, sol, load, pose))
    else:
        eq = solve_equilibrium(cp, pose.R_JH, sol.joint_reaction_J_N)
    rep = eq.to_dict()
    rep.update(force_method=sol.method, force_status=sol.status, joint_reaction_N=sol.joint_reaction_J_N,
               load=load.label, pose_deg=_pose_deg(pose), wall_time_s=time.perf_counter() - t0)
    _print_json(rep) if args.json else print_equilibrium(rep)
    return 0


def cmd_stability_ratios(args: argparse.Namespace) -> int:
    from ._checks import positive_int
    from .contact.articular import ArticularParameters
    from .contact.plant import build_plant
    from .contact.stability import stability_ratios
    from .report import print_stability_ratios

    t0 = time.perf_counter()
    processes = positive_int("--processes", args.processes)
    compression = _finite("--compression-N", args.compression_N, 1e-9, math.inf, " N")
    a = _anatomy(args)
    cp = build_plant(a, ArticularParameters(labrum=not args.no_labrum))
    r = stability_ratios(cp, compression, method=args.method, processes=processes)
    rep = r.to_dict()
    rep.update(labrum=not args.no_labrum, wall_time_s=time.perf_counter() - t0)
    _print_json(rep) if args.json else print_stability_ratios(rep)
    return 0


def _elevations(args: argparse.Namespace) -> np.ndarray:
    from .studies import MAX_ELEVATION_RAD, MAX_POSES

    lo, hi, step = args.elevations_deg
    top = math.degrees(MAX_ELEVATION_RAD)
    if not (all(math.isfinite(v) for v in (lo, hi, step)) and step > 0 and 0 <= lo <= hi <= top):
        raise InputError(f"--elevations-deg needs 0 <= FROM <= TO <= {top:g} and STEP > 0 (deg), "
                         f"given {lo:g} {hi:g} {step:g}.")
    n = math.floor((hi - lo) / step + 1e-9) + 1
    if n > MAX_POSES:
        raise InputError(f"--elevations-deg {lo:g} {hi:g} {step:g} gives {n} poses; a study takes at most "
                         f"{MAX_POSES} (use a larger STEP).")
    return np.radians(lo + step * np.arange(n))


def cmd_elevation(args: argparse.Namespace) -> int:
    from ._checks import id_list, positive_int
    from ._outputs import check_out_dir
    from .report import print_elevation
    from .studies import elevation_study

    out = check_out_dir(args.out, "--out")  # before any work
    processes = positive_int("--processes", args.processes)
    elev = _elevations(args)
    params = _articular(args)
    hand = _hand_load(args)
    margin = _finite("--stability-margin", args.stability_margin, 1e-9, 1.0)
    mass = _finite("--body-mass-kg", args.body_mass_kg, 1e-9, math.inf, " kg")
    a = _anatomy(args)
    st = elevation_study(a, elev, id_list("--methods", args.methods), hand_load_N=hand,
                         disable=id_list("--disable", args.disable), articular=params, body_mass_kg=mass,
                         stability=args.stability, stability_margin=margin,
                         stability_compressions_N=args.stability_compressions_N, processes=processes,
                         cache=not args.no_cache)
    files = st.write(out, figures=True)
    if args.json:
        _print_json({"files": [str(f) for f in files], "timings_s": dict(st.timings_s),
                     "parameters": dict(st.parameters)})
    elif not args.quiet:
        print_elevation(st, files, out)
    return 0


def cmd_view(args: argparse.Namespace) -> int:
    from pathlib import Path

    from ._checks import id_list
    from .report import print_view
    from .studies.scene import screenshot, show, solve_pose

    elevation = _finite("--elevation-deg", args.elevation_deg, 0.0, 120.0, " deg")
    params = _articular(args)
    hand = _hand_load(args)
    a = _anatomy(args)
    scene = solve_pose(a, math.radians(elevation), args.method, hand_load_N=hand,
                       disable=id_list("--disable", args.disable), articular=params)
    mc = show(scene, port=args.port)
    print_view(scene, mc.web_url())
    if args.screenshot:
        png = screenshot(mc.web_url(), Path(args.screenshot))
        print(f"screenshot: {png}", flush=True)
        if args.duration is None:
            return 0
    if args.duration is None:
        print("serving; Ctrl-C to stop", flush=True)
        try:
            while True:
                time.sleep(3600)
        except KeyboardInterrupt:  # the normal way to stop serving
            return 0
    time.sleep(max(0.0, _finite("--duration", args.duration, 0.0)))
    return 0


BENCHES = ("wrapping", "forces", "contact", "study")


def cmd_bench(args: argparse.Namespace) -> int:
    from ._checks import positive_int

    if args.stage == "wrapping":
        from .wrapping.bench import bench_wrapping

        rep = bench_wrapping(n_poses=positive_int("--poses", args.poses))
    elif args.stage == "forces":
        from .forces.bench import bench_forces

        rep = bench_forces()
    elif args.stage == "contact":
        from .contact.bench import bench_contact

        rep = bench_contact()
    else:
        from .studies.bench import bench_study

        rep = bench_study()
    if args.json:
        _print_json(rep)
    else:
        print(f"bench {args.stage}:")
        for k, v in rep.items():
            print(f"  {k:36} {v:.4g}" if isinstance(v, float) else f"  {k:36} {v}")
    return 0


# -- parser ---------------------------------------------------------------------

def build_parser() -> argparse.ArgumentParser:
    from .contact.stability import DEFAULT_COMPRESSION_N
    from .forces import METHODS
    from .studies import (
        DEFAULT_BODY_MASS_KG, DEFAULT_PROCESSES, DEFAULT_STABILITY_MARGIN, STABILITY_COMPRESSIONS_N,
    )
    from .studies.elevation import STABILITY_CHOICES

    ap = _Parser(prog="shoulder-drake", description="Glenohumeral joint biomechanics on Drake.")
    sub = ap.add_subparsers(dest="command", required=True, parser_class=_Parser)

    def command(name: str, help: str, func, json: bool = True) -> argparse.ArgumentParser:
        p = sub.add_parser(name, help=help, description=help)
        _add_common(p)
        if json:
            p.add_argument("--json", action="store_true", help="print JSON (strict: non-finite numbers are null)")
        p.set_defaults(func=func)
        return p

    p = command("anatomy", "print the anatomy: muscles, head sphere, registration, glenoid", cmd_anatomy)
    _add_anatomy_args(p)

    p = command("paths", "wrapped muscle paths, lengths and moment arms at one pose", cmd_paths)
    _add_pose_args(p)
    p.add_argument("--muscles", metavar="IDS", help="comma-separated segment ids (default all)")
    _add_anatomy_args(p)

    p = command("forces", "muscle forces by ASFE or a QP criterion at one pose and load", cmd_forces)
    _add_method_args(p)
    _add_pose_args(p)
    _add_load_args(p)
    _add_anatomy_args(p)

    p = command("equilibrium", "static equilibrium of the humeral head under muscle forces and a load",
                cmd_equilibrium)
    _add_method_args(p, "force method (not used with --forces-json)")
    p.add_argument("--forces-json", metavar="FILE", help="muscle forces: JSON {id: N} or a `forces --json` output")
    p.add_argument("--no-labrum", action="store_true", help="remove the labrum")
    p.add_argument("--free-rotations", action="store_true",
                   help="let the humerus rotate too (muscle lines re-aim as it turns)")
    _add_pose_args(p)
    _add_load_args(p)
    _add_anatomy_args(p)

    p = command("stability-ratios", "concavity-compression stability ratios in eight directions",
                cmd_stability_ratios)
    p.add_argument("--compression-N", metavar="N", type=float, default=DEFAULT_COMPRESSION_N)
    p.add_argument("--no-labrum", action="store_true", help="remove the labrum")
    p.add_argument("--method", choices=["displacement", "force"], default="displacement")
    p.add_argument("--processes", type=int, default=DEFAULT_PROCESSES, metavar="N")
    _add_anatomy_args(p)

    p = command("elevation", "integrated study: forces, stability and head translation through elevation",
                cmd_elevation)
    p.add_argument("--out", metavar="DIR", required=True, help="output folder (CSV, JSON, PNG)")
    p.add_argument("--methods", default=",".join(METHODS), metavar="M1,M2",
                   help=f"force methods, of {list(METHODS)} (default all)")
    p.add_argument("--elevations-deg", nargs=3, type=float, default=MAIN_JOB_ELEVATIONS_DEG,
                   metavar=("FROM", "TO", "STEP"), help="elevations, deg (default %(default)s)")
    _add_what_if_args(p)
    p.add_argument("--body-mass-kg", type=float, default=DEFAULT_BODY_MASS_KG, metavar="KG")
    p.add_argument("--stability", choices=STABILITY_CHOICES, default="ratio",
                   help="ratio: enforce the contact model's stability ratios; none: judge only")
    p.add_argument("--stability-margin", type=float, default=DEFAULT_STABILITY_MARGIN, metavar="F",
                   help="fraction of the computed stability ratio enforced (0 < F <= 1; default %(default)s)")
    p.add_argument("--stability-compressions-N", metavar="C1,C2", type=_numbers, default=None,
                   help="compressions at which the limits are computed, N, used as given (e.g. 50: the thesis's "
                        f"fixed 50 N limits); default {','.join(f'{c:g}' for c in STABILITY_COMPRESSIONS_N)}, "
                        "extended as needed")
    p.add_argument("--processes", type=int, default=DEFAULT_PROCESSES, metavar="N")
    p.add_argument("--no-cache", action="store_true", help="recompute the stability table instead of reusing it")
    _add_anatomy_args(p)

    p = command("view", "3-D Meshcat view of one pose: bones, muscle forces, contact pressure", cmd_view, json=False)
    p.add_argument("--method", choices=METHODS, default="asfe",
                   help="force method (with the contact model's stability limits, as in the study)")
    p.add_argument("--elevation-deg", metavar="DEG", type=float, default=45.0, help="GH elevation, scapular plane")
    _add_what_if_args(p)
    p.add_argument("--port", type=int, default=None, metavar="P", help="server port (default: first free from 7000)")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="serve for S seconds (default: until Ctrl-C)")
    p.add_argument("--screenshot", metavar="PNG", help="save a headless-Chromium screenshot of the page")
    _add_anatomy_args(p)

    p = command("bench", "measure a stage's speed targets", cmd_bench)
    p.add_argument("stage", choices=BENCHES)
    p.add_argument("--poses", type=int, default=100, metavar="N", help="poses in the sweep (wrapping)")
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    _log.configure(-1 if args.quiet else (1 if args.verbose else 0))
    try:
        return int(args.func(args))
    except ShoulderDrakeError as exc:
        print(f"shoulder-drake {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"shoulder-drake {args.command}: interrupted", file=sys.stderr)
        # Workers are gone and outputs were never moved in; leave at once rather than wait
        # for exit hooks (pool threads, Drake) that a Ctrl-C user should not sit through.
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(130)
    except BrokenPipeError:  # output piped into `head` and the like
        sys.stderr.close()
        return 0


if __name__ == "__main__":
    raise SystemExit(main())
