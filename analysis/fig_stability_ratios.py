"""Thesis Figure 35 role: stability ratios of the contact model, polar plot against published values.

Eight-direction concavity-compression stability ratios (50 N compression,
displacement-controlled peak shear; `shoulder_drake.contact.stability`)
with and without the labrum, against the reference collection
(`shoulder_drake/data/reference/T1_stability_ratios.csv`): the Lippitt 1993
fit of Hasan et al. 2025 (rows T1-004..011, direction labels tentative),
Lippitt's 0.60 upper bound and Kawakami/Yamamoto anterior-sector values.
Also writes the contact-pressure map over the glenoid for a 400 N
compression with 80 N superior shear.  Outputs
``fig_stability_ratios.png``, ``stability_ratios.csv``,
``fig_contact_pressure.png``.
"""

from __future__ import annotations

import csv
from importlib import resources

import numpy as np

import shoulder_drake as sd
from _plotting import parser, plt
from shoulder_drake.contact import ArticularParameters, build_plant, solve_equilibrium, stability_ratios

ANGLE = {"superior": 0, "antero-superior": 45, "anterior": 90, "antero-inferior": 135, "inferior": 180,
         "postero-inferior": 225, "posterior": 270, "postero-superior": 315}


def _reference():
    path = resources.files("shoulder_drake") / "data" / "reference" / "T1_stability_ratios.csv"
    with path.open() as fh:
        return list(csv.DictReader(fh))


def main(argv=None) -> int:
    args = parser(__doc__).parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    a = sd.load_anatomy()
    cp = build_plant(a)
    intact = stability_ratios(cp, processes=2)
    bare = stability_ratios(build_plant(a, ArticularParameters(labrum=False)), processes=2)
    with open(args.out / "stability_ratios.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["direction", "angle_deg", "ratio_labrum", "ratio_no_labrum", "reduction"])
        for name, r1, r0, ang in zip(intact.names, intact.ratios, bare.ratios, np.degrees(intact.angles_rad)):
            w.writerow([name, f"{ang:.0f}", f"{r1:.3f}", f"{r0:.3f}", f"{1 - r0 / r1:.3f}"])
    ref = _reference()
    fit = [(float(r["x_value"]), float(r["value"])) for r in ref if r["quantity"] == "stability_ratio_fit"]
    fig = plt.figure(figsize=(7.5, 7.5))
    ax = fig.add_subplot(projection="polar")
    ax.set_theta_zero_location("N")
    ax.set_theta_direction(-1)  # superior at the top, anterior to the right
    close = lambda v: np.r_[v, v[:1]]  # noqa: E731
    ax.plot(close(intact.angles_rad), close(intact.ratios), "k-o", label="model, labrum")
    ax.plot(close(bare.angles_rad), close(bare.ratios), "k--s", label="model, no labrum")
    ax.plot(close(np.radians([f[0] for f in fit])), close(np.array([f[1] for f in fit])), "-", color="tab:blue",
            label="Lippitt 1993 fit (Hasan et al. 2025; labels tentative)")
    for r in ref:
        if r["quantity"] == "stability_ratio" and r["item"] in ANGLE and "intact" in (r["conditions"] + r["notes"]):
            ax.plot(np.radians(ANGLE[r["item"]]), float(r["value"]), "^", color="tab:orange")
    ax.plot([], [], "^", color="tab:orange", label="Kawakami / Yamamoto, intact")
    ax.plot(np.linspace(0, 2 * np.pi, 100), np.full(100, 0.60), ":", color="tab:red", label="Lippitt 1993 upper bound")
    ax.set_xticks(np.radians(list(ANGLE.values())), [k.replace("-", "-\n") for k in ANGLE], fontsize=8)
    ax.set_ylim(0, 0.8)
    ax.legend(loc="lower left", bbox_to_anchor=(-0.15, -0.2), fontsize=8)
    ax.set_title("Stability ratios, 50 N compression (shear/compression at dislocation)", fontsize=10)
    fig.tight_layout()
    fig.savefig(args.out / "fig_stability_ratios.png", dpi=110)
    # Contact pressure over the glenoid.
    n, s, an = cp.articular.normal, cp.articular.superior, cp.articular.anterior
    e = solve_equilibrium(cp, np.eye(3), -400 * n + 80 * s)
    cp.set_pose(np.eye(3), e.translation_J_m)
    fig, ax = plt.subplots(figsize=(6.5, 7))
    vmax = max(float(ps.pressure_Pa.max()) for ps in cp.pressure_surfaces()) * 1e-6
    for ps in cp.pressure_surfaces():
        V = ps.vertices_J_m
        tpc = ax.tripcolor(V @ an * 1e3, V @ s * 1e3, ps.triangles, ps.pressure_Pa * 1e-6, shading="gouraud",
                           cmap="viridis", vmin=0.0, vmax=vmax)
    rim = cp.articular.outline_2d * 1e3
    ax.plot(np.r_[rim[:, 1], rim[0, 1]], np.r_[rim[:, 0], rim[0, 0]], "w-", lw=1)
    fig.colorbar(tpc, ax=ax, label="pressure (MPa)")
    ax.set_aspect("equal")
    ax.set_xlabel("anterior (mm)")
    ax.set_ylabel("superior (mm)")
    ax.set_title(f"Contact pressure, 400 N compression + 80 N superior shear\n(head moved "
                 f"{e.translation_mm[0]:+.2f} mm superior; area {e.contact_area_m2 * 1e6:.0f} mm², "
                 f"peak {e.peak_pressure_Pa * 1e-6:.1f} MPa)", fontsize=9)
    fig.tight_layout()
    fig.savefig(args.out / "fig_contact_pressure.png", dpi=110)
    print("ratios (labrum):", {k: round(v, 3) for k, v in intact.as_dict().items()})
    print("ratios (no labrum):", {k: round(v, 3) for k, v in bare.as_dict().items()})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
