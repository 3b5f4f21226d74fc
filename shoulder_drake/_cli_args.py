"""Argument groups and converters of the CLI (degrees in, SI out; errors quote the CLI's own units).

Used by :mod:`shoulder_drake.cli`, which keeps the commands and the parser.
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from . import _json
from .errors import InputError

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
    from .anatomy.articular import ArticularParameters

    version = _finite("--glenoid-version-deg", args.glenoid_version_deg, -MAX_GLENOID_TURN_DEG,
                      MAX_GLENOID_TURN_DEG, " deg")
    return ArticularParameters(labrum=not args.no_labrum, version_rad=math.radians(version))


def _articular_of(args: argparse.Namespace):
    """The command's articular parameters: :func:`_articular` where it has the what-if flags, else its
    --no-labrum alone (or the defaults).  The contact model and the wrapping use the same."""
    from .anatomy.articular import ArticularParameters

    if hasattr(args, "glenoid_version_deg"):
        return _articular(args)
    return ArticularParameters(labrum=not getattr(args, "no_labrum", False))


def _hand_load(args: argparse.Namespace) -> float:
    return _finite("--hand-load-N", args.hand_load_N, 0.0, math.inf, " N")


def _add_load_args(p: argparse.ArgumentParser) -> None:
    from .forces.loads import ARM_WEIGHT_DISTANCE_M, ARM_WEIGHT_N

    g = p.add_argument_group(f"load (default: arm weight, {ARM_WEIGHT_N:g} N at {ARM_WEIGHT_DISTANCE_M:g} m, "
                             "2:1 rhythm)")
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
    from .forces import DEFAULT_METHOD, DEFAULT_STABILITY, METHODS
    from .forces.stability import CRITERIA

    p.add_argument("--method", choices=METHODS, default=DEFAULT_METHOD, help=method_help)
    p.add_argument("--stability", choices=CRITERIA, default=DEFAULT_STABILITY,
                   help="stability criterion of the forces")


def _print_json(rep: dict) -> None:
    print(_json.dumps(rep))


def _pose_deg(pose) -> dict:
    return dict(zip(("plane_of_elevation", "elevation", "axial_rotation"), pose.degrees))


def _elevations(args: argparse.Namespace) -> np.ndarray:
    from .studies import MAX_ELEVATION_RAD, MAX_POSES

    lo, hi, step = args.elevations_deg
    top = round(math.degrees(MAX_ELEVATION_RAD), 9)  # 120, not 119.99999999999999
    if not (all(math.isfinite(v) for v in (lo, hi, step)) and step > 0 and 0 <= lo <= hi <= top):
        raise InputError(f"--elevations-deg needs 0 <= FROM <= TO <= {top:g} and STEP > 0 (deg), "
                         f"given {lo:g} {hi:g} {step:g}.")
    n = math.floor((hi - lo) / step + 1e-9) + 1
    if n > MAX_POSES:
        raise InputError(f"--elevations-deg {lo:g} {hi:g} {step:g} gives {n} poses; a study takes at most "
                         f"{MAX_POSES} (use a larger STEP).")
    return np.radians(lo + step * np.arange(n))


__all__: list[str] = []  # private to the CLI
