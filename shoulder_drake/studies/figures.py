"""Figures of the elevation study (thesis Figs. 38-40): joint reaction, head translations, cuff supplement."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .elevation import ElevationStudy


def write_figures(study: ElevationStudy, out: Path) -> list[Path]:
    """PNG figures into ``out``; one curve per method, failed equilibria marked with crosses."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    methods = list(dict.fromkeys(r.method for r in study.rows))
    paths = []
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for m in methods:
        rows = study.method_rows(m)
        ax.plot([r.elevation_deg for r in rows], [100 * r.joint_reaction_bw for r in rows], "-o", label=m)
    ax.set_xlabel("GH elevation (deg)")
    ax.set_ylabel(f"joint reaction (% body weight, {study.parameters.get('body_mass_kg', 0):g} kg)")
    ax.set_title("Glenohumeral joint reaction (thesis Fig. 38); in vivo up to 238 % BW in\n"
                 "straight-arm flexion/abduction (Bergmann et al. 2011, reference collection)", fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    paths.append(out / "fig38_joint_reaction.png")
    fig.savefig(paths[-1], dpi=110)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5))
    for m in methods:
        rows = study.method_rows(m)
        e = np.array([r.elevation_deg for r in rows])
        ok = np.array([r.equilibrium_status == "converged" for r in rows])
        for ax, key in zip(axes, ("translation_superior_mm", "translation_anterior_mm")):
            v = np.array([getattr(r, key) for r in rows])
            line, = ax.plot(e[ok], v[ok], "-o", label=m)
            ax.plot(e[~ok], v[~ok], "x", color=line.get_color(), ms=9)
    for ax, t in zip(axes, ("superior (+) / inferior (-)", "anterior (+) / posterior (-)")):
        ax.set_xlabel("GH elevation (deg)")
        ax.set_ylabel("head translation (mm)")
        ax.set_title(f"{t} (thesis Fig. 39); x = no seat (dislocated)", fontsize=9)
        ax.axhline(0, color="0.7", lw=0.6)
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    paths.append(out / "fig39_translations.png")
    fig.savefig(paths[-1], dpi=110)
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for m in methods:
        rows = study.method_rows(m)
        ax.plot([r.elevation_deg for r in rows], [100 * r.rc_supplement_fraction for r in rows], "-o", label=m)
    ax.set_xlabel("GH elevation (deg)")
    ax.set_ylabel("rotator-cuff ground level (% Fmax)")
    ax.set_title("Supplementary rotator-cuff activity (thesis Fig. 40; ASFE only)", fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    paths.append(out / "fig40_rc_supplement.png")
    fig.savefig(paths[-1], dpi=110)
    # Fig. 36: elevation moment arms at the study's poses.
    if study.moment_arms_m is not None:
        elev = np.array(study.parameters.get("elevations_deg", []))
        fig, ax = plt.subplots(figsize=(9, 5))
        for k, mid in enumerate(study.ids):
            ax.plot(elev, study.moment_arms_m[:, k, 0] * 1e3, label=mid, lw=1)
        ax.axhline(0, color="0.7", lw=0.6)
        ax.set_xlabel("GH elevation (deg)")
        ax.set_ylabel("elevation moment arm (mm, + abducts)")
        ax.set_title("Moment arms along the study (thesis Fig. 36)", fontsize=9)
        ax.legend(fontsize=6, ncol=4)
        fig.tight_layout()
        paths.append(out / "fig36_moment_arms.png")
        fig.savefig(paths[-1], dpi=110)
    # Fig. 37: forces of the muscles with EMG data, with the reported activity pattern.
    groups = {"supraspinatus": ("SSP1", "SSP2"), "middle deltoid": ("DEL2", "DEL3", "DEL4"),
              "infraspinatus": ("ISP1", "ISP2", "ISP3"), "subscapularis": ("SSC1", "SSC2", "SSC3"),
              "anterior deltoid": ("DEL1",), "posterior deltoid": ("DEL5", "DEL6")}
    fig, axes = plt.subplots(2, 3, figsize=(13, 7), sharex=True)
    for ax, (title, segs) in zip(axes.ravel(), groups.items()):
        for m in methods:
            rows = study.method_rows(m)
            f = [sum(r.forces_N[study.ids.index(s_)] for s_ in segs) for r in rows]
            ax.plot([r.elevation_deg for r in rows], f, "-o", ms=3, label=m)
        ax.set_title(title, fontsize=9)
        ax.set_ylabel("force (N)")
    for ax in axes[-1]:
        ax.set_xlabel("GH elevation (deg)")
    axes[0, 0].legend(fontsize=7)
    fig.suptitle("Muscle forces through elevation (thesis Fig. 37). EMG (reference T6): supraspinatus and middle "
                 "deltoid active from the start and highest (Wickham et al. 2010);\nsuperior subscapularis active "
                 "in scapular-plane elevation (PET, J Anat 2010); infraspinatus/subscapularis activity rises with "
                 "load (Reed et al.)", fontsize=8)
    fig.tight_layout()
    paths.append(out / "fig37_muscle_forces.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close("all")
    return paths


__all__ = ["write_figures"]
