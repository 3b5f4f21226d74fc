"""Stability map: the largest hand load the muscles balance with a stable joint, per pose and load direction.

Runs :func:`shoulder_drake.studies.stability_map` (bisection on the hand
load against feasibility of the force problem with the contact model's
load-dependent stability limits; thesis chapter 5's question "for any
position of the humerus, equilibrating an external force acting in any
arbitrary direction") for the intact shoulder and a torn supraspinatus
(SSP1, SSP2 disabled) on a grid of poses (plane of elevation x elevation,
axial rotation 0) and the 26 directions of
:func:`~shoulder_drake.studies.sweep_spec.sphere_directions`, per force
method, on a Dask LocalCluster.  Outputs in ``--out``:

* ``stability_map.csv``: one row per pose x what-if x method x direction
  (capacity N, status, the failure at the first infeasible magnitude);
* ``stability_map_weakest.csv``: per pose x what-if x method, the weakest
  direction and its capacity;
* ``polar_<what_if>_<method>.png``: a polar map per pose (azimuth of the
  load direction in the thorax's horizontal plane, radius its angle from
  straight down, colour the capacity);
* ``rom_<method>.png``: the range of motion (plane x elevation) coloured by
  the weakest direction's capacity, intact, torn, and their difference;
* ``stability_map.json``: the parameters and the run time.
"""

from __future__ import annotations

import json
import math
import time

import numpy as np

from _plotting import parser, plt

import shoulder_drake as sd
from shoulder_drake import _log
from shoulder_drake.studies.stability_map import stability_map
from shoulder_drake.studies.sweep_spec import WhatIf

WHAT_IFS = (WhatIf(name="intact"), WhatIf(name="supraspinatus_tear", disable=("SSP1", "SSP2")))


def _polar(df, what_if: str, method: str, path, vmax: float) -> None:
    sub = df[(df.what_if == what_if) & (df.method == method)]
    poses = sub[["plane_of_elevation_rad", "elevation_rad"]].drop_duplicates().to_numpy()
    planes = sorted(set(np.round(poses[:, 0], 9)))
    elevs = sorted(set(np.round(poses[:, 1], 9)))
    fig, axes = plt.subplots(len(elevs), len(planes), subplot_kw={"projection": "polar"},
                             figsize=(3.4 * len(planes) + 1.5, 3.3 * len(elevs) + 0.8), squeeze=False)
    fig.subplots_adjust(left=0.04, right=0.84, top=0.88, bottom=0.03, wspace=0.35, hspace=0.4)
    sc = None
    for i, e in enumerate(elevs):
        for j, p in enumerate(planes):
            ax = axes[i, j]
            d = sub[np.isclose(sub.plane_of_elevation_rad, p) & np.isclose(sub.elevation_rad, e)]
            az = np.arctan2(d.direction_T_y, d.direction_T_x)  # 0 = lateral (+x), 90 deg = anterior (+y)
            down = np.degrees(np.arccos(np.clip(-d.direction_T_z, -1, 1)))  # 0 = straight down, 180 = up
            sc = ax.scatter(az, down, c=d.capacity_N, cmap="viridis", vmin=0, vmax=vmax, s=70,
                            edgecolors=np.where(d.status == "above_max", "k", "none"))
            ax.set_ylim(0, 180)
            ax.set_yticks([45, 90, 135])
            ax.set_yticklabels(["45", "90", "135"], fontsize=6)
            ax.set_xticks(np.radians([0, 90, 180, 270]))
            ax.set_xticklabels(["L", "A", "M", "P"], fontsize=7)
            ax.set_title(f"plane {math.degrees(p):.0f}°, elevation {math.degrees(e):.0f}°", fontsize=8)
    fig.suptitle(f"Hand-load capacity (N), {what_if.replace('_', ' ')}, {method}\nload direction in the thorax: "
                 "azimuth L lateral, A anterior, M medial, P posterior; radius = angle from straight down (deg); "
                 f"ringed: feasible at the {vmax:g} N maximum", fontsize=9)
    fig.colorbar(sc, cax=fig.add_axes([0.88, 0.25, 0.02, 0.5]), label="capacity, N")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _rom(weak, method: str, path, vmax: float) -> None:
    fig, axes = plt.subplots(1, 3, figsize=(13.5, 4.0))
    grids = {}
    for w in (x.name for x in WHAT_IFS):
        d = weak[(weak.what_if == w) & (weak.method == method)]
        planes = np.degrees(np.sort(d.plane_of_elevation_rad.unique()))
        elevs = np.degrees(np.sort(d.elevation_rad.unique()))
        g = d.pivot_table(index="elevation_rad", columns="plane_of_elevation_rad", values="capacity_N").to_numpy()
        grids[w] = (planes, elevs, g)
    for ax, (w, (planes, elevs, g)) in zip(axes[:2], grids.items()):
        im = ax.pcolormesh(_edges(planes), _edges(elevs), g, cmap="viridis", vmin=0, vmax=vmax)
        for (k, e) in enumerate(elevs):
            for (j, p) in enumerate(planes):
                ax.text(p, e, f"{g[k, j]:.0f}", ha="center", va="center", fontsize=7, color="w")
        ax.set_title(f"{w.replace('_', ' ')}: weakest direction's capacity (N)", fontsize=9)
        ax.set_xlabel("plane of elevation (deg, + anterior)")
        ax.set_ylabel("elevation (deg)")
        fig.colorbar(im, ax=ax, label="N")
    (planes, elevs, gi), (_, _, gt) = grids["intact"], grids["supraspinatus_tear"]
    diff = gt - gi
    lim = max(1.0, float(np.nanmax(np.abs(diff))))
    im = axes[2].pcolormesh(_edges(planes), _edges(elevs), diff, cmap="RdBu", vmin=-lim, vmax=lim)
    axes[2].set_title("tear - intact (N)", fontsize=9)
    axes[2].set_xlabel("plane of elevation (deg, + anterior)")
    fig.colorbar(im, ax=axes[2], label="N")
    fig.suptitle(f"Range of motion coloured by the weakest hand-load direction's capacity ({method}, "
                 "stability-ratio constraint, arm weight included)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _figures(df, weak, methods, out, vmax: float) -> None:
    for w in WHAT_IFS:
        for meth in methods:
            _polar(df, w.name, meth, out / f"polar_{w.name}_{meth}.png", vmax)
    for meth in methods:
        _rom(weak, meth, out / f"rom_{meth}.png", vmax)


def _edges(c: np.ndarray) -> np.ndarray:
    if len(c) == 1:
        return np.array([c[0] - 5, c[0] + 5])
    mid = 0.5 * (c[1:] + c[:-1])
    return np.concatenate([[2 * c[0] - mid[0]], mid, [2 * c[-1] - mid[-1]]])


def main(argv=None) -> None:
    ap = parser(__doc__)
    ap.set_defaults(out=__import__("pathlib").Path("analysis/figures/stability_map"))
    ap.add_argument("--planes-deg", default="0,45,90", help="planes of elevation, deg")
    ap.add_argument("--elevations-deg", default="30,60,90", help="elevations, deg")
    ap.add_argument("--methods", default="sum-stress2,sum-force2", help="force methods")
    ap.add_argument("--max-load-N", type=float, default=150.0)
    ap.add_argument("--tol-N", type=float, default=1.0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--scheduler", default=None, help="Dask address, 'local' (default) or 'serial'")
    ap.add_argument("--replot", action="store_true", help="redraw the figures from the CSV in --out (no computing)")
    args = ap.parse_args(argv)
    if args.replot:
        import pandas as pd

        df, weak = pd.read_csv(args.out / "stability_map.csv"), pd.read_csv(args.out / "stability_map_weakest.csv")
        methods = tuple(df.method.unique())
        _figures(df, weak, methods, args.out, args.max_load_N)
        return
    _log.configure(0)  # progress bar and the dashboard link on stderr
    planes = [float(x) for x in args.planes_deg.split(",")]
    elevs = [float(x) for x in args.elevations_deg.split(",")]
    poses = [sd.Pose.from_degrees(p, e, 0.0) for e in elevs for p in planes]
    methods = tuple(args.methods.split(","))
    t0 = time.perf_counter()
    m = stability_map(poses, what_ifs=WHAT_IFS, methods=methods, max_load_N=args.max_load_N, tol_N=args.tol_N,
                      scheduler=args.scheduler, n_workers=None if args.scheduler else args.workers)
    wall = time.perf_counter() - t0
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    df = m.frame
    df.to_csv(out / "stability_map.csv", index=False, float_format="%.6g")
    weak = m.weakest()
    weak.to_csv(out / "stability_map_weakest.csv", index=False, float_format="%.6g")
    _figures(df, weak, methods, out, args.max_load_N)
    summary = {"parameters": m.parameters, "wall_s": wall, "workers": args.workers, "rows": len(df),
               "status_counts": df.groupby(["what_if", "method", "status"]).size().rename("n").reset_index()
               .to_dict(orient="records"),
               "median_capacity_N": df.groupby(["what_if", "method"]).capacity_N.median().reset_index()
               .to_dict(orient="records")}
    (out / "stability_map.json").write_text(json.dumps(summary, indent=1, default=float), encoding="utf-8")
    print(f"stability map: {len(poses)} poses x {len(df) // max(1, len(poses) * len(WHAT_IFS) * len(methods))} "
          f"directions x {len(WHAT_IFS)} what-ifs x {len(methods)} methods in {wall:.0f} s -> {out}")
    print(weak[["plane_of_elevation_rad", "elevation_rad", "what_if", "method", "capacity_N", "status"]]
          .assign(plane_deg=lambda d: np.degrees(d.plane_of_elevation_rad).round(0),
                  elevation_deg=lambda d: np.degrees(d.elevation_rad).round(0))
          [["plane_deg", "elevation_deg", "what_if", "method", "capacity_N", "status"]].to_string(index=False))


if __name__ == "__main__":
    main()
