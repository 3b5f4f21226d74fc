"""Thesis Figure 18: axial-rotation moment arms of all segments, axial rotation -60..60 deg at 0 deg elevation.

Positive axial rotation and positive moment arm = internal rotation (SPEC
§1; the thesis's figure plots internal as negative).  Grey dots: -dL/dtheta
from our own lengths.  Published roles (T4_moment_arms.csv; Hik & Ackland
2019, J Anat 234:1): the rotator cuff has the largest axial moment arms.
Writes ``fig18_axial_moment_arms.png`` and ``.csv``.
"""

from __future__ import annotations

import csv

import numpy as np

import shoulder_drake as sd
from _plotting import panel_grid, parser

ROLE = {"SSC1": "IR", "SSC2": "IR", "SSC3": "IR", "ISP1": "ER", "ISP2": "ER", "ISP3": "ER", "TMIN1": "ER",
        "TMIN2": "ER"}


def main(argv=None) -> int:
    args = parser(__doc__).parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    a = sd.load_anatomy()
    deg = np.arange(-60, 61, 2)
    poses = [sd.Pose.from_degrees(0, 0, g) for g in deg]
    sweep = sd.wrap_many(a, poses)
    ident = sd.moment_arm_identity(a, poses[::5], axis="axial_rotation", step_rad=np.radians(0.2))
    M = np.array([mp.moment_arms_m[:, 2] for mp in sweep]) * 1e3
    fig, axes = panel_grid(len(a.muscles))
    for k, ax in enumerate(axes):
        mid = a.muscle_ids[k]
        ax.plot(deg, M[:, k], "k-", lw=1.4)
        ax.plot(deg[::5], ident.excursion_m[:, k] * 1e3, "o", color="0.6", ms=3)
        for g, mp in zip(deg, sweep):
            if mp[mid].route_event == "route_change":
                ax.axvline(g, color="r", lw=0.6)
        ax.axhline(0, color="0.7", lw=0.6)
        ax.set_title(mid + (f"  expected {ROLE[mid]}" if mid in ROLE else ""), fontsize=8)
        ax.tick_params(labelsize=7)
    axes[0].set_xlabel("axial rotation (deg, + internal)", fontsize=7)
    axes[0].set_ylabel("moment arm (mm, + internal)", fontsize=7)
    fig.suptitle("Axial-rotation moment arms at 0° elevation (black: line of action; grey: -dL/dθ; red: route "
                 "change). Roles: T4_moment_arms.csv (Hik & Ackland 2019).", fontsize=9)
    fig.tight_layout()
    fig.savefig(args.out / "fig18_axial_moment_arms.png", dpi=110)
    with open(args.out / "fig18_axial_moment_arms.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["axial_deg"] + [f"{m}_mm" for m in a.muscle_ids])
        for g, row in zip(deg, M):
            w.writerow([g] + [f"{v:.3f}" for v in row])
    err, worst, pose = ident.worst()
    print(f"fig18: identity worst {err * 1e3:.3f} mm ({worst} at {pose.degrees[2]:.0f} deg)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
