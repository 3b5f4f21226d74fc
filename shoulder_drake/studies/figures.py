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
    plt.close("all")
    return paths


__all__ = ["write_figures"]
