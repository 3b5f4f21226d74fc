"""Attachments that snapping moved far: each named, measured and judged (issue 12).

Every table attachment on a bone with a mesh is moved to its closest point
on the refined surface (:mod:`.registration`, step 5).  A long snap is
harmless when it only corrects the point's depth (the table point lay a
little above or below this bone's surface: the move is along the surface
normal and the attachment keeps its site), and suspect when it slides the
point along the bone, to another site.  :func:`large_snaps` splits each
snap into those two parts, so ``shoulder-drake anatomy`` can say which.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Snaps longer than this are reported, m.
SNAP_REPORT_M = 3e-3
#: A snap that slides the point along the surface by more than this moves it off its site, m.
SNAP_SLIDE_LIMIT_M = 3e-3
#: A table point farther than this off the surface (along the normal) is not on this bone's surface, m.
SNAP_DEPTH_LIMIT_M = 5e-3


@dataclass(frozen=True, kw_only=True)
class SnapNote:
    """One long snap.

    id : segment; attachment : ``insertion`` or ``origin``; body : ``humerus`` or ``scapula``
    distance_m : snap length; normal_m : its part along the surface normal at the snapped point
        (+: the table point lay outside the bone); slide_m : its part along the surface
    site_kept : the slide is within :data:`SNAP_SLIDE_LIMIT_M` and the depth within :data:`SNAP_DEPTH_LIMIT_M`
    note : the judgement in words
    """

    id: str
    attachment: str
    body: str
    distance_m: float
    normal_m: float
    slide_m: float
    site_kept: bool
    note: str


def large_snaps(anatomy, threshold_m: float = SNAP_REPORT_M) -> tuple[SnapNote, ...]:
    """The snaps longer than ``threshold_m`` (m) of ``anatomy``, in table order."""
    warped = anatomy.registration.scapula_warp_max_m > 0
    out = []
    for m in anatomy.muscles:
        for kind, body_name, dist, table, snapped in (
                ("insertion", m.insertion_body, m.insertion_snap_m, m.p_H_insertion_table, m.p_H_insertion),
                ("origin", m.origin_body, m.origin_snap_m, m.p_J_origin_table, m.p_J_origin)):
            if dist <= threshold_m or body_name not in ("humerus", "scapula"):
                continue
            bone = anatomy.humerus if body_name == "humerus" else anatomy.scapula
            _, _, face = bone.closest(np.asarray(snapped, float)[None])
            V, F = bone.refined_vertices, bone.refined_faces[int(face[0])]
            n = np.cross(V[F[1]] - V[F[0]], V[F[2]] - V[F[0]])
            n /= np.linalg.norm(n)
            v = np.asarray(table, float) - np.asarray(snapped, float)
            normal = float(v @ n)
            slide = float(np.sqrt(max(dist * dist - normal * normal, 0.0)))
            kept = slide <= SNAP_SLIDE_LIMIT_M and abs(normal) <= SNAP_DEPTH_LIMIT_M
            fit = ("fitted rigidly" if body_name == "humerus" or not warped else "warped onto the table's origins")
            where = "outside" if normal > 0 else "inside"
            head = f"the table point lay {abs(normal) * 1e3:.1f} mm {where} the {body_name} ({fit})"
            if kept:
                note = (f"{head}; the snap corrects its depth and slides it {slide * 1e3:.1f} mm: the attachment "
                        "keeps its site")
            elif slide > SNAP_SLIDE_LIMIT_M:
                note = f"{head}; the snap slides it {slide * 1e3:.1f} mm along the bone: this bone and the thesis's " \
                    "disagree here"
            else:
                note = f"{head}: the bone ends short of the table point, this bone and the thesis's disagree here"
            out.append(SnapNote(id=m.id, attachment=kind, body=body_name, distance_m=float(dist), normal_m=normal,
                                slide_m=slide, site_kept=kept, note=note))
    return tuple(out)


__all__ = ["SnapNote", "large_snaps", "SNAP_REPORT_M", "SNAP_SLIDE_LIMIT_M", "SNAP_DEPTH_LIMIT_M"]
