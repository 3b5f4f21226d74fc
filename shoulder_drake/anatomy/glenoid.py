"""Glenoid geometry in J and the acromion/coracoid labels of the scapula.

Bony glenoid (measured on the scapula mesh)
    Refined scapula faces within 55 mm of the head centre whose outward
    normal faces the head (cos > 0.8 with the direction to the head centre)
    and points laterally (n_x > 0.5); the largest edge-connected patch is
    the glenoid fossa.  Its area-weighted centroid is the bony centre, its
    area-weighted mean normal the outward normal n, and its boundary loop,
    projected onto the plane through the centre normal to n, the rim
    outline.  s is +Z projected onto that plane (superior), a = s x n
    (anterior).  Height and width are the outline's extents along s and a.

Articular glenoid (where the joint-contact model puts the cartilage)
    The source model was not built for contact: its bony glenoid lies
    ~31 mm from the head centre, far more than the head radius plus the
    1.3 mm glenoid cartilage.  Following SPEC §5 (thesis §5.2) the articular
    geometry is placed relative to the head sphere instead: same n, s, a
    and outline shape, translated along n so that the outline's plane
    passes through ``-(R_head + clearance) n``; the glenoid cartilage
    surface is then congruent with the head (its articular face at the head
    sphere), 1.3 mm thick at the centre.  ``center_m`` is the articular
    centre on the head sphere, ``-R_head n``; ``bone_center_m`` is where
    the cartilage meets the (virtual) bone, ``-(R_head + 1.3 mm) n``; the
    measured bony centre is kept as ``mesh_center_m``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from .._checks import readonly
from .._repr import summary_repr
from ..errors import InputError, ModelError
from .bones import REGION_ACROMION, REGION_CORACOID, REGION_WRAP, BoneMesh
from .regions import HalfSpaceRegion

#: The eight shear directions of the cadaver protocol, in the glenoid plane, named in order
#: of their angle from superior (0) turning towards anterior (pi/2): 45 deg apart.  Every
#: stage that names a shear direction (stability criteria, stability ratios) uses these.
DIRECTION_NAMES = ("superior", "antero-superior", "anterior", "antero-inferior", "inferior",
                   "postero-inferior", "posterior", "postero-superior")

#: Glenoid cartilage thickness at the centre = clearance to the head (Yeh et al. 1998, thesis §5.2), m.
GLENOID_CARTILAGE_CLEARANCE_M = 1.3e-3


@dataclass(frozen=True, kw_only=True, eq=False, repr=False)
class Glenoid:
    """Glenoid frame G and outline, all in J (m).

    Attributes
    ----------
    center_m : (3,) articular centre, ``-R_head * normal``.
    normal : (3,) outward unit normal (towards the head).
    superior, anterior : (3,) unit in-plane axes (a = s x n).
    rim_outline_m : (k, 3) articular rim outline (closed loop, last != first),
        in the plane through ``bone_center_m`` normal to ``normal``.
    height_m, width_m : extents of the outline along s and a.
    bone_center_m : (3,) cartilage-bone interface at the centre.
    mesh_center_m : (3,) measured centre of the bony glenoid on the mesh.
    mesh_offset_m : distance of the measured bony centre from the head centre.
    clearance_m : glenoid cartilage thickness at the centre.
    face_mask : (F,) bool, refined scapula faces of the glenoid fossa.
    """

    center_m: np.ndarray
    normal: np.ndarray
    superior: np.ndarray
    anterior: np.ndarray
    rim_outline_m: np.ndarray
    height_m: float
    width_m: float
    bone_center_m: np.ndarray
    mesh_center_m: np.ndarray
    mesh_offset_m: float
    clearance_m: float
    face_mask: np.ndarray

    __repr__ = summary_repr

    @property
    def R_JG(self) -> np.ndarray:
        """(3, 3) proper rotation of G in J; columns (n, a, s) (x = normal, y = anterior, z = superior)."""
        return np.column_stack([self.normal, self.anterior, self.superior])

    @property
    def version_rad(self) -> float:
        """Angle of n from the scapular plane towards anterior (+ = anteversion), rad."""
        return float(np.arctan2(self.normal[1], self.normal[0]))

    @property
    def inclination_rad(self) -> float:
        """Angle of n from the XY plane towards superior (+ = superior tilt), rad."""
        return float(np.arcsin(np.clip(self.normal[2], -1.0, 1.0)))

    def to_glenoid(self, v_J: np.ndarray) -> np.ndarray:
        """Vectors (..., 3) in J -> components (normal, superior, anterior)."""
        return np.asarray(v_J, float) @ np.column_stack([self.normal, self.superior, self.anterior])

    def rotated(self, R: np.ndarray) -> "Glenoid":
        """A copy turned by the rotation R (3, 3) about the head centre (J's origin).

        The what-if glenoid of a version or inclination change: its frame,
        centres and rim move; ``face_mask`` (which scapula faces are the
        bony fossa) is kept.
        """
        import dataclasses

        R = np.asarray(R, float)
        if R.shape != (3, 3) or not np.allclose(R @ R.T, np.eye(3), atol=1e-9) or np.linalg.det(R) < 0:
            raise InputError(f"R must be a proper 3x3 rotation, given {R.tolist()}.")
        turn = lambda v: np.asarray(v, float) @ R.T  # noqa: E731 - rows of points or one vector
        return dataclasses.replace(
            self, center_m=turn(self.center_m), normal=turn(self.normal), superior=turn(self.superior),
            anterior=turn(self.anterior), rim_outline_m=turn(self.rim_outline_m),
            bone_center_m=turn(self.bone_center_m), mesh_center_m=turn(self.mesh_center_m))

    def outline_2d(self) -> np.ndarray:
        """(k, 2) rim outline in the glenoid plane, coordinates (s, a), m, about the centre."""
        d = self.rim_outline_m - self.bone_center_m
        return np.column_stack([d @ self.superior, d @ self.anterior])


def _boundary_loop(faces: np.ndarray) -> np.ndarray:
    """Vertex indices of the longest closed boundary loop of a face set."""
    e = np.vstack([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    key = np.sort(e, axis=1)
    _, inv, cnt = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    b = e[cnt[inv.ravel()] == 1]
    nxt: dict[int, int] = {int(a): int(c) for a, c in b}
    loops: list[list[int]] = []
    seen: set[int] = set()
    for start in nxt:
        if start in seen:
            continue
        loop, cur = [], start
        while cur not in seen and cur in nxt:
            seen.add(cur)
            loop.append(cur)
            cur = nxt[cur]
        loops.append(loop)
    if not loops:
        raise ModelError("the glenoid patch has no boundary; cannot build its rim outline.")
    return np.array(max(loops, key=len))


def detect_glenoid(scapula: BoneMesh, head_radius: float,
                   clearance: float = GLENOID_CARTILAGE_CLEARANCE_M) -> Glenoid:
    """Find the glenoid fossa on a scapula in J and build its frame (module docstring)."""
    V, F = scapula.refined_vertices, scapula.refined_faces
    tri = V[F]
    c = tri.mean(1)
    nrm = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    area = 0.5 * np.linalg.norm(nrm, axis=1)
    nrm = nrm / np.maximum(2.0 * area, 1e-30)[:, None]
    r = np.linalg.norm(c, axis=1)
    toward = (nrm * (-c / np.maximum(r, 1e-12)[:, None])).sum(1)
    cand = (r < 0.055) & (toward > 0.8) & (nrm[:, 0] > 0.5)
    if cand.sum() < 10:
        raise ModelError(f"no glenoid found on the scapula: {int(cand.sum())} candidate faces face the head "
                         "centre; check scapula_joint_center and the mesh axes.")
    # Edge-connected patches of candidate faces.
    e = np.vstack([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    fid = np.tile(np.arange(len(F)), 3)
    key = np.sort(e, axis=1)
    order = np.lexsort((key[:, 1], key[:, 0]))
    ks, fs = key[order], fid[order]
    same = np.all(ks[1:] == ks[:-1], axis=1)
    a, b = fs[:-1][same], fs[1:][same]
    keep = cand[a] & cand[b]
    G = sp.coo_matrix((np.ones(keep.sum()), (a[keep], b[keep])), shape=(len(F), len(F)))
    _, lab = connected_components(G, directed=False)
    labels, counts = np.unique(lab[cand], return_counts=True)
    mask = cand & (lab == labels[np.argmax(counts)])

    A = area[mask]
    mesh_center = (c[mask] * A[:, None]).sum(0) / A.sum()
    n = (nrm[mask] * A[:, None]).sum(0)
    n /= np.linalg.norm(n)
    s = np.array([0.0, 0.0, 1.0]) - n[2] * n
    s /= np.linalg.norm(s)
    ant = np.cross(s, n)

    loop = V[_boundary_loop(F[mask])]
    in_plane = loop - np.outer((loop - mesh_center) @ n, n) - mesh_center  # about the bony centre
    bone_center = -(head_radius + clearance) * n
    outline = bone_center + in_plane
    height = float(np.ptp(in_plane @ s))
    width = float(np.ptp(in_plane @ ant))
    ro = readonly
    return Glenoid(
        center_m=ro(-head_radius * n), normal=ro(n), superior=ro(s), anterior=ro(ant), rim_outline_m=ro(outline),
        height_m=height, width_m=width, bone_center_m=ro(bone_center), mesh_center_m=ro(mesh_center),
        mesh_offset_m=float(np.linalg.norm(mesh_center)), clearance_m=float(clearance), face_mask=readonly(mask, bool))


def excluded_regions(glenoid: Glenoid) -> tuple[HalfSpaceRegion, HalfSpaceRegion]:
    """The acromion and coracoid as half-space regions in J.

    Rules, in the glenoid frame about the measured bony glenoid centre
    (u along n, i.e. lateral; v along s, superior; w along a, anterior):

    * acromion: above the superior glenoid rim (v > h/2 + 4 mm), lateral of
      the spinoglenoid notch (u > -12 mm) and posterior (w < -5 mm: this
      keeps the superior glenoid neck, which the supraspinatus crosses);
    * coracoid: anterior of the glenoid neck (w > 6 mm), above the glenoid
      centre (v > 0), within 45 mm medially (u > -45 mm).

    ``analysis/fig_anatomy.py`` draws the result for checking.
    """
    c, n, s, a = glenoid.mesh_center_m, glenoid.normal, glenoid.superior, glenoid.anterior
    h = glenoid.height_m

    def region(name: str, rows: list[tuple[np.ndarray, float]]) -> HalfSpaceRegion:
        # Each row (k, t) means k . (p - c) >= t, i.e. (-k) . p <= -t - k . c.
        N = np.array([-k for k, _ in rows])
        d = np.array([-(t + float(k @ c)) for k, t in rows])
        return HalfSpaceRegion(name=name, normals=readonly(N), offsets=readonly(d))

    acromion = region("acromion", [(s, h / 2 + 0.004), (n, -0.012), (-a, 0.005)])
    coracoid = region("coracoid", [(a, 0.006), (s, 0.0), (n, -0.045)])
    return acromion, coracoid


def label_scapula_regions(scapula: BoneMesh, glenoid: Glenoid) -> tuple[np.ndarray, tuple[HalfSpaceRegion, ...]]:
    """Region code (F,) int8 of each refined scapula face, and the regions themselves.

    A face belongs to a region when its centroid does; the glenoid fossa is
    always a wrapping surface.
    """
    regions = excluded_regions(glenoid)
    cen = scapula.refined_vertices[scapula.refined_faces].mean(1)
    code = np.full(len(cen), REGION_WRAP, dtype=np.int8)
    code[regions[0].contains(cen)] = REGION_ACROMION
    code[regions[1].contains(cen)] = REGION_CORACOID
    code[glenoid.face_mask] = REGION_WRAP
    return code, regions


__all__ = ["Glenoid", "detect_glenoid", "label_scapula_regions", "excluded_regions", "GLENOID_CARTILAGE_CLEARANCE_M"]
