"""Thesis Figure 17: elevation moment arms of all 27 segments, scapular-plane elevation 0-120 deg.

Our moment arms come from geodesic wrapping over the MoBL-ARMS/MyoSuite bone
meshes (``shoulder_drake.wrap_many``); each panel also shows -dL/dtheta from
our own lengths (grey dots, the tendon-excursion identity) and route events
(red ticks).  Positive = abduction.  Published signs from
``data/reference/T4_moment_arms.csv`` (Liu et al. 1997, J Biomech 30:1143,
scapular-plane tendon excursion) are written in the panel titles where a
row exists: (+) abductor, (-) adductor over most of the range.  Writes
``fig17_elevation_moment_arms.png`` and ``.csv``.
"""

from __future__ import annotations

import numpy as np

import shoulder_drake as sd
from _plotting import moment_arm_figure, parser

PUBLISHED_SIGN = {"DEL1": "+", "DEL2": "+", "DEL3": "+", "DEL4": "+", "SSC1": "+", "SSC2": "+", "SSC3": "+",
                  "ISP1": "+", "ISP2": "+", "ISP3": "+", "DEL5": "- (low elev.)", "DEL6": "- (low elev.)"}


def main(argv=None) -> int:
    args = parser(__doc__).parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    a = sd.load_anatomy()
    deg = np.arange(0, 121, 2)
    poses = [sd.Pose.from_degrees(0, e, 0) for e in deg]
    msg = moment_arm_figure(
        a, deg, poses, "elevation", {k: f"published {v}" for k, v in PUBLISHED_SIGN.items()},
        "elevation (deg)", "moment arm (mm)",
        "Elevation moment arms, scapular plane (black: line of action; grey: -dL/dθ; red: route change). "
        "Signs: Liu et al. 1997 via T4_moment_arms.csv. Bones: MyoSuite/MoBL-ARMS.",
        args.out / "fig17_elevation_moment_arms", "elevation_deg")
    print(f"fig17: {msg}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
