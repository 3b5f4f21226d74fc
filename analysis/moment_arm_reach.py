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

``--thorax STL`` asks whether a thorax would raise that ceiling.  The
mesh, in the MoBL-ARMS thorax frame (``../shared/data/bones/thorax.stl``,
MyoSuite's copy), is placed in J through the source model's chain at its
neutral posture (:data:`P_THORAX_SC_M`, :data:`P_CLAVICLE_AC_M`: every
girdle rotation zero, so the scapula mesh frame is parallel to the
thorax's) and this anatomy's scapula registration.  Two obstacles are
asked about: the bone (the open mesh of ribs and sternum: a point is
inside by its winding number, so only inside a rib counts) and the chest
wall's envelope (the mesh's convex hull, an upper bound on the chest).  It
prints how the warped scapula and the thoracic origins sit on each, and for
each miss the deepest point of its straight segments inside each
(``thorax_dip_mm``, ``chest_dip_mm``).  A straight segment that stays
outside an obstacle is still the shortest path with it added, so its pair
cannot move; one that dips in by h at a distance s from the insertion must
turn by at least about h / s to pass round it, a shift of the muscle's
value of the order of its insertion reach times h / s (``chest_shift_mm``,
an estimate, not a bound).  ``routable_chest`` and the last summary line
redo the ceiling with every segment that enters the envelope set free (a
loose bound), and ``on_chest_mm`` is what a chest wall at the envelope
would give: the muscle's value with each straight segment's thoracic
origin moved onto the envelope where it lies inside it (to its nearest
point: the table's pectoralis origins) and its line drawn straight from the insertion,
which then dips at most ~2 mm into the envelope next to the origin.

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


#: The MoBL-ARMS sternoclavicular joint in the thorax frame, m (the model of Holzbaur et al. 2005 as
#: extended by Saul et al. 2015).  MyoSuite's ``arm/assets/myoarm_body.xml`` (MyoHub/myo_sim, Apache-2.0)
#: carries it as its ``clavicle`` body's position, (0.006325, -0.02547, 0.00693) in its own axes.
P_THORAX_SC_M = np.array([0.006325, 0.00693, 0.025465])
#: The MoBL-ARMS acromioclavicular joint in the clavicle frame, m (MyoSuite: the ``clavphant`` body,
#: its lateral coordinate rounded to 0.1355).
P_CLAVICLE_AC_M = np.array([-0.01433, 0.02007, 0.135535])
#: m: a straight segment that enters the chest envelope deeper than this is set free in ``routable_chest``.
CHEST_FREE_M = 1e-4


def thorax_in_joint_frame(a: sd.Anatomy, stl: Path) -> tuple[tuple[np.ndarray, np.ndarray], tuple, object]:
    """The thorax mesh given in the MoBL-ARMS thorax frame and its convex hull, each as (vertices (n, 3)
    m in J, faces (f, 3)), and the hull as a :class:`trimesh.Trimesh`."""
    import trimesh

    m = trimesh.load(stl, force="mesh")
    reg = a.registration
    V_scapula = np.asarray(m.vertices, float) - (P_THORAX_SC_M + P_CLAVICLE_AC_M)  # parallel frames
    V = (V_scapula - reg.p_scapula_mesh_joint_center) @ reg.R_J_scapula_mesh.T
    hull = trimesh.Trimesh(V, m.faces, process=False).convex_hull
    return (V, np.asarray(m.faces, np.int64)), (np.asarray(hull.vertices, float), np.asarray(hull.faces, np.int64)), hull


def depth_inside(V: np.ndarray, F: np.ndarray, q: np.ndarray) -> np.ndarray:
    """(n,) m: how deep each point (n, 3) lies inside the mesh (negative: its clearance outside)."""
    import igl

    d = np.sqrt(igl.point_mesh_squared_distance(q, V, F)[0])
    return np.where(igl.fast_winding_number(V, F, q) > 0.5, d, -d)


def straight_dip(V: np.ndarray, F: np.ndarray, p) -> tuple[float, float]:
    """(deepest point of a straight path inside the mesh, m; its distance from the insertion, m)."""
    t = np.linspace(0.0, 1.0, 201)[:, None]
    q = (1 - t) * p.points[0] + t * p.points[-1]
    h = depth_inside(V, F, q)
    k = int(np.argmax(h))
    return float(h[k]), float(np.linalg.norm(q[k] - p.points[0]))


def report_thorax(a: sd.Anatomy, name: str, V: np.ndarray, F: np.ndarray) -> None:
    """How the scapula and the thoracic origins sit on one thorax obstacle."""
    h = depth_inside(V, F, np.asarray(a.scapula.vertices, float))
    print(f"{name}: {int((h > 0).sum())} of {len(h)} scapula vertices inside it (deepest {h.max() * 1e3:.1f} mm); "
          "thoracic origins from its surface: " + ", ".join(
              f"{m.id} {depth_inside(V, F, m.p_J_origin[None])[0] * -1e3:+.1f} mm" for m in a.muscles
              if m.origin_body == "thorax") + " (+ outside)")


def main(argv=None) -> int:
    ap = parser(__doc__)
    ap.set_defaults(out=Path("analysis/figures/moment_arm_bands"))
    ap.add_argument("--thorax", type=Path, default=None, metavar="STL",
                    help="a thorax mesh in the MoBL-ARMS thorax frame: would it raise the ceiling?")
    args = ap.parse_args(argv)
    if args.thorax is not None and not args.thorax.is_file():
        ap.error(f"--thorax must name a mesh file, given {str(args.thorax)!r} (no such file)")
    args.out.mkdir(parents=True, exist_ok=True)
    a = sd.load_anatomy()
    thorax = thorax_in_joint_frame(a, args.thorax) if args.thorax else None
    if thorax is not None:
        report_thorax(a, "thorax bone", *thorax[0])
        report_thorax(a, "chest envelope (its convex hull)", *thorax[1])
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
        if thorax is not None:
            bone = [straight_dip(*thorax[0], p)[0] if st > 0 else -np.inf for p, st in zip(paths, straight)]
            chest = [straight_dip(*thorax[1], p) if st > 0 else (-np.inf, 1.0) for p, st in zip(paths, straight)]
            free = np.array([h > CHEST_FREE_M for h, _ in chest])
            shift = sum(fk * rk * h / max(sk, 1e-3) for fk, rk, (h, sk), fr in zip(f, reach, chest, free) if fr)
            lo_c = float(f @ np.where((straight > 0) & ~free, arm, -reach) / f.sum())
            hi_c = float(f @ np.where((straight > 0) & ~free, arm, reach) / f.sum())
            on_chest = arm.copy()
            for k, (p, st) in enumerate(zip(paths, straight)):
                if st > 0 and a.muscle(p.id).origin_body == "thorax" and depth_inside(*thorax[1], p.points[-1:])[0] > 0:
                    o = thorax[2].nearest.on_surface(p.points[-1][None])[0][0]  # an origin inside, moved onto it
                    on_chest[k] = np.cross(p.points[0], (o - p.points[0]) / np.linalg.norm(o - p.points[0])) @ e
            on_chest_m = float(f @ on_chest / f.sum())
            rows[-1].update(thorax_dip_mm=max(bone) * 1e3, chest_dip_mm=max(h for h, _ in chest) * 1e3,
                            chest_shift_mm=shift / f.sum() * 1e3, on_chest_mm=on_chest_m * 1e3,
                            on_chest_in_band=r.band_lo_m <= on_chest_m <= r.band_hi_m,
                            routable_chest=lo_c <= r.band_hi_m and hi_c >= r.band_lo_m)
    with open(args.out / "moment_arm_reach.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]) if rows else ["muscle"])
        w.writeheader()
        w.writerows(rows)
    extra = " bone dip mm | chest dip mm | chest shift mm | on chest mm |" if thorax is not None else ""
    print("| plane | muscle | angle | model mm | band edge mm | straight share | insertion reach mm | "
          "any routing, mm |" + extra)
    print("|---|---|---|---|---|---|---|---|" + ("---|---|---|---|" if thorax is not None else ""))
    for x in rows:
        more = ""
        if thorax is not None:  # no straight segment: nothing for a thorax to hold fixed
            more = (" — | — | — | — |" if math.isinf(x["thorax_dip_mm"]) else
                    f" {x['thorax_dip_mm']:+.1f} | {x['chest_dip_mm']:+.1f} | {x['chest_shift_mm']:.1f} | "
                    f"{x['on_chest_mm']:+.1f} |")
        print(f"| {x['plane']} | {x['muscle']} | {x['angle_deg']}° | {x['model_mm']:+.1f} | "
              f"{x['band_edge_mm']:+.1f} | "
              f"{x['straight_share']:.2f} | {x['insertion_reach_mm']:.1f}{'' if x['reachable'] else ' (short)'} | "
              f"{x['routable_lo_mm']:+.1f} to {x['routable_hi_mm']:+.1f}{'' if x['routable'] else ' (out of reach)'} |"
              + more)
    print()
    for plane in check.planes:
        k, n = check.count(plane)
        within = sum(1 for x in rows if x["plane"] == plane and x["routable"])
        print(f"{plane}: {k}/{n} in band now; ceiling over every routing of these attachments over these bodies "
              f"{k + within}/{n} ({100 * (k + within) / n:.0f} %; {sum(1 for x in rows if x['plane'] == plane) - within} "
              f"misses out of reach)")
        if thorax is not None:
            chest = sum(1 for x in rows if x["plane"] == plane and (x["routable"] or x["routable_chest"]))
            on = sum(1 for x in rows if x["plane"] == plane and x["on_chest_in_band"])
            print(f"{plane}: with a chest-wall body (the envelope; its straight segments set free) the ceiling is "
                  f"{k + chest}/{n} ({100 * (k + chest) / n:.0f} %), a loose bound; with the thoracic origins on the "
                  f"envelope, {on} more pairs in band")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
