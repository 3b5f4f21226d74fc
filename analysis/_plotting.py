"""Shared helpers for the analysis scripts (argument parsing, panels)."""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def parser(doc: str) -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=doc.strip().splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("analysis/figures"), help="output folder")
    return ap


def panel_grid(n: int, ncols: int = 6, size: tuple[float, float] = (3.0, 2.3)):
    nrows = -(-n // ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(size[0] * ncols, size[1] * nrows), squeeze=False)
    for ax in axes.ravel()[n:]:
        ax.axis("off")
    return fig, axes.ravel()[:n]


def moment_arm_figure(anatomy, deg, poses, axis: str, notes: dict, xlabel: str, ylabel: str, title: str,
                      out_stem: Path, angle_label: str) -> str:
    """Sweep, identity check and 27-panel figure + CSV of one moment-arm component.

    Returns a one-line summary of the identity check.
    """
    import csv

    import numpy as np

    import shoulder_drake as sd

    j = ("elevation", "plane_of_elevation", "axial_rotation").index(axis)
    sweep = sd.wrap_many(anatomy, poses)
    ident = sd.moment_arm_identity(anatomy, poses[::5], axis=axis, step_rad=np.radians(0.2))
    M = np.array([mp.moment_arms_m[:, j] for mp in sweep]) * 1e3
    fig, axes = panel_grid(len(anatomy.muscles))
    for k, ax in enumerate(axes):
        mid = anatomy.muscle_ids[k]
        ax.plot(deg, M[:, k], "k-", lw=1.4)
        ax.plot(deg[::5], ident.excursion_m[:, k] * 1e3, "o", color="0.6", ms=3)
        for x, mp in zip(deg, sweep):
            if mp[mid].route_event == "route_change":
                ax.axvline(x, color="r", lw=0.6)
        ax.axhline(0, color="0.7", lw=0.6)
        ax.set_title(mid + (f"  {notes[mid]}" if mid in notes else ""), fontsize=8)
        ax.tick_params(labelsize=7)
    axes[0].set_xlabel(xlabel, fontsize=7)
    axes[0].set_ylabel(ylabel, fontsize=7)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(out_stem.with_suffix(".png"), dpi=110)
    with open(out_stem.with_suffix(".csv"), "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow([angle_label] + [f"{m}_mm" for m in anatomy.muscle_ids])
        for x, row in zip(deg, M):
            w.writerow([x] + [f"{v:.3f}" for v in row])
    err, worst, pose = ident.worst()
    return f"identity worst {err * 1e3:.3f} mm ({worst} at {tuple(round(v) for v in pose.degrees)} deg)"


__all__ = ["parser", "panel_grid", "plt", "moment_arm_figure"]
