"""Views of the default anatomy in frame J: bones, excluded regions, attachments.

Reproduces the role of the thesis's Figure 10/12 (bone frames and muscle
attachments, Table 3) for our registered meshes: front (from anterior),
side (from lateral) and top (from superior) orthographic views.  The
acromion (orange) and coracoid (purple) are drawn in colour: they are not
wrapping surfaces.  Each attachment is labelled with its segment id;
insertions are squares, origins circles; the glenoid rim (articular
placement) is the green loop.

Usage: ``python analysis/fig_anatomy.py --out analysis/figures``
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import PolyCollection  # noqa: E402

import shoulder_drake as sd  # noqa: E402
from shoulder_drake.anatomy.bones import REGION_ACROMION, REGION_CORACOID  # noqa: E402

# View name -> (horizontal axis, vertical axis, towards-viewer axis, sign flips)
VIEWS = {
    "front (from anterior)": (np.array([-1.0, 0, 0]), np.array([0, 0, 1.0]), np.array([0, 1.0, 0])),
    "side (from lateral)": (np.array([0, 1.0, 0]), np.array([0, 0, 1.0]), np.array([1.0, 0, 0])),
    "top (from superior)": (np.array([1.0, 0, 0]), np.array([0, 1.0, 0]), np.array([0, 0, 1.0])),
}
COLOURS = {0: np.array([0.85, 0.82, 0.75]), REGION_ACROMION: np.array([0.95, 0.55, 0.15]),
           REGION_CORACOID: np.array([0.6, 0.35, 0.8])}


def _draw_mesh(ax, V, F, colours, h, v, d) -> None:
    tri = V[F]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1), 1e-30)[:, None]
    shade = 0.35 + 0.65 * np.abs(n @ d)
    order = np.argsort(tri.mean(1) @ d)  # painter's algorithm: far first
    polys = np.stack([tri @ h, tri @ v], axis=-1)[order] * 1e3
    fc = np.clip(colours[order] * shade[order, None], 0, 1)
    ax.add_collection(PolyCollection(polys, facecolors=fc, edgecolors="none"))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("analysis/figures"), help="output folder")
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    a = sd.load_anatomy()
    sc, hu = a.scapula, a.humerus
    sc_col = np.array([COLOURS.get(int(r), COLOURS[0]) for r in sc.face_region])
    hu_col = np.tile(np.array([0.75, 0.8, 0.88]), (len(hu.refined_faces), 1))
    fig, grid = plt.subplots(2, 3, figsize=(21, 17))
    panels = [(ax, t, hvd, False) for ax, (t, hvd) in zip(grid[0], VIEWS.items())]
    panels += [(ax, t + ", close-up", hvd, True) for ax, (t, hvd) in zip(grid[1], VIEWS.items())]
    for ax, title, (h, v, d), zoom in panels:
        _draw_mesh(ax, np.vstack([sc.refined_vertices, hu.refined_vertices]),
                   np.vstack([sc.refined_faces, hu.refined_faces + len(sc.refined_vertices)]),
                   np.vstack([sc_col, hu_col]), h, v, d)
        rim = np.vstack([a.glenoid.rim_outline_m, a.glenoid.rim_outline_m[:1]])
        ax.plot(rim @ h * 1e3, rim @ v * 1e3, color="green", lw=1.5)
        for m in a.muscles:
            for p, marker, col in ((m.p_H_insertion, "s", "tab:blue"), (m.p_J_origin, "o", "tab:red")):
                ax.plot(p @ h * 1e3, p @ v * 1e3, marker, color=col, ms=4)
                ax.annotate(m.id, (p @ h * 1e3, p @ v * 1e3), fontsize=6, color=col,
                            xytext=(2, 2), textcoords="offset points")
        ax.set_title(title)
        ax.set_aspect("equal")
        ax.autoscale_view()
        if zoom:
            ax.set_xlim(-75, 75)
            ax.set_ylim(-75, 75)
        ax.set_xlabel("mm")
        ax.grid(alpha=0.3)
    fig.suptitle(f"shoulder_drake default anatomy ({a.identifier}); orange acromion, purple coracoid "
                 "(not wrapping surfaces); squares insertions, circles origins; bones: MyoSuite/MoBL-ARMS "
                 "(Apache-2.0)", fontsize=10)
    fig.tight_layout()
    out = args.out / "fig_anatomy.png"
    fig.savefig(out, dpi=110)
    print(out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
