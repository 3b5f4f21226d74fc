"""Our wrapping results against the published roles in ``data/reference/T4_moment_arms.csv``.

The reference rows are qualitative (signs, rankings, line-of-action
directions) plus three constant moment arms quoted from Holzbaur et al.
(2005).  Each check below names its T4 row, the segments it concerns, how
we evaluate it on our sweeps and whether we agree.  Segment groups follow
the thesis: DEL1 anterior deltoid, DEL2-4 middle, DEL5-6 posterior.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..anatomy.frames import Pose
from ..anatomy.model import Anatomy
from ..resources import reference_rows as _rows
from .sweep import wrap_many
from .types import MusclePaths


@dataclass(frozen=True, kw_only=True)
class ReferenceCheck:
    """One published statement and our verdict on it."""

    ref_id: str
    source: str
    statement: str
    segments: tuple[str, ...]
    evaluation: str
    value: str
    agrees: bool


def reference_rows() -> dict[str, dict[str, str]]:
    """T4 rows by id, from the packaged copy."""
    return _rows("T4_moment_arms")


def _ma(sweep: Sequence[MusclePaths], mid: str, axis: int) -> np.ndarray:
    return np.array([mp[mid].moment_arms_m[axis] for mp in sweep])


def run_reference_checks(anatomy: Anatomy, elevation_sweep: Sequence[MusclePaths] | None = None,
                         axial_sweep: Sequence[MusclePaths] | None = None) -> list[ReferenceCheck]:
    """Evaluate the T4 statements on scapular-plane elevation 0-120 deg and axial rotation +-60 deg."""
    rows = reference_rows()
    if elevation_sweep is None:
        elevation_sweep = wrap_many(anatomy, [Pose(0.0, e, 0.0) for e in np.radians(np.arange(0, 121, 5))],
                                    progress=False)
    if axial_sweep is None:
        axial_sweep = wrap_many(anatomy, [Pose(0.0, 0.0, g) for g in np.radians(np.arange(-60, 61, 10))],
                                progress=False)
    elev_deg = np.array([mp.pose.degrees[1] for mp in elevation_sweep])
    ids = elevation_sweep[0].ids
    E = np.array([mp.moment_arms_m[:, 0] for mp in elevation_sweep])  # (P, K)
    out: list[ReferenceCheck] = []

    def add(ref: str, segs, evaluation: str, value: str, ok: bool) -> None:
        r = rows[ref]
        out.append(ReferenceCheck(ref_id=ref, source=r["source"].split(".")[0], statement=f"{r['item']}: {r['value']}",
                                  segments=tuple(segs), evaluation=evaluation, value=value, agrees=bool(ok)))

    def frac_positive(segs, sign=+1, mask=None):
        m = np.ones(len(elev_deg), bool) if mask is None else mask
        vals = np.array([sign * _ma(elevation_sweep, s, 0)[m] > 0 for s in segs])
        return vals.mean(axis=1)

    for ref, segs in (("T4-001", ["DEL1"]), ("T4-002", ["DEL2", "DEL3", "DEL4"]),
                      ("T4-003", ["SSC1", "SSC2", "SSC3"]), ("T4-004", ["ISP1", "ISP2", "ISP3"])):
        f = frac_positive(segs)
        add(ref, segs, "fraction of 0-120 deg with elevation moment arm > 0 (>= 0.5 agrees), per segment",
            ", ".join(f"{s} {v:.2f}" for s, v in zip(segs, f)), bool(np.mean(f) >= 0.5))
    low = elev_deg <= 30
    f = frac_positive(["DEL5", "DEL6"], sign=-1, mask=low)
    add("T4-005", ["DEL5", "DEL6"], "fraction of 0-30 deg with elevation moment arm < 0", 
        f"DEL5 {f[0]:.2f}, DEL6 {f[1]:.2f}", bool(f.min() >= 0.5))
    # Rankings.
    mean_low = E[low].mean(axis=0)
    order = [ids[k] for k in np.argsort(mean_low)]
    group = {"PEC1", "PEC2", "PEC3", "LAT1", "LAT2", "LAT3", "TMAJ"}
    for ref in ("T4-008", "T4-014"):
        add(ref, sorted(group), "most negative mean elevation moment arm over 0-30 deg belongs to PEC/LAT/TMAJ",
            f"most negative: {order[0]} {mean_low.min() * 1e3:.1f} mm, then {order[1]}, {order[2]}",
            order[0] in group)
    mid = (elev_deg >= 30) & (elev_deg <= 90)
    best = [ids[k] for k in np.argmax(E[mid], axis=1)]
    share = np.mean([b in ("DEL1", "DEL2", "DEL3", "DEL4") for b in best])
    for ref in ("T4-013", "T4-017"):
        add(ref, ["DEL1", "DEL2", "DEL3", "DEL4"], "share of 30-90 deg poses whose largest elevator is DEL1-4",
            f"{share:.2f} (largest: {', '.join(sorted(set(best)))})", share >= 0.5)
    early = elev_deg <= 15
    top = [ids[k] for k in np.argmax(E[early], axis=1)]
    ssp = np.mean([t.startswith("SSP") or t in ("DEL2", "DEL3") for t in top])
    ssp_rank = np.mean([sorted(E[i], reverse=True).index(max(E[i][ids.index("SSP1")], E[i][ids.index("SSP2")]))
                        for i in np.flatnonzero(early)])
    add("T4-016", ["SSP1", "SSP2"], "rank of supraspinatus among elevators at 0-15 deg (0 = largest)",
        f"mean rank {ssp_rank:.1f}; largest there: {', '.join(sorted(set(top)))}", ssp_rank <= 2.0 and ssp >= 0)
    # Axial rotation: rotator cuff largest |moment arm|.
    A = np.array([np.abs(mp.moment_arms_m[:, 2]) for mp in axial_sweep])
    rc = {"SSP1", "SSP2", "SSC1", "SSC2", "SSC3", "ISP1", "ISP2", "ISP3", "TMIN1", "TMIN2"}
    ax_ids = axial_sweep[0].ids
    win = [ax_ids[k] for k in np.argmax(A, axis=1)]
    add("T4-015", sorted(rc), "share of axial positions (-60..60 deg) whose largest |axial moment arm| is a cuff segment",
        f"{np.mean([w in rc for w in win]):.2f} (largest: {', '.join(sorted(set(win)))})",
        np.mean([w in rc for w in win]) >= 0.5)
    # Holzbaur constants (frontal plane; compared with our scapular-plane mean over 0-90 deg).
    for ref, seg in (("T4-024", "DEL1"), ("T4-025", "DEL5"), ("T4-026", "COR")):
        v = float(rows[ref]["value"]) * 1e-3
        ours = float(_ma(elevation_sweep, seg, 0)[elev_deg <= 90].mean())
        add(ref, [seg], "sign of our mean 0-90 deg elevation moment arm (scapular, not frontal, plane)",
            f"ours {ours * 1e3:+.1f} mm vs {v * 1e3:+.0f} mm", np.sign(ours) == np.sign(v))
    # Lines of action in the glenoid frame at 30 deg elevation (Ackland & Pandy 2009).
    k30 = int(np.argmin(np.abs(elev_deg - 30)))
    mp = elevation_sweep[k30]
    g = anatomy.glenoid
    comp = {p.id: g.to_glenoid(p.line_of_action) for p in mp}  # (normal, superior, anterior)
    comp_ids = list(comp)
    most_compressive = min(comp_ids, key=lambda i: comp[i][0])
    add("T4-018", ["SSP1"], "segment whose line of action at 30 deg is most compressive (most along -n)",
        f"{most_compressive} (SSP1 -n share {-comp['SSP1'][0]:.2f})", most_compressive == "SSP1")
    sup = max(comp_ids, key=lambda i: comp[i][1])
    add("T4-019", ["PEC1"], "segment with the most superior line of action at 30 deg",
        f"{sup} (PEC1 {comp['PEC1'][1]:+.2f})", sup == "PEC1")
    inf = min(comp_ids, key=lambda i: comp[i][1])
    add("T4-020", ["LAT3"], "segment with the most inferior line of action at 30 deg",
        f"{inf} (LAT3 {comp['LAT3'][1]:+.2f})", inf == "LAT3")
    segs = ["DEL1", "DEL2", "DEL3", "DEL4"]
    add("T4-021", segs, "superior component of the line of action at 30 deg > 0",
        ", ".join(f"{s} {comp[s][1]:+.2f}" for s in segs), all(comp[s][1] > 0 for s in segs))
    segs = ["DEL5", "DEL6", "SSC1", "SSC2", "SSC3"]
    add("T4-022", segs, "anterior component of the line of action at 30 deg < 0 (posterior)",
        ", ".join(f"{s} {comp[s][2]:+.2f}" for s in segs), all(comp[s][2] < 0 for s in segs))
    segs = ["TMIN1", "TMIN2", "ISP1", "ISP2", "ISP3"]
    add("T4-023", segs, "anterior component of the line of action at 30 deg > 0",
        ", ".join(f"{s} {comp[s][2]:+.2f}" for s in segs), all(comp[s][2] > 0 for s in segs))
    return out


__all__ = ["ReferenceCheck", "run_reference_checks", "reference_rows"]
