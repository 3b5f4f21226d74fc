"""Moment arms against the published bands (issue 12): T8 curves, Fmax-weighted muscles, +-5 mm.

Published curves (``shoulder_drake/data/reference/T8_moment_arm_curves.csv``,
digitised at 15 deg steps from the re-plots in Hik & Ackland 2019, J Anat):
scapular-plane elevation 15-90 deg from Kuechle et al. 1997 (J Shoulder
Elbow Surg 6:429-439), Liu et al. 1997 (Clin Biomech 12:32-38) and Hughes
et al. 1998; axial rotation at the side, -60..60 deg (+ internal), from
Kuechle et al. 2000 (Clin Biomech 15:322-329).

The rule (issue 12; :mod:`shoulder_drake.wrapping.bands`): at each
(plane, muscle, angle) the band is the range over the studies widened by
+-5 mm; the model's muscle value is the Fmax-weighted mean of its segments'
moment arms (elevation component in scaption, + abducts; axial component
in rotation, + internal).  Wrong sign: every study agrees on the sign with
|value| >= 5 mm and the model has the other.  Also the thesis's statement
that the biceps long head (BICL) abducts in the scapular plane at 0-60 deg.

The default model is the one joint: the warped scapula, the articular
obstacles and the sheaths.  ``--bare`` checks the model before issue 12
instead (``load_anatomy(warp_scapula=False)``, ``WrapOptions(articular=None,
sheaths=False, origin_clearance_m=5e-3)``), written by default to
``analysis/figures/moment_arm_bands_bare``.

Writes into ``--out`` (default ``analysis/figures/moment_arm_bands``):
``moment_arm_bands_<muscle>.png`` (one per muscle, both planes where T8 has
them: model every ``--step-deg`` as a line, the verdict values at the T8
angles as dots, each study, the shaded band), ``moment_arm_bands_overview.png``,
``moment_arm_bands.csv`` (one row per plane, muscle, angle) and
``moment_arm_bands_summary.json`` (fractions, counts, wrong-sign cases,
BICL check); prints the summary table.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

import shoulder_drake as sd
from _plotting import panel_grid, parser, plt
from shoulder_drake._json import dumps
from shoulder_drake.wrapping.bands import PLANES, ROW_COLUMNS, BandCheck, moment_arm_bands, read_t8

XLABEL = {"scaption": "GH elevation, scapular plane (deg)", "rotation": "axial rotation at the side (deg, + internal)"}
YLABEL = {"scaption": "moment arm (mm, + abducts)", "rotation": "moment arm (mm, + internal)"}
STUDY_STYLE = {"kuechle1997": ("s", "tab:blue"), "liu1997": ("^", "tab:green"), "hughes1998": ("D", "tab:purple"),
               "kuechle2000": ("s", "tab:blue")}
CITATION = ("T8: Kuechle et al. 1997, Liu et al. 1997, Hughes et al. 1998 (scaption); Kuechle et al. 2000 "
            "(rotation); digitised from Hik & Ackland 2019. Band: range over studies +-5 mm.")


def _slug(muscle: str) -> str:
    return muscle.replace(" ", "_")


def _panel(ax, check: BandCheck, rows, plane: str, muscle: str) -> None:
    recs = check.select(plane, muscle)
    deg = np.degrees([r.angle_rad for r in recs])
    lo = np.array([r.band_lo_m for r in recs]) * 1e3
    hi = np.array([r.band_hi_m for r in recs]) * 1e3
    ax.fill_between(deg, lo, hi, color="0.85", zorder=0, label="band (studies +-5 mm)")
    for study in dict.fromkeys(r.study for r in rows if r.plane == plane and r.muscle == muscle):
        pts = sorted((r.angle_rad, r.moment_arm_m) for r in rows
                     if r.plane == plane and r.muscle == muscle and r.study == study)
        mk, col = STUDY_STYLE.get(study, ("o", "tab:gray"))
        ax.plot(np.degrees([p[0] for p in pts]), [p[1] * 1e3 for p in pts], "--", marker=mk, color=col, ms=4, lw=0.9,
                label=study)
    c = check.curve(plane, muscle)
    cd = np.degrees(c.angles_rad)
    ax.plot(cd, c.moment_arm_m * 1e3, "k-", lw=1.4, label="model (Fmax-weighted)")
    bad = ~np.asarray(c.converged)
    if bad.any():
        ax.plot(cd[bad], c.moment_arm_m[bad] * 1e3, "x", color="tab:orange", ms=6, label="not converged")
    vals = np.array([r.model_m for r in recs]) * 1e3
    inb = np.array([r.in_band for r in recs])
    ax.plot(deg[inb], vals[inb], "o", color="k", ms=5, label="model at T8 angle: in band")
    ax.plot(deg[~inb], vals[~inb], "o", mfc="white", mec="tab:red", mew=1.5, ms=6, label="out of band")
    for r in recs:
        if not r.sign_ok:
            ax.annotate("sign", (math.degrees(r.angle_rad), r.model_m * 1e3), fontsize=6, color="tab:red",
                        xytext=(3, -9), textcoords="offset points")
    ax.axhline(0, color="0.6", lw=0.6)
    k, n = check.count(plane, muscle)
    ax.set_title(f"{muscle}, {plane}: {k}/{n} in band", fontsize=9)
    ax.set_xlabel(XLABEL[plane], fontsize=8)
    ax.set_ylabel(YLABEL[plane], fontsize=8)
    ax.tick_params(labelsize=7)


def _muscles(check: BandCheck) -> list[str]:
    return list(dict.fromkeys(r.muscle for r in check.records))


def _figures(check: BandCheck, out: Path) -> list[Path]:
    rows = read_t8()
    written = []
    for m in _muscles(check):
        planes = [p for p in PLANES if check.select(p, m)]
        fig, axes = plt.subplots(1, len(planes), figsize=(5.2 * len(planes), 4.0), squeeze=False)
        for ax, p in zip(axes[0], planes):
            _panel(ax, check, rows, p, m)
        axes[0][0].legend(fontsize=6, loc="best")
        fig.suptitle(f"{m}: model against the published moment arms", fontsize=10)
        fig.text(0.01, 0.005, CITATION, fontsize=6, color="0.3")
        fig.tight_layout(rect=(0, 0.03, 1, 1))
        path = out / f"moment_arm_bands_{_slug(m)}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)
    pairs = [(p, m) for p in PLANES for m in _muscles(check) if check.select(p, m)]
    fig, axes = panel_grid(len(pairs) + bool(check.biceps), ncols=5, size=(3.6, 2.9))
    for ax, (p, m) in zip(axes, pairs):
        _panel(ax, check, rows, p, m)
    axes[0].legend(fontsize=5, loc="best")
    if check.biceps:
        ax = axes[len(pairs)]
        deg = [math.degrees(b.angle_rad) for b in check.biceps]
        ax.axhspan(0, max(5.0, max(b.moment_arm_m * 1e3 for b in check.biceps) + 2), color="0.85", zorder=0)
        ax.plot(deg, [b.moment_arm_m * 1e3 for b in check.biceps], "ko-", ms=4)
        ax.axhline(0, color="0.6", lw=0.6)
        ax.set_title("biceps long head (BICL), scaption: " + ("abducts" if check.biceps_abducts
                                                              else "thesis statement fails"), fontsize=8)
        ax.set_xlabel(XLABEL["scaption"], fontsize=8)
        ax.set_ylabel(YLABEL["scaption"], fontsize=8)
        ax.text(0.02, 0.97, "grey: thesis, abducts at 0-60 deg", transform=ax.transAxes, va="top", fontsize=6)
        ax.tick_params(labelsize=7)
    fr = check.fractions
    fig.suptitle(f"Moment arms in the T8 bands: {fr['overall']:.0%} overall (scaption {fr['scaption']:.0%}, "
                 f"rotation {fr['rotation']:.0%}); anatomy {check.anatomy_id}. " + CITATION, fontsize=8)
    fig.tight_layout(rect=(0, 0, 1, 0.97))
    path = out / "moment_arm_bands_overview.png"
    fig.savefig(path, dpi=100)
    plt.close(fig)
    written.append(path)
    return written


def summary_lines(check: BandCheck) -> list[str]:
    """The printed summary table."""
    lines = ["| plane | muscle | in band | fraction |", "|---|---|---|---|"]
    for plane, ms in check.per_muscle().items():
        for m, (k, n) in ms.items():
            lines.append(f"| {plane} | {m} | {k}/{n} | {k / n:.0%} |")
        k, n = check.count(plane)
        lines.append(f"| **{plane}** | all | {k}/{n} | {k / n:.0%} |")
    k, n = check.count()
    lines.append(f"| **overall** | all | {k}/{n} | {k / n:.0%} |")
    lines.append("")
    lines.append(f"wrong sign ({len(check.wrong_sign)}):")
    for r in check.wrong_sign:
        st = ", ".join(f"{s} {v * 1e3:+.1f}" for s, v in zip(r.studies, r.study_values_m))
        lines.append(f"  {r.plane} {r.muscle} at {math.degrees(r.angle_rad):g} deg: model {r.model_m * 1e3:+.1f} mm, "
                     f"{st} mm")
    lines.append("BICL abducts in the scapular plane at 0-60 deg (thesis): "
                 + ("holds" if check.biceps_abducts else "does NOT hold"))
    for b in check.biceps:
        lines.append(f"  {math.degrees(b.angle_rad):3.0f} deg: {b.moment_arm_m * 1e3:+.1f} mm "
                     f"({'abducts' if b.abducts else 'adducts'})")
    diffs = check.curve_differences(1e-4)
    if diffs:
        lines.append(f"curve sweep differs from the verdict sweep by > 0.1 mm at {len(diffs)} points "
                     f"(route taken depends on the sampling):")
        for d in diffs:
            lines.append(f"  {d['plane']} {d['muscle']} at {math.degrees(d['angle_rad']):g} deg: verdict "
                         f"{d['verdict_m'] * 1e3:+.2f} mm, curve {d['curve_m'] * 1e3:+.2f} mm")
    return lines


def main(argv=None) -> int:
    ap = parser(__doc__)
    ap.set_defaults(out=Path("analysis/figures/moment_arm_bands"))
    ap.add_argument("--step-deg", type=float, default=5.0, metavar="DEG",
                    help="sampling of the model curves in the figures (default 5)")
    ap.add_argument("--processes", type=int, default=1, help="worker processes of the sweeps")
    ap.add_argument("--bare", action="store_true",
                    help="the model before issue 12, for comparison: rigidly registered scapula, bare bone meshes, "
                         "no sheaths")
    args = ap.parse_args(argv)
    if args.bare and args.out == Path("analysis/figures/moment_arm_bands"):
        args.out = Path("analysis/figures/moment_arm_bands_bare")
    args.out.mkdir(parents=True, exist_ok=True)
    anatomy = sd.load_anatomy(warp_scapula=not args.bare)
    options = sd.WrapOptions(articular=None, sheaths=False, origin_clearance_m=5e-3) if args.bare else None
    check = moment_arm_bands(anatomy, options, processes=args.processes, step_rad=math.radians(args.step_deg))
    with open(args.out / "moment_arm_bands.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(ROW_COLUMNS))
        w.writeheader()
        w.writerows(check.rows())
    summary = {"rule": "band = [min(studies) - 5 mm, max(studies) + 5 mm] at each (plane, muscle, angle); model = "
                       "Fmax-weighted mean of the segments' moment arms (scaption: elevation component, + abducts; "
                       "rotation: axial component, + internal)",
               "t8_sources": sorted({r.source for r in read_t8()}),
               "digitised_from": "Hik & Ackland 2019, J Anat (re-plots of the primaries, 15 deg steps, about +-1 mm)",
               "curve_step_deg": args.step_deg, "version": sd.__version__,
               "model": ("bare: load_anatomy(warp_scapula=False), "
                         "WrapOptions(articular=None, sheaths=False, origin_clearance_m=5e-3)"
                         if args.bare else "default: the one joint (warped scapula, articular obstacles, sheaths)"),
               **check.summary()}
    (args.out / "moment_arm_bands_summary.json").write_text(dumps(summary) + "\n")
    _figures(check, args.out)
    print("\n".join(summary_lines(check)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
