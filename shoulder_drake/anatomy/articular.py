"""Articular geometry of the glenohumeral joint: cartilage and labrum as tetrahedral meshes (no pydrake).

Part of the anatomy: the contact stage meshes it for Drake, and the wrapping
stage wraps over the same surfaces (:func:`socket_solid`), so one joint is
seen the same way by both.

Head: the fitted head sphere (radius R_h, centre = J's origin at rest),
rigid in the contact model.

Glenoid cartilage (SPEC §5): its articular surface is a sphere of radius
R_s = R_h + ``mismatch_m`` (conformity) that touches the head at the
glenoid's articular centre -R_h n; so its centre is (R_s - R_h) n.  The
cartilage is the shell between R_s and R_s + ``cartilage_thickness_m``
(1.3 mm, the thesis's central clearance), bounded by the glenoid rim
outline (central projection from the sphere centre), meshed in
``layers`` layers of prisms split into tetrahedra, so the mesh has
interior vertices and Drake's pressure field is non-zero inside it.

Labrum: a band continuing the cartilage beyond the rim by
``labrum_width_m``, ``labrum_thickness_m`` thick below the socket sphere,
whose articular face rises towards the head by up to ``labrum_height_m``
at its outer edge (a wedge), with its own modulus: it deepens the socket,
which is how it adds stability.  A sector can be removed (``labrum_gap_deg``), the glenoid can be
re-oriented (``version_rad``, ``inclination_rad``) and an anterior bone
defect removes a rim sector to a depth (``defect_depth_m``).

Calibration (``ArticularParameters`` defaults; ``analysis/fig_stability_ratios.py``):
conformity mismatch 0.5 mm, labrum 4 mm wide, 2 mm thick, rising 1.2 mm,
E 70 MPa.  50 N compression gives superior 0.64, inferior 0.56, anterior
0.33, posterior 0.37 (the reference bands: A/P 0.30-0.40, S/I highest and
<= 0.65), and removing the labrum lowers S/A/I/P by 28/15/19/19 %.  A 3 mm
band with no rise added only 0-8 %; wider or higher lips pushed superior
above 0.65.

Hydroelastic modulus (elastic foundation).  Drake's compliant pressure is
p = E_h e with e the normalised depth (0 on the surface, 1 at the deepest
vertex, here the bone side at depth t).  A thin layer of thickness t,
bonded to rigid bone and compressed by a rigid indenter by d << t, is in
confined (uniaxial-strain) compression: p = M d / t with the constrained
(P-wave) modulus M = E (1 - nu) / ((1 + nu)(1 - 2 nu)).  Matching p = E_h d/t
gives E_h = M: 21.4 MPa for cartilage (E 10 MPa, nu 0.4) and 150 MPa for
the labrum (E 70 MPa, nu 0.4).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial import Delaunay

from .frames import rot_y, rot_z
from .glenoid import Glenoid
from .._repr import summary_repr
from ..errors import InputError, ModelError
from .._checks import readonly


#: Largest glenoid version or inclination change, rad (45 deg; clinical deformities reach about 30).
MAX_TURN_RAD = float(np.radians(45.0))
#: The humeral head cap is the fitted sphere up to this angle from its articular axis, rad; with the
#: taper below, it stands proud of the default humerus to ~110 deg (a documented model parameter).
HEAD_CAP_HALF_ANGLE_RAD = float(np.radians(70.0))
#: Beyond it the cap's radius tapers smoothly (smoothstep) over this angle ...
HEAD_CAP_TAPER_RAD = float(np.radians(60.0))
#: ... by this depth, so the cap sinks below the bone surface (beyond ~110 deg) with no edge, m.
HEAD_CAP_TAPER_DEPTH_M = 8e-3


@dataclass(frozen=True, kw_only=True, eq=False, repr=False)
class HeadCap:
    """The cartilage-covered humeral head: the fitted sphere on its articular side (frame H, m).

    The source humeral head is not quite round (around its equator the mesh
    lies up to 4 mm inside its fitted sphere); where the head articulates,
    the joint is this sphere, for the contact model and the wrapping alike.
    The solid is ``|x| <= R(theta)`` with theta the angle from ``axis``:
    ``R`` up to ``half_angle_rad``, then a smoothstep taper by ``taper_depth_m``
    over ``taper_rad``, which takes the surface below the bone's (checked on
    the default humerus: beyond 110 deg no point of it lies outside the mesh)
    without the sharp rim a plane cut would leave (strings could not settle
    on that edge).

    radius_m : sphere radius (about H's origin, the head centre)
    axis : (3,) unit articular axis, from the centre through the middle of the cap
    half_angle_rad, taper_rad : rad; taper_depth_m : m
    """
    radius_m: float
    axis: np.ndarray
    half_angle_rad: float = HEAD_CAP_HALF_ANGLE_RAD
    taper_rad: float = HEAD_CAP_TAPER_RAD
    taper_depth_m: float = HEAD_CAP_TAPER_DEPTH_M

    __repr__ = summary_repr

    @classmethod
    def from_mesh(cls, radius_m: float, vertices_H: np.ndarray, normals_H: np.ndarray,
                  half_angle_rad: float = HEAD_CAP_HALF_ANGLE_RAD) -> "HeadCap":
        """The cap of the fitted sphere (about H's origin) where the mesh is the sphere.

        The axis is the mean direction of the vertices within 1 mm of the
        sphere whose normals are radial (cos > 0.9), trimmed to those within
        80 deg of it (a few passes), so tuberosity points that happen to lie
        near the sphere do not pull it off the articular centre.
        """
        V = np.asarray(vertices_H, float)
        N = np.asarray(normals_H, float)
        r = np.linalg.norm(V, axis=1)
        u = V / np.maximum(r, 1e-12)[:, None]
        on = (np.abs(r - radius_m) < 1e-3) & ((N * u).sum(1) > 0.9)
        if on.sum() < 8:
            raise ModelError(f"the humeral head has only {int(on.sum())} vertices on its fitted sphere.")
        axis = u[on].mean(0)
        for _ in range(5):
            axis /= np.linalg.norm(axis)
            near = on & (u @ axis > np.cos(np.radians(80.0)))
            axis = u[near].mean(0)
        return cls(radius_m=float(radius_m), axis=readonly(axis / np.linalg.norm(axis)),
                   half_angle_rad=float(half_angle_rad))

    def radius_at(self, theta: np.ndarray) -> np.ndarray:
        """The cap's radius (m) at angles ``theta`` (rad) from its axis."""
        t = np.clip((np.asarray(theta, float) - self.half_angle_rad) / self.taper_rad, 0.0, 1.0)
        return self.radius_m - self.taper_depth_m * t * t * (3.0 - 2.0 * t)

    def signed_distance(self, points: np.ndarray) -> np.ndarray:
        """(m,) ``|x| - R(theta)``, m (negative inside): the distance to the sphere on the articular side,
        and an approximate one on the taper (Lipschitz at most 1.2 within 0.2 R of the surface, where
        strings run); deeper inside the head (always inside the bone too) it only says "inside"."""
        p = np.asarray(points, float)
        r = np.linalg.norm(p, axis=1)
        theta = np.arccos(np.clip((p @ self.axis) / np.maximum(r, 1e-12), -1.0, 1.0))
        return r - self.radius_at(theta)

    def key(self) -> tuple:
        return ("head cap v2", round(self.radius_m, 12), tuple(np.round(self.axis, 12)), round(self.half_angle_rad, 12),
                round(self.taper_rad, 12), round(self.taper_depth_m, 12))


def foundation_modulus(E: float, nu: float) -> float:
    """Constrained modulus E (1 - nu) / ((1 + nu)(1 - 2 nu)), Pa (module docstring)."""
    if not 0 <= nu < 0.5:
        raise InputError(f"nu must lie in [0, 0.5), given {nu}.")
    return E * (1 - nu) / ((1 + nu) * (1 - 2 * nu))


@dataclass(frozen=True, kw_only=True)
class ArticularParameters:
    """Geometry and material of the articular model (SI units)."""

    mismatch_m: float = 0.5e-3
    cartilage_thickness_m: float = 1.3e-3
    cartilage_E_Pa: float = 10e6
    labrum_E_Pa: float = 70e6
    nu: float = 0.4
    labrum: bool = True
    labrum_width_m: float = 4e-3
    labrum_thickness_m: float = 2e-3
    labrum_height_m: float = 1.2e-3
    labrum_gap_deg: tuple[float, float] | None = None  # (from, to) in the glenoid plane, 0 = superior
    version_rad: float = 0.0
    inclination_rad: float = 0.0
    defect_center_deg: float = 90.0  # anterior
    defect_half_width_deg: float = 0.0
    defect_depth_m: float = 0.0
    layers: int = 2
    spacing_m: float = 2.0e-3

    def __post_init__(self) -> None:
        import math

        for f in ("mismatch_m", "cartilage_thickness_m", "cartilage_E_Pa", "labrum_E_Pa", "nu", "labrum_width_m",
                  "labrum_thickness_m", "labrum_height_m", "version_rad", "inclination_rad", "defect_center_deg",
                  "defect_half_width_deg", "defect_depth_m", "spacing_m"):
            v = getattr(self, f)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise InputError(f"ArticularParameters.{f} must be a finite number, given {v!r}.")
        for f in ("version_rad", "inclination_rad"):
            if abs(getattr(self, f)) > MAX_TURN_RAD:
                raise InputError(f"ArticularParameters.{f} must lie within +-{MAX_TURN_RAD:.4f} rad "
                                 f"(+-{math.degrees(MAX_TURN_RAD):g} deg), given {getattr(self, f)!r}.")
        for f in ("cartilage_thickness_m", "cartilage_E_Pa", "labrum_E_Pa", "spacing_m", "labrum_width_m",
                  "labrum_thickness_m"):
            if getattr(self, f) <= 0:
                raise InputError(f"ArticularParameters.{f} must be positive, given {getattr(self, f)!r}.")
        if self.labrum_gap_deg is not None:
            gap = tuple(self.labrum_gap_deg)
            if len(gap) != 2 or not all(isinstance(x, (int, float)) and math.isfinite(x) for x in gap):
                raise InputError(f"ArticularParameters.labrum_gap_deg must be (from, to) in degrees, given "
                                 f"{self.labrum_gap_deg!r}.")
            object.__setattr__(self, "labrum_gap_deg", (float(gap[0]), float(gap[1])))

    def key(self) -> str:
        return hashlib.sha256(repr(self).encode()).hexdigest()[:16]


@dataclass(frozen=True, kw_only=True, eq=False, repr=False)
class TetMesh:
    """A tetrahedral mesh in J.

    vertices : (n, 3) m
    tets : (t, 4) int, vertex indices, positively oriented
    name : the geometry's name (also the VTK title)
    """

    vertices: np.ndarray
    tets: np.ndarray
    name: str = ""

    __repr__ = summary_repr

    def write_vtk(self, path: Path) -> Path:
        """Legacy ASCII VTK unstructured grid (the format Drake reads for volume meshes)."""
        lines = ["# vtk DataFile Version 3.0", self.name or "mesh", "ASCII", "DATASET UNSTRUCTURED_GRID",
                 f"POINTS {len(self.vertices)} double"]
        lines += [f"{x:.12g} {y:.12g} {z:.12g}" for x, y, z in self.vertices]
        lines.append(f"CELLS {len(self.tets)} {5 * len(self.tets)}")
        lines += [f"4 {a} {b} {c} {d}" for a, b, c, d in self.tets]
        lines.append(f"CELL_TYPES {len(self.tets)}")
        lines += ["10"] * len(self.tets)
        path.write_text("\n".join(lines) + "\n")
        return path


def _orient(V: np.ndarray, T: np.ndarray) -> np.ndarray:
    a, b, c, d = (V[T[:, k]] for k in range(4))
    vol = np.einsum("ij,ij->i", np.cross(b - a, c - a), d - a)
    T = T.copy()
    T[vol < 0] = T[vol < 0][:, [0, 2, 1, 3]]
    # Drop slivers (from near-collinear boundary triangles): Drake refuses flat tetrahedra.
    return T[np.abs(vol) > 1e-3 * np.median(np.abs(vol))]


def _extrude(points2d_dirs: np.ndarray, tris: np.ndarray, center: np.ndarray, r0, thickness,
             layers: int, name: str) -> TetMesh:
    """Radial extrusion of a triangulated patch of directions into prisms, then tetrahedra.

    ``r0`` (inner radius) and ``thickness`` may be scalars or per-point arrays.
    """
    n = len(points2d_dirs)
    r0 = np.broadcast_to(np.asarray(r0, float), (n,))[:, None]
    t = np.broadcast_to(np.asarray(thickness, float), (n,))[:, None]
    V = np.concatenate([center + (r0 + t * k / layers) * points2d_dirs for k in range(layers + 1)])
    tets = []
    for k in range(layers):
        lo, hi = k * n, (k + 1) * n
        for tri in tris:
            # Split each prism by the vertex-index rule (the smallest index first), which
            # makes neighbouring prisms agree on their shared quad diagonals.
            a, b, c = sorted(tri)
            A, B, C = a + lo, b + lo, c + lo
            A2, B2, C2 = a + hi, b + hi, c + hi
            tets += [(A, B, C, C2), (A, B, C2, B2), (A, B2, C2, A2)]
    return TetMesh(vertices=V, tets=_orient(V, np.array(tets)), name=name)


def _patch(outline2d: np.ndarray, spacing: float, keep) -> tuple[np.ndarray, np.ndarray]:
    """Triangulated 2-D points inside a polygon (grid + boundary), filtered by ``keep(points)``."""
    from matplotlib.path import Path as MplPath

    poly = MplPath(outline2d)
    lo, hi = outline2d.min(0), outline2d.max(0)
    gx, gy = np.meshgrid(np.arange(lo[0], hi[0] + spacing, spacing), np.arange(lo[1], hi[1] + spacing, spacing))
    grid = np.column_stack([gx.ravel(), gy.ravel()])
    inside = grid[poly.contains_points(grid, radius=-0.3 * spacing)]
    # Boundary points every ~spacing along the outline.
    seg = np.diff(np.vstack([outline2d, outline2d[:1]]), axis=0)
    bnd = []
    for p0, d in zip(outline2d, seg):
        k = max(1, int(np.ceil(np.linalg.norm(d) / spacing)))
        bnd += [p0 + d * t for t in np.arange(k) / k]
    bnd = np.array(bnd)
    # Grid points too close to the boundary make slivers.
    far = np.min(np.linalg.norm(inside[:, None] - bnd[None], axis=2), axis=1) > 0.5 * spacing
    pts = np.vstack([inside[far], bnd])
    tri = Delaunay(pts).simplices
    cen = pts[tri].mean(1)
    ok = poly.contains_points(cen) & keep(cen)
    return pts, tri[ok]


@dataclass(frozen=True, kw_only=True, eq=False, repr=False)
class ArticularModel:
    """Meshes and frames of one articular geometry (all in J at rest, SI units).

    params : the parameters it was built from
    head_radius_m : m
    normal, superior, anterior : (3,) the glenoid frame after version / inclination changes
    socket_center_m : (3,) m, centre of the socket sphere; socket_radius_m : m
    cartilage : TetMesh; labrum : TetMesh or None (no labrum, or all of it removed)
    cartilage_modulus_Pa, labrum_modulus_Pa : Pa, hydroelastic (foundation) moduli
    outline_2d : (k, 2) m, the rim outline in the glenoid plane (s, a)
    """

    params: ArticularParameters
    head_radius_m: float
    normal: np.ndarray
    superior: np.ndarray
    anterior: np.ndarray
    socket_center_m: np.ndarray
    socket_radius_m: float
    cartilage: TetMesh
    labrum: TetMesh | None
    cartilage_modulus_Pa: float
    labrum_modulus_Pa: float
    outline_2d: np.ndarray = field(repr=False)

    __repr__ = summary_repr

    def glenoid_frame(self) -> np.ndarray:
        """(3, 3) rows n, s, a (after version / inclination changes)."""
        return np.vstack([self.normal, self.superior, self.anterior])


def build_articular(glenoid: Glenoid, head_radius: float, params: ArticularParameters | None = None
                    ) -> ArticularModel:
    """Generate the glenoid cartilage and labrum meshes for a glenoid and head (module docstring)."""
    p = params or ArticularParameters()
    if p.mismatch_m < 0 or p.cartilage_thickness_m <= 0 or p.layers < 2:
        raise InputError(f"need mismatch_m >= 0, cartilage_thickness_m > 0 and layers >= 2, given {p}.")
    # Re-orient the glenoid: version about the superior axis, inclination about the anterior axis.
    R = rot_z(p.version_rad) @ rot_y(-p.inclination_rad)
    n, s, a = (R @ glenoid.normal, R @ glenoid.superior, R @ glenoid.anterior)
    R_h = head_radius
    R_s = R_h + p.mismatch_m
    center = (R_s - R_h) * n
    D = R_h + glenoid.clearance_m  # the outline's plane distance, as in Glenoid
    outline = glenoid.outline_2d()  # (s, a) about the bone centre, m
    ang = np.degrees(np.arctan2(outline[:, 1], outline[:, 0])) % 360

    def directions(uv: np.ndarray) -> np.ndarray:
        # Central projection from the head centre of plane points -D n + u s + v a onto the socket.
        X = -D * n + uv[:, :1] * s + uv[:, 1:2] * a - center
        return X / np.linalg.norm(X, axis=1)[:, None]

    def in_defect(uv: np.ndarray) -> np.ndarray:
        if p.defect_depth_m <= 0 or p.defect_half_width_deg <= 0:
            return np.zeros(len(uv), bool)
        th = np.degrees(np.arctan2(uv[:, 1], uv[:, 0])) % 360
        dth = (th - p.defect_center_deg + 180) % 360 - 180
        rim_r = np.interp(th, np.r_[np.sort(ang), np.sort(ang)[0] + 360],
                          np.r_[np.linalg.norm(outline, axis=1)[np.argsort(ang)],
                                np.linalg.norm(outline, axis=1)[np.argsort(ang)][0]])
        return (np.abs(dth) < p.defect_half_width_deg) & (np.linalg.norm(uv, axis=1) > rim_r - p.defect_depth_m)

    pts, tris = _patch(outline, p.spacing_m, lambda c: ~in_defect(c))
    cart = _extrude(directions(pts), tris, center, R_s, p.cartilage_thickness_m, p.layers, "glenoid_cartilage")
    lab = None
    if p.labrum:
        # A band beyond the rim: the outline scaled outwards by the labrum width (in the plane,
        # converted from arc length on the socket at the rim's distance).
        scale = 1 + p.labrum_width_m / max(np.linalg.norm(outline, axis=1).mean(), 1e-6)
        outer = outline * scale

        def keep(c: np.ndarray) -> np.ndarray:
            ok = ~in_defect(c)
            if p.labrum_gap_deg is not None:
                th = np.degrees(np.arctan2(c[:, 1], c[:, 0])) % 360
                lo, hi = (x % 360 for x in p.labrum_gap_deg)
                gap = (th >= lo) & (th <= hi) if lo <= hi else (th >= lo) | (th <= hi)
                ok &= ~gap
            return ok

        from matplotlib.path import Path as MplPath

        inner_poly = MplPath(outline)
        lp, lt = _patch(outer, p.spacing_m, lambda c: ~inner_poly.contains_points(c) & keep(c))
        if len(lt):
            # Wedge: the articular face rises towards the head by up to labrum_height_m at the outer edge.
            th = np.degrees(np.arctan2(lp[:, 1], lp[:, 0])) % 360
            order = np.argsort(ang)
            rim_r = np.interp(th, np.r_[ang[order], ang[order][0] + 360],
                              np.r_[np.linalg.norm(outline, axis=1)[order], np.linalg.norm(outline, axis=1)[order][0]])
            frac = np.clip((np.linalg.norm(lp, axis=1) - rim_r) / np.maximum((scale - 1) * rim_r, 1e-9), 0.0, 1.0)
            r_in = R_s - p.labrum_height_m * frac
            lab = _extrude(directions(lp), lt, center, r_in, (R_s + p.labrum_thickness_m) - r_in, p.layers, "labrum")
    return ArticularModel(params=p, head_radius_m=R_h, normal=n, superior=s, anterior=a, socket_center_m=center,
                          socket_radius_m=R_s, cartilage=cart, labrum=lab,
                          cartilage_modulus_Pa=foundation_modulus(p.cartilage_E_Pa, p.nu),
                          labrum_modulus_Pa=foundation_modulus(p.labrum_E_Pa, p.nu), outline_2d=outline)


def socket_solid(glenoid: Glenoid, head_radius: float, params: ArticularParameters | None = None, *,
                 back_radius_m: float, closed_joint_m: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The socket as one solid for the wrapping stage: vertices (n, 3) m in J and tetrahedra (t, 4).

    Its articular face is the contact model's (:func:`build_articular`, same
    parameters): the socket sphere over the cartilage and, with the labrum,
    the labrum's rising lip out to its outer edge (a removed sector or a
    defect leaves the face at the socket sphere or cut back to the rim).
    Behind the face the solid is filled along -n, as a prism over the same
    outline, to the plane ``back_radius_m`` from the head centre (beyond the
    measured bony glenoid), so no path can pass between head and socket.

    ``closed_joint_m``: if given, the face is the sphere about the head centre
    of radius ``head_radius - closed_joint_m`` instead of the socket sphere
    (the labrum's lip rising from it as before): the conformity mismatch,
    which shapes the contact patch, is closed for the wrapping, so no string
    can slip into the thin space between head and cartilage.
    """
    art = build_articular(glenoid, head_radius, params)
    p = art.params
    n, s, a = art.normal, art.superior, art.anterior
    R_s, center = art.socket_radius_m, art.socket_center_m
    if closed_joint_m is not None:
        R_s, center = head_radius - float(closed_joint_m), np.zeros(3)
    D = head_radius + glenoid.clearance_m
    outline = art.outline_2d
    rim_r = np.linalg.norm(outline, axis=1)
    ang = np.degrees(np.arctan2(outline[:, 1], outline[:, 0])) % 360
    order = np.argsort(ang)
    use_labrum = p.labrum and art.labrum is not None
    scale = 1 + p.labrum_width_m / max(rim_r.mean(), 1e-6) if use_labrum else 1.0
    pts, tris = _patch(outline * scale, p.spacing_m, lambda c: np.ones(len(c), bool))
    th = np.degrees(np.arctan2(pts[:, 1], pts[:, 0])) % 360
    rim_at = np.interp(th, np.r_[ang[order], ang[order][0] + 360], np.r_[rim_r[order], rim_r[order][0]])
    frac = np.zeros(len(pts))
    if use_labrum:
        frac = np.clip((np.linalg.norm(pts, axis=1) - rim_at) / np.maximum((scale - 1) * rim_at, 1e-9), 0.0, 1.0)
        if p.labrum_gap_deg is not None:  # no lip where the labrum sector is removed
            lo, hi = (x % 360 for x in p.labrum_gap_deg)
            gap = (th >= lo) & (th <= hi) if lo <= hi else (th >= lo) | (th <= hi)
            frac[gap] = 0.0
    X = -D * n + pts[:, :1] * s + pts[:, 1:2] * a - center
    u = X / np.linalg.norm(X, axis=1)[:, None]
    face = center + (R_s - p.labrum_height_m * frac)[:, None] * u
    depth = back_radius_m + face @ n  # distance along -n from the face to the back plane
    back = face - np.maximum(depth, 1e-3)[:, None] * n
    layers = 2
    m = len(pts)
    V = np.concatenate([face + (back - face) * (k / layers) for k in range(layers + 1)])
    tets = []
    for k in range(layers):
        lo_, hi_ = k * m, (k + 1) * m
        for tri in tris:
            i, j, k3 = sorted(tri)
            tets += [(i + lo_, j + lo_, k3 + lo_, k3 + hi_), (i + lo_, j + lo_, k3 + hi_, j + hi_),
                     (i + lo_, j + hi_, k3 + hi_, i + hi_)]
    T = np.array(tets)
    a_, b_, c_, d_ = (V[T[:, k]] for k in range(4))
    neg = np.einsum("ij,ij->i", np.cross(b_ - a_, c_ - a_), d_ - a_) < 0
    T[neg] = T[neg][:, [0, 2, 1, 3]]  # positive orientation; no sliver is dropped (the surface stays closed)
    return V, T


__all__ = ["ArticularParameters", "ArticularModel", "TetMesh", "HeadCap", "build_articular", "foundation_modulus",
           "socket_solid", "MAX_TURN_RAD", "HEAD_CAP_HALF_ANGLE_RAD", "HEAD_CAP_TAPER_RAD", "HEAD_CAP_TAPER_DEPTH_M"]
