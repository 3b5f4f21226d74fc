"""Thesis Figure 20: muscle-segment lengths at rest (arm hanging, 0/0/0).

The thesis compared its rest lengths with MRI (Holzbaur et al. 2007) and
dissection data (Klein Breteler 1996, Langenderfer 2004, Veeger 1997).  The
reference collection shipped with this package has no numeric length data,
so this figure shows our wrapped lengths next to the straight
origin-insertion distance (how much each segment wraps); the CSV is ready
for a comparison once lengths are added to ``data/reference/``.
Writes ``fig20_rest_lengths.png`` and ``.csv``.
"""

from __future__ import annotations

import csv

import numpy as np

import shoulder_drake as sd
from _plotting import parser, plt


def main(argv=None) -> int:
    args = parser(__doc__).parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    a = sd.load_anatomy()
    rest = sd.wrap(a, sd.Pose())
    L = rest.lengths_m * 1e3
    straight = np.array([np.linalg.norm(p.points[-1] - p.points[0]) for p in rest]) * 1e3
    fig, ax = plt.subplots(figsize=(13, 4.5))
    x = np.arange(len(L))
    ax.bar(x - 0.2, L, 0.4, color="k", label="wrapped path (ours)")
    ax.bar(x + 0.2, straight, 0.4, color="0.7", label="straight origin-insertion")
    ax.set_xticks(x, rest.ids, rotation=60, fontsize=8)
    ax.set_ylabel("length at rest (mm)")
    ax.legend()
    ax.set_title("Muscle-segment lengths at rest (no published length data in the reference collection; "
                 "thesis Fig. 20 compares with Holzbaur 2007 MRI and dissection data)", fontsize=9)
    fig.tight_layout()
    fig.savefig(args.out / "fig20_rest_lengths.png", dpi=110)
    with open(args.out / "fig20_rest_lengths.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["id", "wrapped_length_mm", "straight_length_mm", "touches"])
        for p, l1, l2 in zip(rest, L, straight):
            w.writerow([p.id, f"{l1:.2f}", f"{l2:.2f}", "+".join(p.touches)])
    print(f"fig20: lengths {L.min():.0f}-{L.max():.0f} mm")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
