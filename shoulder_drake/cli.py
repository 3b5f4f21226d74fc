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

from . import _log
from ._cli_export import add_export_opensim, add_vtk_arg, check_vtk, vtk_equilibrium, vtk_paths, vtk_study
from ._cli_args import (
    _add_anatomy_args, _add_common, _add_load_args, _add_method_args, _add_pose_args, _add_what_if_args, _anatomy,
    _articular, _articular_of, _elevations, _finite, _hand_load, _load_from_args, _numbers, _Parser, _pose,
    _pose_deg, _print_json,
)
from .errors import InputError, ShoulderDrakeError

#: The main job's elevations (README Quick start): 0-80 deg in 10 deg steps.
MAIN_JOB_ELEVATIONS_DEG = (0.0, 80.0, 10.0)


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

    check_vtk(args)
    a = _anatomy(args)
    pose = _pose(args)
    t0 = time.perf_counter()
    from ._muscle_names import expand_muscle_names

    muscles = expand_muscle_names("--muscles", args.muscles, a.muscles) if args.muscles else None
    paths = wrap(a, pose, muscles=muscles)
    vtk_paths(args, a, paths)
    rep = paths.to_dict()
    rep["wall_time_s"] = time.perf_counter() - t0
    _print_json(rep) if args.json else print_paths(rep)
    return 0


def _forces_for(args, a, pose):
    """(ForceSolution, Load, MusclePaths) at the pose: solved with --method, or given by --forces-json."""
    from .forces import ForceProblem, given_solution, read_forces_json, solve_forces
    from .wrapping import WrapOptions, wrap

    forces_json = getattr(args, "forces_json", None)
    if forces_json and args.disable:
        raise InputError("--disable cannot be combined with --forces-json: the forces are given as they are "
                         "(leave the disabled segments out of the file instead).")
    load = _load_from_args(args, pose)
    paths = wrap(a, pose, options=WrapOptions(articular=_articular_of(args)))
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
    from .contact.equilibrium import MuscleMomentModel, solve_equilibrium, solve_equilibrium_free
    from .contact.plant import build_plant
    from .report import print_equilibrium

    t0 = time.perf_counter()
    check_vtk(args)
    a = _anatomy(args)
    pose = _pose(args)
    sol, load, paths = _forces_for(args, a, pose)
    cp = build_plant(a, _articular_of(args))
    if args.free_rotations:
        eq = solve_equilibrium_free(cp, pose.R_JH, MuscleMomentModel.from_solution(paths, sol, load, pose))
    else:
        eq = solve_equilibrium(cp, pose.R_JH, sol.joint_reaction_J_N)
    vtk_equilibrium(args, a, paths, sol, eq, cp)
    rep = eq.to_dict()
    rep.update(force_method=sol.method, force_status=sol.status, joint_reaction_N=sol.joint_reaction_J_N,
               load=load.label, pose_deg=_pose_deg(pose), wall_time_s=time.perf_counter() - t0)
    _print_json(rep) if args.json else print_equilibrium(rep)
    return 0


def cmd_stability_ratios(args: argparse.Namespace) -> int:
    from ._checks import positive_int
    from .contact.plant import build_plant
    from .contact.stability import stability_ratios
    from .report import print_stability_ratios

    t0 = time.perf_counter()
    processes = positive_int("--processes", args.processes)
    compression = _finite("--compression-N", args.compression_N, 1e-9, math.inf, " N")
    a = _anatomy(args)
    cp = build_plant(a, _articular_of(args))
    r = stability_ratios(cp, compression, method=args.method, processes=processes)
    rep = r.to_dict()
    rep.update(labrum=not args.no_labrum, wall_time_s=time.perf_counter() - t0)
    _print_json(rep) if args.json else print_stability_ratios(rep)
    return 0


def cmd_elevation(args: argparse.Namespace) -> int:
    from ._checks import id_list, positive_int
    from ._outputs import check_out_dir
    from .report import print_elevation
    from .studies import elevation_study

    out = check_out_dir(args.out, "--out")  # before any work
    check_vtk(args)
    processes = positive_int("--processes", args.processes)
    elev = _elevations(args)
    params = _articular(args)
    hand = _hand_load(args)
    margin = _finite("--stability-margin", args.stability_margin, 1e-9, 1.0)
    from .studies.elevation import MASS_RANGE_KG

    mass = _finite("--body-mass-kg", args.body_mass_kg, *MASS_RANGE_KG, " kg")
    a = _anatomy(args)
    st = elevation_study(a, elev, id_list("--methods", args.methods), hand_load_N=hand,
                         disable=id_list("--disable", args.disable), articular=params, body_mass_kg=mass,
                         stability=args.stability, stability_margin=margin,
                         stability_compressions_N=args.stability_compressions_N, processes=processes,
                         cache=not args.no_cache)
    files = st.write(out, figures=True, processes=processes)
    vtk_study(args, a, st)
    if args.json:
        _print_json({"files": [str(f) for f in files], "timings_s": dict(st.timings_s),
                     "parameters": dict(st.parameters)})
    elif not args.quiet:
        print_elevation(st, files, out)
    return 0


def cmd_view(args: argparse.Namespace) -> int:
    from pathlib import Path

    from ._checks import id_list
    from .studies import MAX_ELEVATION_RAD
    from .studies.scene import screenshot, show, solve_scene
    from .studies.scene_page import print_view

    elevation = _finite("--elevation-deg", args.elevation_deg, 0.0, math.degrees(MAX_ELEVATION_RAD), " deg")
    if args.port is not None and not 0 <= args.port <= 65535:
        raise InputError(f"--port must be a TCP port in 0..65535 (0: any free one), given {args.port}.")
    elevations = _elevations(args)
    params = _articular(args)
    hand = _hand_load(args)
    a = _anatomy(args)
    scene = solve_scene(a, elevations, args.method, start_rad=math.radians(elevation), hand_load_N=hand,
                        disable=id_list("--disable", args.disable), articular=params)
    view = show(scene, port=args.port)
    page = view.serve_page()
    print_view(view, page)
    if args.screenshot:
        png = screenshot(page, Path(args.screenshot))
        if not args.quiet:
            print(f"screenshot: {png}", flush=True)
        if args.duration is None:
            return 0
    deadline = None if args.duration is None else time.monotonic() + max(0.0, _finite("--duration", args.duration,
                                                                                           0.0))
    if deadline is None and not args.quiet:
        print("serving; Ctrl-C to stop", flush=True)
    try:
        while deadline is None or time.monotonic() < deadline:
            view.poll()  # the elevation slider: redraw the pose it names
            time.sleep(0.1)
    except KeyboardInterrupt:  # the normal way to stop serving
        return 0
    return 0


def cmd_export_sdf(args: argparse.Namespace) -> int:
    from dataclasses import asdict

    from ._outputs import atomic_outputs, check_out_dir
    from .anatomy.sdf_model import MODEL_FILE, model_package

    out = check_out_dir(args.out, "--out")  # before any work
    params = _articular(args)
    a = _anatomy(args)
    model = model_package(a, params)
    with atomic_outputs(out) as tmp:
        model.write(tmp)
    files = [out / rel for rel in model.files]
    if args.json:
        _print_json({"model": str(out / MODEL_FILE), "files": [str(f) for f in files], "anatomy": a.identifier,
                     "articular": asdict(model.articular.params), "package_key": model.key})
    elif not args.quiet:
        print(f"model package of anatomy {a.identifier} in {out} ({len(files)} files); load {out / MODEL_FILE} "
              f"with any Drake Parser")
    return 0


BENCHES = ("wrapping", "forces", "contact", "study", "sweep")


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
    elif args.stage == "sweep":
        from ._cli_sweep import bench_report

        rep = bench_report(args)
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
    from .contact.stability import DEFAULT_METHOD as DEFAULT_RATIO_METHOD
    from .contact.stability import METHODS as RATIO_METHODS
    from .forces import DEFAULT_METHOD, METHODS
    from .studies.scene import DEFAULT_VIEW_ELEVATION_RAD, DEFAULT_VIEW_ELEVATIONS_RAD

    v = [round(math.degrees(x), 9) for x in DEFAULT_VIEW_ELEVATIONS_RAD]
    VIEW_ELEVATIONS_DEG = (v[0], v[-1], v[1] - v[0])  # FROM TO STEP of the view's slider
    from .wrapping.bench import DEFAULT_POSES
    from .studies import (
        DEFAULT_BODY_MASS_KG, DEFAULT_PROCESSES, DEFAULT_STABILITY_MARGIN, STABILITY_COMPRESSIONS_N,
    )
    from .studies.elevation import DEFAULT_STABILITY as STUDY_STABILITY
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
    p.add_argument("--muscles", metavar="IDS", help="comma-separated segment ids or muscle names (default all)")
    add_vtk_arg(p)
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
    add_vtk_arg(p)
    _add_pose_args(p)
    _add_load_args(p)
    _add_anatomy_args(p)

    p = command("stability-ratios", "concavity-compression stability ratios in eight directions",
                cmd_stability_ratios)
    p.add_argument("--compression-N", metavar="N", type=float, default=DEFAULT_COMPRESSION_N)
    p.add_argument("--no-labrum", action="store_true", help="remove the labrum")
    p.add_argument("--method", choices=RATIO_METHODS, default=DEFAULT_RATIO_METHOD)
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
    p.add_argument("--stability", choices=STABILITY_CHOICES, default=STUDY_STABILITY,
                   help="ratio: enforce the contact model's stability ratios; none: judge only")
    p.add_argument("--stability-margin", type=float, default=DEFAULT_STABILITY_MARGIN, metavar="F",
                   help="fraction of the computed stability ratio enforced (0 < F <= 1; default %(default)s)")
    p.add_argument("--stability-compressions-N", metavar="C1,C2", type=_numbers, default=None,
                   help="compressions at which the limits are computed, N, used as given (e.g. 50: the thesis's "
                        f"fixed 50 N limits); default {','.join(f'{c:g}' for c in STABILITY_COMPRESSIONS_N)}, "
                        "extended as needed")
    p.add_argument("--processes", type=int, default=DEFAULT_PROCESSES, metavar="N")
    p.add_argument("--no-cache", action="store_true", help="recompute the stability table instead of reusing it")
    add_vtk_arg(p)
    _add_anatomy_args(p)

    p = command("view", "3-D Meshcat view of one pose: bones, muscle forces, contact pressure", cmd_view, json=False)
    p.add_argument("--method", choices=METHODS, default=DEFAULT_METHOD,
                   help="force method (with the contact model's stability limits, as in the study)")
    p.add_argument("--elevation-deg", metavar="DEG", type=float, default=math.degrees(DEFAULT_VIEW_ELEVATION_RAD),
                   help="GH elevation the view opens at, scapular plane")
    p.add_argument("--elevations-deg", nargs=3, type=float, metavar=("FROM", "TO", "STEP"),
                   default=VIEW_ELEVATIONS_DEG,
                   help="the poses of the elevation slider, deg (default %(default)s)")
    _add_what_if_args(p)
    p.add_argument("--port", type=int, default=None, metavar="P", help="server port (default: first free from 7000)")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="serve for S seconds (default: until Ctrl-C)")
    p.add_argument("--screenshot", metavar="PNG", help="save a headless-Chromium screenshot of the page")
    _add_anatomy_args(p)

    p = command("export-sdf", "write the SDFormat model package (bones, meshes, hydroelastic joint) for Drake",
                cmd_export_sdf)
    p.add_argument("--out", metavar="DIR", required=True, help="output folder (package.xml, shoulder.sdf, meshes/)")
    g = p.add_argument_group("what-ifs")
    g.add_argument("--no-labrum", action="store_true", help="remove the labrum")
    g.add_argument("--glenoid-version-deg", type=float, default=0.0, metavar="DEG", help="+ = anteversion")
    _add_anatomy_args(p)

    add_export_opensim(command, DEFAULT_METHOD)

    p = command("bench", "measure a stage's speed targets", cmd_bench)
    p.add_argument("stage", choices=BENCHES)
    p.add_argument("--poses", type=int, default=DEFAULT_POSES, metavar="N", help="poses in the sweep (wrapping)")
    from ._cli_sweep import add_bench_args, add_sweep_command

    add_bench_args(p)
    add_sweep_command(command)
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


def run() -> None:
    """The console script (and ``python -m shoulder_drake.cli``): :func:`main`, then a hard exit.

    A finished command has written and moved in its outputs and joined its
    workers; the exit hooks run as usual, and then the process ends without
    freeing its objects and modules one by one (Drake's plant and scene
    graph, numba's compiled code): that teardown took 0.6-0.7 s of a 7 s
    main job.  An exception from the command (a bug) still ends the normal
    way, with its traceback.
    """
    code = main()
    import atexit
    import logging

    getattr(atexit, "_run_exitfuncs", lambda: None)()
    logging.shutdown()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a closed pipe or stream: nothing more can reach it
            pass
    os._exit(code)


if __name__ == "__main__":
    run()
