"""Which misses of the published bands the wrapping could change at all (issue 12).

For every T8 pair the default model misses, two facts about the muscle's
segments at that pose, Fmax-weighted like the verdict:

* ``straight_share``: the share of the muscle whose path touches nothing --
  a straight line between the table's two attachments, whose moment arm is
  a property of the table alone (no obstacle, sheath or solver setting
  enters it);
* ``insertion_reach_mm``: the largest moment arm any line of action through
  the table's insertion can have about the motion axis (the insertion's
  distance from the axis through the joint centre, ``|(r x u) . e| <= |r -
  (r . e) e|``), which bounds a segment that leaves the humerus at its
  insertion however it runs beyond.  Short of the band edge: no routing of
  the thesis's attachments reaches the band.
* ``routable_lo_mm``, ``routable_hi_mm`` and ``routable``: the range the
  muscle's value can take over every routing of its segments over this
  model's bodies -- its straight segments fixed at their value (a straight
  line that touches nothing is the shortest path between its attachments,
  so every correct wrapping over the same bodies gives it), each other
  segment anywhere within its insertion reach -- and whether the band
  meets it.  Where it does not, the band is out of reach without other
  attachments or other bodies (a thorax, a sheath).

The summary line per plane gives the *ceiling*: the pairs in band now plus
the misses the band is within reach of, against issue 12's 70 %.

Writes ``moment_arm_reach.csv`` into ``--out`` (default
``analysis/figures/moment_arm_bands``) and prints the table.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

import shoulder_drake as sd
from _plotting import parser
from shoulder_drake.wrapping.bands import moment_arm_bands
from shoulder_drake.wrapping.bands_rules import MUSCLE_GROUPS


def main(argv=None) -> int:
    ap = parser(__doc__)
    ap.set_defaults(out=Path("analysis/figures/moment_arm_bands"))
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    a = sd.load_anatomy()
    check = moment_arm_bands(a, biceps=False)
    rows = []
    for r in check.records:
        if r.in_band:
            continue
        need = r.band_hi_m if r.model_m > r.band_hi_m else r.band_lo_m  # the band edge on the model's side
        pose = sd.Pose(0.0, r.angle_rad, 0.0) if r.plane == "scaption" else sd.Pose(0.0, 0.0, r.angle_rad)
        e = pose.motion_axes.matrix[0 if r.plane == "scaption" else 2]  # rows: elevation, plane, axial axes
        paths = sd.wrap(a, pose, list(MUSCLE_GROUPS[r.muscle]))
        f = np.array([a.muscle(p.id).fmax_N for p in paths])
        straight = np.array([len(p.contact_bodies) == 0 for p in paths], float)
        ins = np.array([p.points[0] for p in paths])  # (k, 3) the insertions in J
        reach = np.linalg.norm(ins - (ins @ e)[:, None] * e, axis=1)
        bound = float(f @ reach / f.sum())
        arm = np.array([p.moment_arm_vector_m @ e for p in paths])
        lo = float(f @ np.where(straight > 0, arm, -reach) / f.sum())
        hi = float(f @ np.where(straight > 0, arm, reach) / f.sum())
        rows.append({"plane": r.plane, "muscle": r.muscle, "angle_deg": round(math.degrees(r.angle_rad)),
                     "model_mm": r.model_m * 1e3, "band_edge_mm": need * 1e3,
                     "straight_share": float(f @ straight / f.sum()), "insertion_reach_mm": bound * 1e3,
                     "reachable": bound >= abs(need), "routable_lo_mm": lo * 1e3, "routable_hi_mm": hi * 1e3,
                     "routable": lo <= r.band_hi_m and hi >= r.band_lo_m})
    with open(args.out / "moment_arm_reach.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]) if rows else ["muscle"])
        w.writeheader()
        w.writerows(rows)
    print("| plane | muscle | angle | model mm | band edge mm | straight share | insertion reach mm | "
          "any routing, mm |")
    print("|---|---|---|---|---|---|---|---|")
    for x in rows:
        print(f"| {x['plane']} | {x['muscle']} | {x['angle_deg']}° | {x['model_mm']:+.1f} | "
              f"{x['band_edge_mm']:+.1f} | "
              f"{x['straight_share']:.2f} | {x['insertion_reach_mm']:.1f}{'' if x['reachable'] else ' (short)'} | "
              f"{x['routable_lo_mm']:+.1f} to {x['routable_hi_mm']:+.1f}{'' if x['routable'] else ' (out of reach)'} |")
    print()
    for plane in check.planes:
        k, n = check.count(plane)
        within = sum(1 for x in rows if x["plane"] == plane and x["routable"])
        print(f"{plane}: {k}/{n} in band now; ceiling over every routing of these attachments over these bodies "
              f"{k + within}/{n} ({100 * (k + within) / n:.0f} %; {sum(1 for x in rows if x['plane'] == plane) - within} "
              f"misses out of reach)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
