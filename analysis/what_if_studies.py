"""Clinical what-ifs through the integrated elevation study (0-80 deg, ASFE and sum-stress2).

Runs the study (``shoulder_drake.studies.elevation``) for the intact
shoulder and for: a supraspinatus tear (SSP1, SSP2 disabled), the labrum
removed, the glenoid anteverted by 10 deg, a 20 N weight in the hand, and
ASFE judged by fixed limits measured at the cadaver protocol's 50 N (the
thesis's approach) instead of the load-dependent ones.  Outputs
``what_if_summary.csv`` (one row per case x method x pose),
``what_if_supraspinatus_tear.png`` (the README's worked what-if) and
``what_if_limits.png`` (load-dependent vs fixed 50 N limits).
"""

from __future__ import annotations

import csv

import numpy as np

import shoulder_drake as sd
from _plotting import parser, plt
from shoulder_drake.studies import elevation_study

METHODS = ("asfe", "sum-stress2")
CASES = {
    "intact": {},
    "supraspinatus tear": dict(disable=("SSP1", "SSP2")),
    "no labrum": dict(articular=sd.ArticularParameters(labrum=False)),
    "glenoid anteversion 10 deg": dict(articular=sd.ArticularParameters(version_rad=float(np.radians(10.0)))),
    "hand load 20 N": dict(hand_load_N=20.0),
}
DELTOID = tuple(f"DEL{k}" for k in range(1, 7))
CUFF = ("SSP1", "SSP2", "SSC1", "SSC2", "SSC3", "ISP1", "ISP2", "ISP3", "TMIN1", "TMIN2")


def group_force(study, row, ids) -> float:
    return float(sum(row.forces_N[study.ids.index(i)] for i in ids))


def main() -> None:
    args = parser(__doc__).parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    a = sd.load_anatomy()
    elev = np.radians(np.arange(0.0, 80.0 + 1e-9, 10.0))
    studies = {}
    for name, kw in CASES.items():
        studies[name] = elevation_study(a, elev, METHODS, **kw)
        print(f"{name}: {studies[name].timings_s['total']:.1f} s")
    studies["fixed 50 N limits"] = elevation_study(a, elev, "asfe", stability_compressions_N=(50.0,))
    with (args.out / "what_if_summary.csv").open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["case", "method", "elevation_deg", "force_status", "stable", "joint_reaction_N", "deltoid_N", "cuff_N",
                    "rc_supplement_fraction", "stability_ratio", "stability_limit", "translation_superior_mm",
                    "translation_anterior_mm", "equilibrium_status"])
        for name, st in studies.items():
            for r in st.rows:
                w.writerow([name, r.method, f"{r.elevation_deg:g}", r.force_status, r.stable, f"{r.joint_reaction_N:.1f}",
                            f"{group_force(st, r, DELTOID):.1f}", f"{group_force(st, r, CUFF):.1f}",
                            f"{r.rc_supplement_fraction:.3f}", f"{r.stability_ratio:.3f}",
                            f"{r.stability_limit:.3f}", f"{r.translation_superior_mm:.3f}",
                            f"{r.translation_anterior_mm:.3f}", r.equilibrium_status])

    # The worked what-if: supraspinatus tear against the intact shoulder.
    fig, axes = plt.subplots(2, 3, figsize=(14, 8), sharex=True)
    panels = (("deltoid force (N)", lambda st, r: group_force(st, r, DELTOID)),
              ("remaining cuff force (N)", lambda st, r: group_force(st, r, CUFF)),
              ("joint reaction (% BW, 75 kg)", lambda st, r: 100 * r.joint_reaction_bw),
              ("stability ratio / enforced limit", lambda st, r: r.stability_ratio / r.stability_limit),
              ("superior translation (mm)", lambda st, r: r.translation_superior_mm),
              ("anterior translation (mm)", lambda st, r: r.translation_anterior_mm))
    for ax, (label, f) in zip(axes.ravel(), panels):
        for j, m in enumerate(METHODS):
            for name, ls in (("intact", "-"), ("supraspinatus tear", "--")):
                st = studies[name]
                rows = st.method_rows(m)
                e = [r.elevation_deg for r in rows]
                ax.plot(e, [f(st, r) for r in rows], ls, marker="o", ms=3, color=f"C{j}", label=f"{m}, {name}")
                bad = [(r.elevation_deg, f(st, r)) for r in rows if r.equilibrium_status != "converged"]
                if bad:
                    ax.plot(*zip(*bad), "x", color=f"C{j}", ms=9)
        ax.set_ylabel(label)
        ax.axhline(0, color="0.7", lw=0.6)
    for ax in axes[-1]:
        ax.set_xlabel("GH elevation (deg)")
    axes[0, 0].legend(fontsize=7)
    fig.suptitle("What-if: supraspinatus tear (SSP1, SSP2 disabled) vs intact, scapular-plane elevation with the arm "
                 "weight; stability enforced with the contact model's limits (x = no seat)", fontsize=10)
    fig.tight_layout()
    fig.savefig(args.out / "what_if_supraspinatus_tear.png", dpi=110)

    # Load-dependent vs fixed 50 N limits (ASFE).
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.5))
    for name, color in (("intact", "C0"), ("fixed 50 N limits", "C3")):
        rows = studies[name].method_rows("asfe")
        e = np.array([r.elevation_deg for r in rows])
        ok = np.array([r.equilibrium_status == "converged" for r in rows])
        label = "load-dependent limits" if name == "intact" else name
        for ax, v in zip(axes, ([100 * r.rc_supplement_fraction for r in rows],
                                [r.stability_limit for r in rows],
                                [r.translation_anterior_mm for r in rows])):
            v = np.asarray(v)
            ax.plot(e, v, "-", color=color, label=label)
            ax.plot(e[ok], v[ok], "o", color=color)
            ax.plot(e[~ok], v[~ok], "x", color=color, ms=10)
    for ax, t in zip(axes, ("ASFE cuff supplement (% Fmax)", "enforced stability limit", "anterior translation (mm)")):
        ax.set_title(t, fontsize=9)
        ax.set_xlabel("GH elevation (deg)")
    axes[0].legend(fontsize=8)
    fig.suptitle("ASFE with limits taken at each reaction's compression vs fixed limits measured at 50 N "
                 "(x = the contact model finds no seat)", fontsize=10)
    fig.tight_layout()
    fig.savefig(args.out / "what_if_limits.png", dpi=110)
    print(f"wrote {args.out}/what_if_summary.csv, what_if_supraspinatus_tear.png, what_if_limits.png")


if __name__ == "__main__":
    main()
