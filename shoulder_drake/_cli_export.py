"""CLI pieces of the interop exports: ``--vtk DIR`` on ``paths``/``equilibrium``/``elevation`` and the
``export-opensim`` command (registered by :mod:`shoulder_drake.cli`)."""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from ._cli_args import _add_anatomy_args, _anatomy, _elevations, _print_json
from .errors import InputError


def add_vtk_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--vtk", metavar="DIR", default=None,
                   help="also write VTK files for ParaView (bones, muscle polylines with force, contact "
                        "pressure; a .pvd series for a study) into DIR (needs the [vtk] extra)")


def check_vtk(args) -> None:
    """Refuse an unusable --vtk folder, or a missing meshio, before any work."""
    if getattr(args, "vtk", None):
        from ._outputs import check_out_dir
        from .interop._optional import need

        check_out_dir(args.vtk, "--vtk")
        need("meshio", "vtk")


def _say(args, files) -> None:
    if not args.quiet and not getattr(args, "json", False):
        print(f"vtk: {len(files)} files in {args.vtk}", flush=True)


def vtk_paths(args, anatomy, paths) -> None:
    """``paths --vtk``: bones and polylines at the pose (no forces)."""
    if not args.vtk:
        return
    from .interop.vtk import pose_frame, write_frame_folder

    _say(args, write_frame_folder(pose_frame(anatomy, paths), anatomy, args.vtk))


def vtk_equilibrium(args, anatomy, paths, sol, eq, cp) -> None:
    """``equilibrium --vtk``: forces and activations, the humerus at its seat, the contact pressure."""
    if not args.vtk:
        return
    from scipy.spatial.transform import Rotation

    from .interop.vtk import pose_frame, write_frame_folder

    surfaces: tuple = ()
    p = np.zeros(3)
    if eq.seated:
        p = np.asarray(eq.translation_J_m, float)
        R = Rotation.from_rotvec(np.array(eq.rotation_rad, float)).as_matrix() @ paths.pose.R_JH  # a copy: read-only
        cp.set_pose(R, p)
        surfaces = tuple(cp.pressure_surfaces())
    frame = pose_frame(anatomy, paths, forces_N=[sol.force(i) for i in paths.ids], translation_J_m=p,
                       surfaces=surfaces)
    _say(args, write_frame_folder(frame, anatomy, args.vtk))


def vtk_study(args, anatomy, study) -> None:
    """``elevation --vtk``: one ``<method>.pvd`` series per method."""
    if not args.vtk:
        return
    from .interop.vtk import export_study_vtk

    _say(args, export_study_vtk(study, anatomy, args.vtk))


def cmd_export_opensim(args: argparse.Namespace) -> int:
    from ._checks import id_list
    from ._outputs import check_out_dir
    from .anatomy import Pose
    from .interop._optional import need
    from .interop.opensim import export_opensim

    out = check_out_dir(args.out, "--out")  # before any work
    need("opensim", "opensim")
    t0 = time.perf_counter()
    elev = _elevations(args)
    a = _anatomy(args)
    if args.no_forces:
        from .wrapping import wrap_many

        files = export_opensim(out, a, paths=wrap_many(a, [Pose(0.0, float(e), 0.0) for e in elev]))
    else:
        from .studies import elevation_study

        methods = id_list("--methods", args.methods)
        if not methods:
            raise InputError(f"--methods must name at least one force method, given {args.methods!r}.")
        files = export_opensim(out, a, study=elevation_study(a, elev, methods))
    if args.json:
        _print_json({"files": [str(f) for f in files], "anatomy": a.identifier,
                     "elevations_deg": [math.degrees(e) for e in elev], "wall_time_s": time.perf_counter() - t0})
    elif not args.quiet:
        print(f"{len(files)} .sto files in {out} (OpenSim TimeSeriesTable; pose angles in rad): "
              + ", ".join(f.name for f in files), flush=True)
    return 0


def add_export_opensim(command, default_methods: str) -> None:
    """Register ``export-opensim`` through cli's ``command(name, help, func)``."""
    p = command("export-opensim", "write lengths, moment arms and forces over elevation as OpenSim .sto files "
                "(needs the [opensim] extra)", cmd_export_opensim)
    p.add_argument("--out", metavar="DIR", required=True, help="output folder (.sto files)")
    p.add_argument("--elevations-deg", nargs=3, type=float, default=(0.0, 120.0, 10.0),
                   metavar=("FROM", "TO", "STEP"), help="scapular-plane elevations, deg (default %(default)s)")
    p.add_argument("--methods", default=default_methods, metavar="M1,M2",
                   help="force methods of the study whose forces are written (default %(default)s)")
    p.add_argument("--no-forces", action="store_true",
                   help="lengths and moment arms only (wrapping; no force study, no contact model)")
    _add_anatomy_args(p)


__all__ = ["add_vtk_arg", "check_vtk", "vtk_paths", "vtk_equilibrium", "vtk_study", "cmd_export_opensim",
           "add_export_opensim"]
