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

import csv

import numpy as np

import shoulder_drake as sd
from _plotting import panel_grid, parser, plt

PUBLISHED_SIGN = {"DEL1": "+", "DEL2": "+", "DEL3": "+", "DEL4": "+", "SSC1": "+", "SSC2": "+", "SSC3": "+",
                  "ISP1": "+", "ISP2": "+", "ISP3": "+", "DEL5": "- (low elev.)", "DEL6": "- (low elev.)"}


def main(argv=None) -> int:
    args = parser(__doc__).parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    a = sd.load_anatomy()
    deg = np.arange(0, 121, 2)
    poses = [sd.Pose.from_degrees(0, e, 0) for e in deg]
    sweep = sd.wrap_many(a, poses)
    ident = sd.moment_arm_identity(a, poses[::5], axis="elevation", step_rad=np.radians(0.2))
    M = np.array([mp.moment_arms_m[:, 0] for mp in sweep]) * 1e3
    fig, axes = panel_grid(len(a.muscles))
    for k, ax in enumerate(axes):
        mid = a.muscle_ids[k]
        ax.plot(deg, M[:, k], "k-", lw=1.4)
        ax.plot(deg[::5], ident.excursion_m[:, k] * 1e3, "o", color="0.6", ms=3)
        ev = [e for e, mp in zip(deg, sweep) if mp[mid].route_event == "route_change"]
        for e in ev:
            ax.axvline(e, color="r", lw=0.6)
        ax.axhline(0, color="0.7", lw=0.6)
        ax.set_title(f"{mid}" + (f"  published {PUBLISHED_SIGN[mid]}" if mid in PUBLISHED_SIGN else ""), fontsize=8)
        ax.tick_params(labelsize=7)
    axes[0].set_xlabel("elevation (deg)", fontsize=7)
    axes[0].set_ylabel("moment arm (mm)", fontsize=7)
    fig.suptitle("Elevation moment arms, scapular plane (black: line of action; grey: -dL/dθ; red: route change). "
                 "Signs: Liu et al. 1997 via T4_moment_arms.csv. Bones: MyoSuite/MoBL-ARMS.", fontsize=9)
    fig.tight_layout()
    fig.savefig(args.out / "fig17_elevation_moment_arms.png", dpi=110)
    with open(args.out / "fig17_elevation_moment_arms.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["elevation_deg"] + [f"{m}_mm" for m in a.muscle_ids])
        for e, row in zip(deg, M):
            w.writerow([e] + [f"{v:.3f}" for v in row])
    err, worst, pose = ident.worst()
    print(f"fig17: identity worst {err * 1e3:.3f} mm ({worst} at {pose.degrees[1]:.0f} deg)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
