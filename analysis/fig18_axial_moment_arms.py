"""Thesis Figure 18: axial-rotation moment arms of all segments, axial rotation -60..60 deg at 0 deg elevation.

Positive axial rotation and positive moment arm = internal rotation (SPEC
§1; the thesis's figure plots internal as negative).  Grey dots: -dL/dtheta
from our own lengths.  Published roles (T4_moment_arms.csv; Hik & Ackland
2019, J Anat 234:1): the rotator cuff has the largest axial moment arms.
Writes ``fig18_axial_moment_arms.png`` and ``.csv``.
"""

from __future__ import annotations

import numpy as np

import shoulder_drake as sd
from _plotting import moment_arm_figure, parser

ROLE = {"SSC1": "IR", "SSC2": "IR", "SSC3": "IR", "ISP1": "ER", "ISP2": "ER", "ISP3": "ER", "TMIN1": "ER",
        "TMIN2": "ER"}


def main(argv=None) -> int:
    args = parser(__doc__).parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    a = sd.load_anatomy()
    deg = np.arange(-60, 61, 2)
    poses = [sd.Pose.from_degrees(0, 0, g) for g in deg]
    msg = moment_arm_figure(
        a, deg, poses, "axial_rotation", {k: f"expected {v}" for k, v in ROLE.items()},
        "axial rotation (deg, + internal)", "moment arm (mm, + internal)",
        "Axial-rotation moment arms at 0° elevation (black: line of action; grey: -dL/dθ; red: route "
        "change). Roles: T4_moment_arms.csv (Hik & Ackland 2019).",
        args.out / "fig18_axial_moment_arms", "axial_deg")
    print(f"fig18: {msg}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
