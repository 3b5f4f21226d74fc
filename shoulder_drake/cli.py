"""Command line: ``shoulder-drake <command>``.  Thin: all work is in the package.

Degrees appear only here (``--elevation-deg``); everything below is SI.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Sequence

import numpy as np

from .errors import InputError, ShoulderDrakeError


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
        return [float(s) for s in text.split(",") if s.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, given {text!r}") from None


def _add_what_if_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("what-ifs")
    g.add_argument("--disable", default="", metavar="IDS", help="segments that cannot act, e.g. SSP1,SSP2 (a tear)")
    g.add_argument("--no-labrum", action="store_true", help="remove the labrum")
    g.add_argument("--glenoid-version-deg", type=float, default=0.0, metavar="DEG", help="+ = anteversion")
    g.add_argument("--hand-load-N", type=float, default=0.0, metavar="N", help="weight in the hand, N")


def _articular(args: argparse.Namespace):
    from .contact.articular import ArticularParameters

    return ArticularParameters(labrum=not args.no_labrum, version_rad=float(np.radians(args.glenoid_version_deg)))


def _add_anatomy_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("anatomy (default: the packaged thesis model)")
    g.add_argument("--humerus-mesh", metavar="PATH", help="humerus mesh in metres, OpenSim axes")
    g.add_argument("--scapula-mesh", metavar="PATH", help="scapula mesh in metres, OpenSim axes")
    g.add_argument("--muscle-table", metavar="CSV", help="muscle table in the packaged CSV schema")
    g.add_argument("--scapula-joint-center-m", metavar="X,Y,Z", type=_vec,
                   help="glenohumeral centre in the scapula mesh frame, m")


def _anatomy(args: argparse.Namespace):
    from .anatomy import load_anatomy

    return load_anatomy(args.humerus_mesh, args.scapula_mesh, args.muscle_table,
                        scapula_joint_center=args.scapula_joint_center_m)


def _l(a: np.ndarray) -> list[float]:
    return [float(x) for x in np.asarray(a).ravel()]


def _print_json(rep: dict) -> None:
    json.dump(rep, sys.stdout, indent=1)
    print()


def anatomy_report(a) -> dict:
    """JSON-ready summary of an anatomy (the ``anatomy --json`` schema)."""
    from . import __version__

    reg, g = a.registration, a.glenoid
    return {
        "version": __version__,
        "anatomy": a.identifier,
        "head_center_m": _l(a.head_center_m),
        "head_radius_m": a.head_radius_m,
        "humerus_length_m": reg.humerus_length_m,
        "registration": {
            "humerus_rms_m": reg.humerus_rms_m, "scapula_rms_m": reg.scapula_rms_m, "scale": reg.scale,
            "humerus_axis_tilt_rad": reg.humerus_axis_tilt_rad,
            "points": [{"id": r.id, "kind": r.kind, "body": r.body, "distance_m": r.distance_m}
                       for r in reg.residuals],
        },
        "glenoid": {
            "center_m": _l(g.center_m), "normal": _l(g.normal), "superior": _l(g.superior),
            "anterior": _l(g.anterior), "height_m": g.height_m, "width_m": g.width_m,
            "bone_center_m": _l(g.bone_center_m), "mesh_center_m": _l(g.mesh_center_m),
            "mesh_offset_m": g.mesh_offset_m, "clearance_m": g.clearance_m,
            "version_rad": g.version_rad, "inclination_rad": g.inclination_rad,
            "rim_outline_m": [_l(p) for p in g.rim_outline_m],
        },
        "muscles": [
            {"id": m.id, "name": m.name, "muscle": m.muscle, "group": m.group, "pcsa_m2": m.pcsa_m2,
             "fmax_N": m.fmax_N, "origin_m": _l(m.p_J_origin), "insertion_m": _l(m.p_H_insertion),
             "origin_body": m.origin_body, "insertion_body": m.insertion_body,
             "snap_distance_m": m.snap_distance_m, "origin_snap_m": m.origin_snap_m,
             "insertion_snap_m": m.insertion_snap_m, "initial_direction": _l(m.initial_direction)}
            for m in a.muscles
        ],
    }


def _print_anatomy(rep: dict) -> None:
    reg, g = rep["registration"], rep["glenoid"]
    print(f"anatomy {rep['anatomy']} (shoulder_drake {rep['version']})")
    print(f"head centre (J) {np.round(np.array(rep['head_center_m']) * 1e3, 2).tolist()} mm, "
          f"radius {rep['head_radius_m'] * 1e3:.2f} mm; humerus length {rep['humerus_length_m'] * 1e3:.1f} mm")
    print(f"registration: scale {reg['scale']:.4f}, humerus RMS {reg['humerus_rms_m'] * 1e3:.2f} mm, "
          f"scapula RMS {reg['scapula_rms_m'] * 1e3:.2f} mm, long-axis tilt "
          f"{np.degrees(reg['humerus_axis_tilt_rad']):.2f} deg")
    print(f"glenoid: height {g['height_m'] * 1e3:.1f} mm, width {g['width_m'] * 1e3:.1f} mm, normal "
          f"{np.round(g['normal'], 3).tolist()}, version {np.degrees(g['version_rad']):+.1f} deg, inclination "
          f"{np.degrees(g['inclination_rad']):+.1f} deg; bony glenoid {g['mesh_offset_m'] * 1e3:.1f} mm from the "
          f"head centre, articular centre {np.round(np.array(g['center_m']) * 1e3, 1).tolist()} mm")
    print()
    print(f"{'id':6} {'group':12} {'PCSA mm2':>8} {'Fmax N':>7}  {'insertion (H) mm':>22} {'on':8} "
          f"{'origin (J) mm':>24} {'on':9} {'snap mm':>7}")
    for m in rep["muscles"]:
        ins = " ".join(f"{v * 1e3:7.1f}" for v in m["insertion_m"])
        org = " ".join(f"{v * 1e3:7.1f}" for v in m["origin_m"])
        print(f"{m['id']:6} {m['group']:12} {m['pcsa_m2'] * 1e6:8.0f} {m['fmax_N']:7.0f}  {ins} "
              f"{m['insertion_body']:8} {org} {m['origin_body']:9} {m['snap_distance_m'] * 1e3:7.2f}")
    print()
    print("registration residuals (table point to bone surface, before snapping):")
    for r in reg["points"]:
        print(f"  {r['id']:6} {r['kind']:9} {r['body']:8} {r['distance_m'] * 1e3:6.2f} mm")


def cmd_anatomy(args: argparse.Namespace) -> int:
    t0 = time.perf_counter()
    rep = anatomy_report(_anatomy(args))
    rep["wall_time_s"] = time.perf_counter() - t0
    if args.json:
        _print_json(rep)
    else:
        _print_anatomy(rep)
    return 0


def _add_pose_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("pose (ISB angles of the humerus relative to the scapula)")
    g.add_argument("--plane-deg", metavar="DEG", type=float, default=0.0,
                   help="plane of elevation, deg (0 = scapular plane, + anterior)")
    g.add_argument("--elevation-deg", metavar="DEG", type=float, default=0.0, help="elevation, deg")
    g.add_argument("--axial-deg", metavar="DEG", type=float, default=0.0,
                   help="axial rotation, deg (+ = internal)")


def _pose(args: argparse.Namespace):
    from .anatomy.frames import Pose

    return Pose.from_degrees(args.plane_deg, args.elevation_deg, args.axial_deg)


def paths_report(mp) -> dict:
    """JSON-ready summary of MusclePaths (the ``paths --json`` schema)."""
    return {
        "anatomy": mp.anatomy_id,
        "pose_deg": dict(zip(("plane_of_elevation", "elevation", "axial_rotation"), mp.pose.degrees)),
        "segments": [
            {"id": p.id, "length_m": p.length_m,
             "moment_arm_m": dict(zip(("elevation", "plane_of_elevation", "axial_rotation"),
                                      _l(p.moment_arms_m))),
             "line_of_action": _l(p.line_of_action), "exit_point_m": _l(p.exit_point_m),
             "contact_bodies": list(p.touches), "n_contact_nodes": len(p.contact_points),
             "min_clearance_m": p.min_clearance_m, "status": p.status, "iterations": p.iterations}
            for p in mp
        ],
        "warnings": list(mp.warnings),
        "wall_time_s": mp.wall_time_s,
    }


def cmd_paths(args: argparse.Namespace) -> int:
    from .wrapping import wrap

    a = _anatomy(args)
    pose = _pose(args)
    t0 = time.perf_counter()
    mp = wrap(a, pose, muscles=args.muscles)
    rep = paths_report(mp)
    rep["wall_time_s"] = time.perf_counter() - t0
    if args.json:
        _print_json(rep)
        return 0
    print(f"muscle paths at plane {args.plane_deg:g} deg, elevation {args.elevation_deg:g} deg, axial "
          f"{args.axial_deg:g} deg ({rep['anatomy']}); moment arms in mm on (elevation, plane, axial)")
    print(f"{'id':6} {'length mm':>9} {'MA elev':>8} {'MA plane':>8} {'MA axial':>8}  {'line of action':>22}  "
          f"{'touches':16} {'clear mm':>8} status")
    for s in rep["segments"]:
        ma = s["moment_arm_m"]
        loa = " ".join(f"{v:+.3f}" for v in s["line_of_action"])
        print(f"{s['id']:6} {s['length_m'] * 1e3:9.2f} {ma['elevation'] * 1e3:8.2f} "
              f"{ma['plane_of_elevation'] * 1e3:8.2f} {ma['axial_rotation'] * 1e3:8.2f}  {loa:>22}  "
              f"{','.join(s['contact_bodies']) or '-':16} {s['min_clearance_m'] * 1e3:8.3f} {s['status']}")
    for wmsg in rep["warnings"]:
        print(f"warning: {wmsg}")
    print(f"wall time {rep['wall_time_s']:.3f} s")
    return 0


def _load_from_args(args: argparse.Namespace, pose):
    from .forces import loads

    from .anatomy.frames import thorax_to_joint

    frame = getattr(args, "frame", "thorax")
    if args.torque_Nm is not None:
        t = args.torque_Nm if frame == "joint" else thorax_to_joint(args.torque_Nm, pose.elevation)
        load = loads.torque(t, label=f"torque {args.torque_Nm.tolist()} N m ({frame})")
    elif args.force_N is not None:
        if args.point_m is None:
            raise argparse.ArgumentTypeError("--force-N needs --point-m (humerus frame, m)")
        if frame == "joint":
            load = loads.force_at(args.force_N, args.point_m, label="force (joint frame)")
        else:
            load = loads.thorax_load(args.force_N, args.point_m, pose, label="force (thorax frame)")
    else:
        load = loads.arm_weight(pose, hand_load_N=args.hand_load_N)
    return load


def _add_method_args(p: argparse.ArgumentParser, method_help: str | None = None) -> None:
    from .forces import METHODS

    p.add_argument("--method", choices=METHODS, default="asfe", help=method_help)
    p.add_argument("--stability", choices=["none", "geometric", "ratio"], default="none")


def _add_load_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("load (default: arm weight, 35 N at 0.3 m, 2:1 rhythm)")
    x = g.add_mutually_exclusive_group()
    x.add_argument("--load", choices=["arm-weight"], default="arm-weight", help="named load")
    x.add_argument("--force-N", metavar="FX,FY,FZ", type=_vec, help="force on the humerus, N")
    x.add_argument("--torque-Nm", metavar="TX,TY,TZ", type=_vec, help="pure torque on the humerus, N m")
    g.add_argument("--point-m", metavar="X,Y,Z", type=_vec, help="point of the force in the humerus frame, m")
    g.add_argument("--frame", choices=["thorax", "joint"], default="thorax",
                   help="frame of --force-N/--torque-Nm (thorax: gravity down, 2:1 rhythm applied)")
    g.add_argument("--hand-load-N", metavar="N", type=float, default=0.0, help="weight in the hand, N")
    g.add_argument("--disable", metavar="IDS", default="", help="segments that cannot act, e.g. SSP1,SSP2")


def forces_report(sol) -> dict:
    """JSON-ready summary of a ForceSolution (the ``forces --json`` schema)."""
    return {
        "method": sol.method, "status": sol.status,
        "forces_N": dict(zip(sol.ids, _l(sol.forces_N))),
        "joint_reaction_N": {"J": _l(sol.joint_reaction_J), "compression": sol.compression_N,
                             "superior_shear": sol.superior_shear_N, "anterior_shear": sol.anterior_shear_N},
        "joint_reaction_magnitude_N": sol.joint_reaction_N,
        "stability_ratio": sol.stability_ratio, "stability_direction_deg": float(np.degrees(sol.stability_direction_rad)),
        "stability_limit": sol.stability_limit, "stable": sol.stable, "stability_criterion": sol.stability_criterion,
        "stability_enforced": sol.stability_enforced,
        "rotator_cuff_supplement_fraction": sol.rotator_cuff_supplement_fraction,
        "residual_moment_Nm": _l(sol.residual_moment_Nm), "external_moment_Nm": _l(sol.external_moment_Nm),
        "details": {k: (v if isinstance(v, (int, float, str, type(None))) else str(v)) for k, v in sol.details},
        "wall_time_s": sol.wall_time_s,
    }


def cmd_forces(args: argparse.Namespace) -> int:
    from .forces import ForceProblem, solve_forces
    from .wrapping import wrap

    t0 = time.perf_counter()
    a = _anatomy(args)
    pose = _pose(args)
    load = _load_from_args(args, pose)
    paths = wrap(a, pose)
    problem = ForceProblem.from_paths(a, paths, load, disable=args.disable)
    sol = solve_forces(problem, args.method, args.stability)
    rep = forces_report(sol)
    rep["pose_deg"] = dict(zip(("plane_of_elevation", "elevation", "axial_rotation"), pose.degrees))
    rep["load"] = load.label
    rep["wall_time_s"] = time.perf_counter() - t0
    if args.json:
        _print_json(rep)
        return 0
    print(f"{sol.method} ({args.stability} stability) at plane {args.plane_deg:g}, elevation {args.elevation_deg:g}, "
          f"axial {args.axial_deg:g} deg; load: {load.label}")
    print(f"status {sol.status}; joint reaction {sol.joint_reaction_N:.1f} N (compression {sol.compression_N:.1f} N, "
          f"superior {sol.superior_shear_N:+.1f} N, anterior {sol.anterior_shear_N:+.1f} N); stability ratio "
          f"{sol.stability_ratio:.3f} (limit {sol.stability_limit:.3f}, {'stable' if sol.stable else 'UNSTABLE'}); "
          f"cuff supplement {100 * sol.rotator_cuff_supplement_fraction:.1f} %")
    for mid, f in sorted(rep["forces_N"].items(), key=lambda kv: -kv[1]):
        if f > 0.05:
            print(f"  {mid:6} {f:8.1f} N")
    print(f"residual moment {np.linalg.norm(sol.residual_moment_Nm):.2e} N m; wall time {rep['wall_time_s']:.3f} s")
    return 0


def _solve_forces_for(args, a, pose):
    """(ForceSolution, Load, MusclePaths) for the equilibrium command: forces from --forces-json,
    or solved with --method."""
    from .forces import ForceProblem, solve_forces
    from .wrapping import wrap

    load = _load_from_args(args, pose)
    paths = wrap(a, pose)
    problem = ForceProblem.from_paths(a, paths, load, disable=args.disable)
    if args.forces_json:
        from pathlib import Path

        from .forces.results import make_solution

        try:
            data = json.loads(Path(args.forces_json).read_text())
        except (OSError, ValueError) as exc:
            raise InputError(f"--forces-json {args.forces_json!r} is not a readable JSON file: {exc}") from None
        forces = data.get("forces_N", data)
        unknown = [k for k in forces if k not in problem.ids]
        if unknown:
            raise InputError(f"--forces-json names unknown muscle ids {unknown}; known ids are {list(problem.ids)}.")
        F = np.array([float(forces.get(i, 0.0)) for i in problem.ids])
        return make_solution(problem, "given", "given", F, None, 0.0), load, paths
    return solve_forces(problem, args.method, args.stability), load, paths


def cmd_equilibrium(args: argparse.Namespace) -> int:
    from .contact.articular import ArticularParameters
    from .contact.equilibrium import solve_equilibrium
    from .contact.plant import build_plant

    t0 = time.perf_counter()
    a = _anatomy(args)
    pose = _pose(args)
    sol, load, paths = _solve_forces_for(args, a, pose)
    cp = build_plant(a, ArticularParameters(labrum=not args.no_labrum))
    if args.free_rotations:
        from .contact.equilibrium import MuscleMomentModel, solve_equilibrium_free

        eq = solve_equilibrium_free(cp, pose.R_JH, MuscleMomentModel.from_solution(paths, sol, load, pose))
    else:
        eq = solve_equilibrium(cp, pose.R_JH, sol.joint_reaction_J)
    rep = {
        "translation_mm": dict(zip(("superior", "anterior", "lateral"), eq.translation_mm)),
        "contact_force_N": eq.contact_force_N, "contact_area_mm2": eq.contact_area_m2 * 1e6,
        "mean_pressure_MPa": eq.mean_pressure_Pa * 1e-6, "peak_pressure_MPa": eq.peak_pressure_Pa * 1e-6,
        "center_of_pressure_m": _l(eq.center_of_pressure_J), "residual_N": eq.residual_N, "status": eq.status,
        "iterations": eq.iterations, "force_method": sol.method, "force_status": sol.status,
        "rotation_deg": _l(np.degrees(eq.rotation_rad)), "residual_moment_Nm": eq.residual_moment_Nm,
        "joint_reaction_N": _l(sol.joint_reaction_J), "load": load.label,
        "pose_deg": dict(zip(("plane_of_elevation", "elevation", "axial_rotation"), pose.degrees)),
        "wall_time_s": time.perf_counter() - t0,
    }
    if args.json:
        _print_json(rep)
        return 0
    tr = rep["translation_mm"]
    print(f"equilibrium ({eq.status}) under {sol.method} forces ({sol.status}), load {load.label}:")
    print(f"  head translation superior {tr['superior']:+.3f} mm, anterior {tr['anterior']:+.3f} mm, "
          f"lateral {tr['lateral']:+.3f} mm")
    print(f"  contact force {eq.contact_force_N:.1f} N over {rep['contact_area_mm2']:.1f} mm2, mean "
          f"{rep['mean_pressure_MPa']:.2f} MPa, peak {rep['peak_pressure_MPa']:.2f} MPa; residual {eq.residual_N:.3f} N")
    print(f"wall time {rep['wall_time_s']:.3f} s")
    return 0


def cmd_stability_ratios(args: argparse.Namespace) -> int:
    from .contact.articular import ArticularParameters
    from .contact.plant import build_plant
    from .contact.stability import stability_ratios

    t0 = time.perf_counter()
    a = _anatomy(args)
    cp = build_plant(a, ArticularParameters(labrum=not args.no_labrum))
    r = stability_ratios(cp, args.compression_N, method=args.method, processes=args.processes)
    rep = {"directions": r.as_dict(), "compression_N": r.compression_N, "method": r.method,
           "labrum": not args.no_labrum, "wall_time_s": time.perf_counter() - t0}
    if args.json:
        _print_json(rep)
        return 0
    print(f"stability ratios ({r.method}, {r.compression_N:g} N compression, labrum {'off' if args.no_labrum else 'on'}):")
    for name, v in rep["directions"].items():
        print(f"  {name:17} {v:.3f}")
    print(f"wall time {rep['wall_time_s']:.2f} s")
    return 0


def cmd_elevation(args: argparse.Namespace) -> int:
    from pathlib import Path

    from .studies import elevation
    from .studies.figures import write_figures

    a = _anatomy(args)
    lo, hi, step = args.elevations_deg
    if not (np.isfinite([lo, hi, step]).all() and step > 0 and hi >= lo):
        raise InputError(f"--elevations-deg needs FROM <= TO and STEP > 0, given {lo:g} {hi:g} {step:g}.")
    elev = np.radians(np.arange(lo, hi + 1e-9, step))
    params = _articular(args)
    methods = _split(args.methods)
    disable = _split(args.disable)
    st = elevation(a, elev, methods, hand_load_N=args.hand_load_N, disable=disable, articular=params,
                   body_mass_kg=args.body_mass_kg, stability=args.stability, stability_margin=args.stability_margin,
                   stability_compressions_N=args.stability_compressions_N, processes=args.processes,
                   cache=not args.no_cache, progress=not args.json)
    out = Path(args.out)
    files = st.write(out) + write_figures(st, out)
    rep = {"files": [str(f) for f in files], "timings_s": st.timings_s, "parameters": st.parameters}
    if args.json:
        _print_json(rep)
        return 0
    print(f"{'method':16} {'elev':>5} {'reaction N':>10} {'%BW':>5} {'SR':>5} {'limit':>5} {'RC %':>5} "
          f"{'sup mm':>7} {'ant mm':>7} equilibrium")
    for r in st.rows:
        print(f"{r.method:16} {r.elevation_deg:5.0f} {r.joint_reaction_N:10.1f} {100 * r.joint_reaction_bw:5.0f} "
              f"{r.stability_ratio:5.2f} {r.stability_limit:5.2f} {100 * r.rc_supplement_fraction:5.1f} "
              f"{r.translation_superior_mm:7.3f} {r.translation_anterior_mm:7.3f} {r.equilibrium_status}")
    t = st.timings_s
    print(f"wrote {len(files)} files to {out}; study {t['total']:.1f} s (contact model {t['contact_build']:.1f}, "
          f"stability table {t['stability_table']:.1f}, wrapping {t['wrapping']:.1f}, forces {t['forces']:.1f}, "
          f"equilibrium {t['equilibrium']:.1f})")
    return 0


def _split(text: str) -> list[str]:
    return [m.strip() for m in text.split(",") if m.strip()]


def cmd_view(args: argparse.Namespace) -> int:
    from pathlib import Path

    from .studies.scene import screenshot, show, solve_pose

    a = _anatomy(args)
    if not (np.isfinite(args.elevation_deg) and 0.0 <= args.elevation_deg <= 120.0):
        raise InputError(f"--elevation-deg must be within 0..120 deg, given {args.elevation_deg!r}.")
    params = _articular(args)
    scene = solve_pose(a, float(np.radians(args.elevation_deg)), args.method, hand_load_N=args.hand_load_N,
                       disable=_split(args.disable), articular=params)
    mc = show(scene, port=args.port)
    r = scene.row
    print(f"meshcat: {mc.web_url()}", flush=True)
    print(f"{r.method} at {r.elevation_deg:g} deg elevation: reaction {r.joint_reaction_N:.1f} N "
          f"({100 * r.joint_reaction_bw:.0f} % BW), stability ratio {r.stability_ratio:.2f} (limit "
          f"{r.stability_limit:.2f}), head {r.translation_superior_mm:+.2f} mm superior / "
          f"{r.translation_anterior_mm:+.2f} mm anterior ({r.equilibrium_status}), contact "
          f"{r.contact_area_mm2:.0f} mm^2, peak {r.peak_pressure_MPa:.1f} MPa", flush=True)
    print("muscles: tube radius and colour (grey silent -> yellow -> red) by F/Fmax; contact: viridis pressure "
          "0-10 MPa; black: joint reaction (1 mm per 20 N)", flush=True)
    if args.screenshot:
        png = screenshot(mc.web_url(), Path(args.screenshot))
        print(f"screenshot: {png}", flush=True)
        if args.duration is None:
            return 0
    try:
        if args.duration is None:
            print("serving; Ctrl-C to stop", flush=True)
            while True:
                time.sleep(3600)
        time.sleep(max(0.0, args.duration))
    except KeyboardInterrupt:
        pass
    return 0


BENCHES = ("wrapping", "forces", "contact", "study")


def cmd_bench(args: argparse.Namespace) -> int:
    if args.stage == "wrapping":
        from .wrapping.bench import bench_wrapping

        rep = bench_wrapping(n_poses=args.poses)
    elif args.stage == "forces":
        from .forces.bench import bench_forces

        rep = bench_forces()
    elif args.stage == "contact":
        from .contact.bench import bench_contact

        rep = bench_contact()
    elif args.stage == "study":
        from .studies.bench import bench_study

        rep = bench_study()
    else:  # pragma: no cover - argparse restricts the choices
        raise AssertionError(args.stage)
    if args.json:
        _print_json(rep)
    else:
        print(f"bench {args.stage}:")
        for k, v in rep.items():
            print(f"  {k:36} {v:.4g}" if isinstance(v, float) else f"  {k:36} {v}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="shoulder-drake", description="Glenohumeral joint biomechanics on Drake.")
    sub = ap.add_subparsers(dest="command", required=True)
    p = sub.add_parser("anatomy", help="print the anatomy: muscles, head sphere, registration, glenoid")
    _add_anatomy_args(p)
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=cmd_anatomy)

    p = sub.add_parser("paths", help="wrapped muscle paths, lengths and moment arms at one pose")
    _add_pose_args(p)
    p.add_argument("--muscles", metavar="IDS", help="comma-separated segment ids (default all)")
    _add_anatomy_args(p)
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=cmd_paths)

    from .forces import METHODS

    p = sub.add_parser("forces", help="muscle forces by ASFE or a QP criterion at one pose and load")
    _add_method_args(p)
    _add_pose_args(p)
    _add_load_args(p)
    _add_anatomy_args(p)
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=cmd_forces)

    p = sub.add_parser("equilibrium", help="static equilibrium of the humeral head under muscle forces and a load")
    _add_method_args(p, "force method (ignored with --forces-json)")
    p.add_argument("--forces-json", metavar="FILE", help="muscle forces: JSON {id: N} or a `forces --json` output")
    p.add_argument("--no-labrum", action="store_true", help="remove the labrum")
    p.add_argument("--free-rotations", action="store_true",
                   help="let the humerus rotate too (muscle lines re-aim as it turns)")
    _add_pose_args(p)
    _add_load_args(p)
    _add_anatomy_args(p)
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=cmd_equilibrium)

    p = sub.add_parser("stability-ratios", help="concavity-compression stability ratios in eight directions")
    p.add_argument("--compression-N", metavar="N", type=float, default=50.0)
    p.add_argument("--no-labrum", action="store_true", help="remove the labrum")
    p.add_argument("--method", choices=["displacement", "force"], default="displacement")
    p.add_argument("--processes", type=int, default=2, metavar="N")
    _add_anatomy_args(p)
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=cmd_stability_ratios)

    p = sub.add_parser("elevation", help="integrated study: forces, stability and head translation through elevation")
    p.add_argument("--out", metavar="DIR", required=True, help="output folder (CSV, JSON, PNG)")
    p.add_argument("--methods", default=",".join(METHODS), metavar="M1,M2",
                   help=f"force methods, of {list(METHODS)} (default all)")
    p.add_argument("--elevations-deg", nargs=3, type=float, default=(0.0, 80.0, 10.0), metavar=("FROM", "TO", "STEP"))
    _add_what_if_args(p)
    p.add_argument("--body-mass-kg", type=float, default=75.0, metavar="KG")
    p.add_argument("--stability", choices=["ratio", "none"], default="ratio",
                   help="ratio: enforce the contact model's stability ratios; none: judge only")
    p.add_argument("--stability-margin", type=float, default=0.95, metavar="F",
                   help="fraction of the computed stability ratio enforced (0 < F <= 1)")
    p.add_argument("--stability-compressions-N", metavar="C1,C2", type=_numbers, default=None,
                   help="compressions at which the limits are computed, N, used as given (e.g. 50: the thesis's "
                        "fixed 50 N limits); default 50,250,600,1200, extended as needed")
    p.add_argument("--processes", type=int, default=2, metavar="N")
    p.add_argument("--no-cache", action="store_true", help="recompute the stability table instead of reusing it")
    _add_anatomy_args(p)
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=cmd_elevation)

    p = sub.add_parser("view", help="3-D Meshcat view of one pose: bones, muscle forces, contact pressure")
    p.add_argument("--method", choices=METHODS, default="asfe",
                   help="force method (with the contact model's stability limits, as in the study)")
    p.add_argument("--elevation-deg", metavar="DEG", type=float, default=45.0, help="GH elevation, scapular plane")
    _add_what_if_args(p)
    p.add_argument("--port", type=int, default=None, metavar="P", help="server port (default: first free from 7000)")
    p.add_argument("--duration", type=float, default=None, metavar="S", help="serve for S seconds (default: until Ctrl-C)")
    p.add_argument("--screenshot", metavar="PNG", help="save a headless-Chromium screenshot of the page")
    _add_anatomy_args(p)
    p.set_defaults(func=cmd_view)

    p = sub.add_parser("bench", help="measure a stage's speed targets")
    p.add_argument("stage", choices=BENCHES)
    p.add_argument("--poses", type=int, default=100, metavar="N", help="poses in the sweep (wrapping)")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=cmd_bench)
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except ShoulderDrakeError as exc:
        print(f"shoulder-drake {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # output piped into `head` and the like
        sys.stderr.close()
        return 0


if __name__ == "__main__":
    raise SystemExit(main())
