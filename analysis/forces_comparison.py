"""Thesis chapter 4: the worked loading cases and the method comparison (ASFE vs QP criteria).

Part 1 (SPEC §3 table, thesis Figs. 25-30): 30 deg scapular-plane
elevation, +-9 N m in elevation and in plane of elevation (15 N at 0.6 m)
and +-9 N m axial torque.  ASFE's joint resultant and dominant segments are
printed next to the thesis's (which used epoxy-model moment arms; ours come
from wrapping over the MoBL-ARMS/MyoSuite meshes, so compare patterns), and
the same six loads are solved by every QP criterion with and without the
stability-ratio constraint (default limits: T1_stability_ratios.csv, Lippitt
1993 fit by Hasan et al. 2025).

Part 2: scapular-plane elevation 0-80 deg under the arm weight (35 N at
0.3 m, 2:1 rhythm): muscle forces, joint resultant, active segments,
co-contraction and stability ratio per method, as CSV tables and PNGs.

Usage: ``python analysis/forces_comparison.py --out analysis/figures``
"""

from __future__ import annotations

import csv
import time

import numpy as np

import shoulder_drake as sd
from _plotting import parser, plt
from shoulder_drake.forces import METHODS, ForceProblem, solve_forces
from shoulder_drake.forces.cases import THESIS_CASES, elevation_load, summarize, worked_case_load

FIELDS = ["case", "method", "stability", "status", "joint_reaction_N", "stability_ratio", "stable", "active",
          "rc_supplement", "cocontraction_elev", "cocontraction_plane", "cocontraction_axial", "dominant",
          "wall_time_s"]


def _row(s) -> list:
    return [s.case, s.method, s.stability, s.status, f"{s.joint_reaction_N:.1f}", f"{s.stability_ratio:.3f}",
            s.stable, s.active, f"{s.rc_supplement:.3f}", *(f"{c:.3f}" for c in s.co_contraction), s.dominant,
            f"{s.wall_time_s:.4f}"]


def main(argv=None) -> int:
    args = parser(__doc__).parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    a = sd.load_anatomy()
    t0 = time.perf_counter()
    pose30 = sd.Pose.from_degrees(0, 30, 0)
    paths30 = sd.wrap(a, pose30)
    rows = []
    print(f"{'case':12} {'thesis N':>8} {'ASFE N':>7} {'+ratio':>7}  ASFE dominant segments (N)  |  thesis dominant")
    for case, (action, thesis_N, thesis_dom) in THESIS_CASES.items():
        prob = ForceProblem.from_paths(a, paths30, worked_case_load(case, pose30))
        for method in METHODS:
            for stab in ("none", "ratio"):
                s = summarize(prob, solve_forces(prob, method, stab), case, stab)
                rows.append(s)
                if method == "asfe" and stab == "none":
                    plain = s
                if method == "asfe" and stab == "ratio":
                    print(f"{case:12} {thesis_N:8.0f} {plain.joint_reaction_N:7.0f} {s.joint_reaction_N:7.0f}  "
                          f"{plain.dominant:40} | {thesis_dom}"
                          f"{'' if plain.status == 'solved' else '  [' + plain.status + ']'}"
                          f"{'' if s.rc_supplement == 0 else f'  (+ratio: RC {100 * s.rc_supplement:.0f} %)'}")
    with open(args.out / "forces_worked_cases.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(FIELDS)
        w.writerows(_row(s) for s in rows)
    # Part 2: elevation sweep.
    elev = np.arange(0, 81, 10)
    poses = [sd.Pose.from_degrees(0, e, 0) for e in elev]
    sweep = sd.wrap_many(a, poses, progress=False)
    table: dict[tuple[str, str], list] = {}
    forces: dict[tuple[str, str], list] = {}
    t1 = time.perf_counter()
    for pose, paths in zip(poses, sweep):
        prob = ForceProblem.from_paths(a, paths, elevation_load(pose))
        for method in METHODS:
            for stab in ("none", "ratio"):
                sol = solve_forces(prob, method, stab)
                s = summarize(prob, sol, f"elevation {pose.degrees[1]:.0f}", stab)
                table.setdefault((method, stab), []).append(s)
                forces.setdefault((method, stab), []).append(sol.forces_N)
    t_cmp = time.perf_counter() - t1
    with open(args.out / "forces_elevation_comparison.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(FIELDS)
        for lst in table.values():
            w.writerows(_row(s) for s in lst)
    ids = a.muscle_ids
    fig, axes = plt.subplots(2, len(METHODS), figsize=(4.8 * len(METHODS), 9), sharex=True)
    for col, method in enumerate(METHODS):
        for row, stab in enumerate(("none", "ratio")):
            ax = axes[row, col]
            Fm = np.array(forces[(method, stab)])
            for k in np.argsort(-Fm.max(0))[:8]:
                ax.plot(elev, Fm[:, k], label=ids[k])
            ax.set_title(f"{method} ({'stability-ratio constrained' if stab == 'ratio' else 'unconstrained'})",
                         fontsize=9)
            ax.legend(fontsize=6, ncol=2)
            ax.set_ylabel("force (N)")
    for ax in axes[-1]:
        ax.set_xlabel("GH elevation (deg)")
    fig.suptitle("Muscle forces during scapular-plane elevation, arm weight 35 N at 0.3 m (8 largest per method)")
    fig.tight_layout()
    fig.savefig(args.out / "forces_elevation_muscles.png", dpi=100)
    fig, axes = plt.subplots(1, 4, figsize=(22, 5))
    for (method, stab), lst in table.items():
        ls = "-" if stab == "none" else "--"
        axes[0].plot(elev, [s.joint_reaction_N for s in lst], ls, label=f"{method} {stab}")
        axes[1].plot(elev, [s.active for s in lst], ls, label=f"{method} {stab}")
        axes[2].plot(elev, [np.nansum(s.co_contraction) for s in lst], ls, label=f"{method} {stab}")
        axes[3].plot(elev, [s.stability_ratio for s in lst], ls, label=f"{method} {stab}")
    for ax, t in zip(axes, ("joint resultant (N)", "active segments (> 1 N)",
                            "co-contraction: self-cancelling moment / |M_ext| (sum of axes)", "stability ratio")):
        ax.set_title(t)
        ax.set_xlabel("GH elevation (deg)")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(args.out / "forces_elevation_summary.png", dpi=100)
    print(f"comparison of {len(poses)} poses x {len(METHODS) * 2} method variants: {t_cmp:.2f} s; "
          f"total {time.perf_counter() - t0:.1f} s")
    for (method, stab), lst in table.items():
        print(f"  {method:16} {stab:5}: resultant {' '.join(f'{s.joint_reaction_N:4.0f}' for s in lst)} N; "
              f"co-contraction {' '.join(f'{np.nansum(s.co_contraction):.2f}' for s in lst)}; "
              f"statuses {sorted(set(s.status for s in lst))}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
