"""The cuff-tear answer (issue 13): torn supraspinatus, and torn supraspinatus + infraspinatus, against intact.

For each condition, force method and scapular-plane pose (0-90 deg, 10 deg
steps), with the arm's weight plus ``--hand-load-N`` (default 20 N) in the
hand and the contact model's stability limits enforced (as the main job):

* which muscles take over: the muscle groups whose force rises most against
  the intact shoulder, with the rise in N;
* the joint reaction, the stability ratio and the limit, stable or not;
* the hand load at which the joint can no longer be stabilised: bisection
  on the weight in the hand (a load along gravity, at the hand, on top of
  the arm's weight) against feasibility of the force problem with the
  stability constraint (:func:`shoulder_drake.stability_map` with the one
  direction "down"; needs the ``[scale]`` extra).

Writes into ``--out`` (default ``analysis/figures/cuff_tear``):
``cuff_tear.csv`` (one row per condition, method, pose),
``cuff_tear.png`` and ``cuff_tear_summary.json``; prints a table at 45 deg (or the grid's nearest pose).
"""

from __future__ import annotations

import csv
import math

import numpy as np

import shoulder_drake as sd
from _plotting import parser, plt
from shoulder_drake._json import dumps

CONDITIONS = {"intact": (), "supraspinatus torn": ("supraspinatus",),
              "supraspinatus + infraspinatus torn": ("supraspinatus", "infraspinatus")}


def _groups(anatomy, ids, F):
    out: dict[str, float] = {}
    for i, f in zip(ids, F):
        g = anatomy.muscle(i).muscle
        out[g] = out.get(g, 0.0) + float(f)
    return out


def main(argv=None) -> int:
    from pathlib import Path

    from shoulder_drake.studies.sweep_spec import WhatIf

    ap = parser(__doc__)
    ap.set_defaults(out=None)
    ap.add_argument("--hand-load-N", type=float, default=20.0, metavar="N")
    ap.add_argument("--step-deg", type=float, default=10.0, metavar="DEG")
    ap.add_argument("--max-load-N", type=float, default=150.0, metavar="N", help="bisection bracket top")
    ap.add_argument("--workers", type=int, default=2, help="Dask workers of the capacity bisection")
    args = ap.parse_args(argv)
    out = args.out or Path("analysis/figures/cuff_tear")
    out.mkdir(parents=True, exist_ok=True)
    a = sd.load_anatomy()
    el = np.radians(np.arange(0.0, 90.0 + 1e-9, args.step_deg))
    studies = {c: sd.elevation_study(a, el, sd.METHODS, hand_load_N=args.hand_load_N, disable=",".join(d))
               for c, d in CONDITIONS.items()}
    print("studies done", flush=True)
    what_ifs = tuple(WhatIf(name=c, disable=tuple(m.id for m in a.select(",".join(d))) if d else ())
                     for c, d in CONDITIONS.items())
    cap = sd.stability_map([sd.Pose(0.0, float(e), 0.0) for e in el], what_ifs=what_ifs, methods=sd.METHODS,
                           directions_T=((0.0, 0.0, -1.0),), max_load_N=args.max_load_N, tol_N=1.0,
                           n_workers=args.workers).frame
    capacity = {(r.what_if, r.method, round(math.degrees(r.elevation_rad), 6)): (r.capacity_N, r.status)
                for r in cap.itertuples()}
    cols = ["condition", "method", "elevation_deg", "force_status", "stable", "joint_reaction_N",
            "joint_reaction_percent_bw", "stability_ratio", "stability_limit", "rc_supplement_fraction",
            "takes_over", "max_hand_load_N", "max_hand_load_status"]
    table = []
    for c, st in studies.items():
        base = studies["intact"]
        for r, r0 in zip(st.rows, base.rows):
            g, g0 = _groups(a, st.ids, r.forces_N), _groups(a, base.ids, r0.forces_N)
            rise = sorted(((g[k] - g0[k], k) for k in g), reverse=True)
            over = "; ".join(f"{k} +{d:.0f} N" for d, k in rise[:3] if d > 1.0) if c != "intact" else ""
            cN, cs = capacity.get((c, r.method, round(r.elevation_deg, 6)), (float("nan"), ""))
            table.append([c, r.method, f"{r.elevation_deg:g}", r.force_status, r.stable, f"{r.joint_reaction_N:.1f}",
                          f"{r.joint_reaction_percent_bw:.1f}", f"{r.stability_ratio:.3f}",
                          f"{r.stability_limit:.3f}", f"{r.rc_supplement_fraction:.3f}", over, f"{cN:.1f}", cs])
    with open(out / "cuff_tear.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        w.writerows(table)
    # The table's pose: 45 deg, or the grid's nearest (40 with 10 deg steps).
    e45 = min({float(row[2]) for row in table}, key=lambda e: (abs(e - 45.0), e))
    summary = {"hand_load_N": args.hand_load_N, "conditions": {c: list(d) for c, d in CONDITIONS.items()},
               "stability": "ratio (the contact model's limits x 0.95)", "version": sd.__version__,
               "capacity_rule": "largest weight in the hand (N, along gravity, on top of the arm weight) with a "
                                "balanced and stable solution; bisection to 1 N in [0, max_load_N]",
               "at_deg": e45, "at_45_deg": [dict(zip(cols, row)) for row in table if float(row[2]) == e45]}
    (out / "cuff_tear_summary.json").write_text(dumps(summary) + "\n")

    fig, axes = plt.subplots(2, 2, figsize=(13, 9))
    styles = {"intact": "-", "supraspinatus torn": "--", "supraspinatus + infraspinatus torn": ":"}
    colours = {m: f"C{i}" for i, m in enumerate(sd.METHODS)}
    for c, st in studies.items():
        for m in sd.METHODS:
            rows = st.method_rows(m)
            e = [r.elevation_deg for r in rows]
            axes[0, 0].plot(e, [r.joint_reaction_percent_bw for r in rows], styles[c], color=colours[m], lw=1.2)
            axes[0, 1].plot(e, [r.stability_ratio / r.stability_limit if r.stability_limit > 0 else np.nan
                                for r in rows], styles[c], color=colours[m], lw=1.2)
            axes[1, 0].plot(e, [capacity.get((c, m, round(x, 6)), (np.nan, ""))[0] for x in e], styles[c],
                            color=colours[m], lw=1.2)
    axes[0, 0].set_ylabel(f"joint reaction (% BW), hand load {args.hand_load_N:g} N")
    axes[0, 1].set_ylabel("stability ratio / limit (1 = on the limit)")
    axes[0, 1].axhline(1.0, color="k", lw=0.8)
    axes[1, 0].set_ylabel("largest weight in the hand with a stable joint (N)")
    for ax in axes.ravel()[:3]:
        ax.set_xlabel("GH elevation (deg)")
    handles = [plt.Line2D([], [], color=colours[m], label=m) for m in sd.METHODS]
    handles += [plt.Line2D([], [], color="k", ls=s, label=c) for c, s in styles.items()]
    axes[0, 0].legend(handles=handles, fontsize=7)
    ax = axes[1, 1]
    k45 = int(np.argmin(np.abs(np.degrees(el) - 45.0)))
    groups = sorted({m.muscle for m in a.muscles})
    width = 0.8 / (len(CONDITIONS) - 1)
    for j, c in enumerate(list(CONDITIONS)[1:]):
        st, base = studies[c], studies["intact"]
        r, r0 = st.method_rows("asfe")[k45], base.method_rows("asfe")[k45]
        g, g0 = _groups(a, st.ids, r.forces_N), _groups(a, base.ids, r0.forces_N)
        ax.bar(np.arange(len(groups)) + j * width, [g[k] - g0[k] for k in groups], width, label=c)
    ax.set_xticks(np.arange(len(groups)) + 0.4 - width / 2, [k.replace("_", " ") for k in groups], rotation=60,
                  ha="right", fontsize=7)
    ax.axhline(0, color="0.5", lw=0.6)
    ax.set_ylabel("force change against intact (N)")
    ax.set_title(f"ASFE at {math.degrees(el[k45]):g} deg: who takes over", fontsize=9)
    ax.legend(fontsize=7)
    fig.suptitle("Rotator-cuff tears: joint reaction, stability and the largest stable hand load "
                 "(scapular-plane elevation; stability limits of the contact model enforced)", fontsize=10)
    fig.tight_layout()
    fig.savefig(out / "cuff_tear.png", dpi=110)
    plt.close(fig)
    print(f"{'condition':36s} {'method':16s} {'status':10s} {'stable':6s} {'%BW':>6s} {'SR/lim':>7s} {'max hand N':>10s}"
          "  takes over")
    for row in table:
        if float(row[2]) == e45:
            print(f"{row[0]:36s} {row[1]:16s} {row[3]:10s} {str(row[4]):6s} {row[6]:>6s} "
                  f"{float(row[7]) / max(float(row[8]), 1e-9):7.2f} {row[11]:>10s}  {row[10]}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
