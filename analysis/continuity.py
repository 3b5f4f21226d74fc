"""Continuity of the study's outputs with pose (issue 13): a fine elevation study, every method, every jump named.

Runs the integrated study (``shoulder_drake.elevation_study``) at every
``--step-deg`` (default 1 deg) from 0 to 90 deg with every force method, and
lists each jump between neighbouring poses -- a reaction change above 15 %
of the larger reaction (or 40 N), or a segment force change above 10 % of
its Fmax -- with its causes (:func:`shoulder_drake.studies.continuity.find_jumps`).
Each jump's interval is then resampled in ``--substeps`` steps
(:func:`~shoulder_drake.studies.continuity.refine_jumps`): a change that no
sub-step carries more than half of is a steep slope, ``continuous when
refined``, not a discontinuity; ``refined_share`` in the CSV is that share.

Writes into ``--out`` (default ``analysis/figures/continuity``):
``continuity.png`` (joint reaction by method with the jumps marked, ASFE's
cuff supplement, the five largest forces of ASFE and of sum-activation3),
``continuity_jumps.csv`` (one row per jump), ``continuity_rows.csv`` (the
study's rows) and ``continuity_summary.json`` (largest jump per method and
its cause, counts); prints the summary.
"""

from __future__ import annotations

import csv
import math
from collections import Counter

import numpy as np

import shoulder_drake as sd
from _plotting import parser, plt
from shoulder_drake._json import dumps
from shoulder_drake.studies.continuity import CONTINUOUS, REAL_CAUSES, REFINED_SHARE_MAX, find_jumps, refine_jumps


def main(argv=None) -> int:
    ap = parser(__doc__)
    ap.set_defaults(out=None)
    ap.add_argument("--step-deg", type=float, default=1.0, metavar="DEG", help="pose step (default 1)")
    ap.add_argument("--max-deg", type=float, default=90.0, metavar="DEG", help="last elevation (default 90)")
    ap.add_argument("--hand-load-N", type=float, default=0.0, metavar="N", help="weight in the hand (default 0)")
    ap.add_argument("--substeps", type=int, default=4, metavar="N",
                    help="resample each jump's interval in N sub-steps, 3 levels deep, to tell a steep slope "
                         "from a discontinuity (default 4; 0: do not)")
    ap.add_argument("--disable", default="", help="segments or muscles that cannot act (e.g. supraspinatus)")
    args = ap.parse_args(argv)
    from pathlib import Path

    out = args.out or Path("analysis/figures/continuity")
    out.mkdir(parents=True, exist_ok=True)
    a = sd.load_anatomy()
    el = np.radians(np.arange(0.0, args.max_deg + 1e-9, args.step_deg))
    st = sd.elevation_study(a, el, sd.METHODS, hand_load_N=args.hand_load_N, disable=args.disable)
    st.write_tables(out)
    (out / "elevation.csv").replace(out / "continuity_rows.csv")
    (out / "elevation.json").replace(out / "continuity_rows.json")
    jumps = find_jumps(st)
    if args.substeps and jumps:
        # Resample every jump's interval: a steep slope spreads over the sub-steps, a discontinuity does not.
        def resample(methods, elevations_rad):
            return sd.elevation_study(a, elevations_rad, methods, hand_load_N=args.hand_load_N, disable=args.disable)

        jumps = refine_jumps(jumps, resample, substeps=args.substeps)
    cols = ["method", "from_deg", "to_deg", "reaction_from_N", "reaction_to_N", "reaction_jump", "segment",
            "segment_change_fraction_of_fmax", "causes", "refined_share", "explained"]
    with open(out / "continuity_jumps.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        for j in jumps:
            w.writerow([j.method, f"{math.degrees(j.elevation_from_rad):g}", f"{math.degrees(j.elevation_to_rad):g}",
                        f"{j.joint_reaction_from_N:.1f}", f"{j.joint_reaction_to_N:.1f}", j.reaction_jump, j.segment,
                        f"{j.segment_change_fraction:.3f}", "; ".join(j.causes),
                        "" if j.refined_share is None else f"{j.refined_share:.3f}", j.explained])
    summary = {"step_deg": args.step_deg, "hand_load_N": args.hand_load_N, "disable": args.disable,
               "rule": "jump: |dR| > max(0.15 max(R), 40 N) or |dF_i| > 0.10 Fmax_i between neighbouring poses",
               "real_causes": list(REAL_CAUSES), "substeps": args.substeps,
               "continuous_when_refined": f"{CONTINUOUS!r}: no sub-step carries more than {REFINED_SHARE_MAX:g} "
                                          "of the change (a steep slope, not a discontinuity)",
               "version": sd.__version__, "anatomy": a.identifier, "methods": {}}
    lines = [f"{'method':16s} {'jumps':>5s} {'unexplained by the model':>25s}  largest reaction jump"]
    for m in sd.METHODS:
        rows = st.method_rows(m)
        R = np.array([r.joint_reaction_N for r in rows])
        dR = np.abs(np.diff(R))
        k = int(np.argmax(dR))
        js = [j for j in jumps if j.method == m]
        big = next((j for j in js if abs(j.elevation_to_rad - rows[k + 1].elevation_rad) < 1e-12), None)
        statuses = Counter(r.force_status for r in rows)
        summary["methods"][m] = {
            "jumps": len(js), "jumps_not_explained_by_the_model": sum(not j.explained for j in js),
            "continuous_when_refined": sum(CONTINUOUS in j.causes for j in js),
            "largest_reaction_jump_N": float(dR[k]), "at_deg": [float(np.degrees(rows[k].elevation_rad)),
                                                                 float(np.degrees(rows[k + 1].elevation_rad))],
            "largest_reaction_jump_causes": list(big.causes) if big else ["below the jump limit"],
            "largest_segment_jump_fraction_of_fmax": max((j.segment_change_fraction for j in js), default=0.0),
            "causes": dict(Counter(c for j in js for c in j.causes)), "force_statuses": dict(statuses),
        }
        s = summary["methods"][m]
        lines.append(f"{m:16s} {len(js):5d} {s['jumps_not_explained_by_the_model']:25d}  {dR[k]:6.1f} N at "
                     f"{s['at_deg'][0]:g}->{s['at_deg'][1]:g} deg ({', '.join(s['largest_reaction_jump_causes'])})")
    (out / "continuity_summary.json").write_text(dumps(summary) + "\n")

    fig, axes = plt.subplots(2, 2, figsize=(13, 8.5))
    ax = axes[0, 0]
    for m in sd.METHODS:
        rows = st.method_rows(m)
        e = [r.elevation_deg for r in rows]
        line, = ax.plot(e, [r.joint_reaction_N for r in rows], "-", lw=1.2, label=m)
        for j in (j for j in jumps if j.method == m and j.reaction_jump):
            ax.axvspan(math.degrees(j.elevation_from_rad), math.degrees(j.elevation_to_rad), color=line.get_color(),
                       alpha=0.25, lw=0)
    ax.set_xlabel("GH elevation (deg)")
    ax.set_ylabel("joint reaction (N)")
    ax.set_title("joint reaction; shaded: reaction jumps between neighbouring poses", fontsize=9)
    ax.legend(fontsize=7)
    ax = axes[0, 1]
    rows = st.method_rows("asfe")
    ax.plot([r.elevation_deg for r in rows], [100 * r.rc_supplement_fraction for r in rows], "k-")
    ax.set_xlabel("GH elevation (deg)")
    ax.set_ylabel("ASFE rotator-cuff ground level (% Fmax)")
    ax.set_title("ASFE's cuff supplement (refined between 1 % ladder levels)", fontsize=9)
    for ax, m in zip(axes[1], ("asfe", "sum-activation3")):
        rows = st.method_rows(m)
        F = np.array([r.forces_N for r in rows])
        top = np.argsort(-F.max(axis=0))[:5]
        for i in top:
            ax.plot([r.elevation_deg for r in rows], F[:, i], "-", lw=1.2, label=st.ids[i])
        ax.set_xlabel("GH elevation (deg)")
        ax.set_ylabel("force (N)")
        ax.set_title(f"{m}: the five largest segment forces", fontsize=9)
        ax.legend(fontsize=7)
    what = f", hand load {args.hand_load_N:g} N" if args.hand_load_N else ""
    what += f", disabled {args.disable}" if args.disable else ""
    fig.suptitle(f"Continuity with pose: scapular-plane elevation every {args.step_deg:g} deg{what}; "
                 f"jumps listed in continuity_jumps.csv with their causes", fontsize=10)
    fig.tight_layout()
    fig.savefig(out / "continuity.png", dpi=110)
    plt.close(fig)
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
