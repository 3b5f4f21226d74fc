"""Joint-centre sphere fit and registration of the bones into frame J.

Procedure (SPEC §1, thesis §3.2), for a humerus and a scapula mesh given in
body frames whose axes are related to J by a known rotation ``R_J_mesh``
(OpenSim's X anterior, Y superior, Z lateral by default):

1. **Sphere fit** (thesis Equ. 3, after Meskers et al. 1998): the centre C and
   radius r minimise ``sum_i (r - |p_i - C|)^2`` over points p_i of the
   humeral articular surface.  The points are found automatically: start
   from the proximal 45 mm of the humerus, then iterate keeping vertices
   within 1.5 mm of the sphere whose normals point radially outward
   (cos > 0.85) and that lie above C - 20 mm (this drops the tuberosities
   and the neck).  C is the origin of J.
2. **Humerus orientation**: a rotation about C chosen by least squares so the
   Table 3 insertions (times ``scale * humerus_length``) lie on the refined
   humerus surface, with one extra residual that keeps the ISB long axis
   (C to the epicondyle midpoint; Wu et al. 2005) on -Z: the lateral offset
   of the epicondyle midpoint from the Z axis, weighted like one insertion.
   The remaining tilt is reported (0.9 deg on the default mesh).
3. **Scapula orientation**: a rotation about C (the source model's
   glenohumeral centre in the scapula mesh frame) chosen so the Table 3
   scapular origins lie on the refined scapula surface.  Translation is
   *not* freed: it would slide the points along the thin blade into a place
   where the head overlaps the scapula.
4. **Scale**: one uniform factor on the table points shared by both bones.
5. **Snap**: each attachment on a bone with a mesh in J is moved to its
   closest point on the refined surface; the distance is kept.

Forearm (TRI, BICL, BICS), thorax (LAT, PEC) and clavicle (DEL1) points are
not fitted or snapped: those bodies have no mesh in J in this model.

Quality gate (:func:`registration_problems`): a fit is refused when the
scale lies outside :data:`SCALE_RANGE` or an RMS point-to-surface distance
exceeds :data:`HUMERUS_RMS_LIMIT_M` or :data:`SCAPULA_RMS_LIMIT_M`.  A
wrong table (a mistyped coordinate, points of another subject, a table in
other axes) still "converges", but to a shrunken or mis-turned fit whose
muscles no longer start and end on the bones; every later stage would
silently compute with it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from .._repr import summary_repr
from ..errors import ModelError

#: OpenSim/MoBL-ARMS body axes (X anterior, Y superior, Z lateral) -> J
#: (X lateral, Y anterior, Z superior): a cyclic permutation, det +1.
R_J_OPENSIM = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])

#: The source model's glenohumeral centre in the default scapula mesh frame,
#: m (MyoArm ``arm/assets/myoarm_body.xml``, body ``scapphant``; see
#: sdf/meshes/README.md).
DEFAULT_SCAPULA_JOINT_CENTER = np.array([-0.00955, -0.034, 0.009])

#: Largest accepted RMS distance of the humeral table points (insertions) to
#: the humerus after registration, m.  The default anatomy reaches 1.5 mm;
#: the insertions lie on a compact, well-modelled bone, so a few mm means
#: a wrong point or a wrong frame.
HUMERUS_RMS_LIMIT_M = 3e-3

#: Largest accepted RMS distance of the scapular table points (origins) to
#: the scapula, m.  Looser than the humerus (the default reaches 6.0 mm):
#: the origins are spread over a thin blade and processes that the coarse
#: source mesh renders only roughly.
SCAPULA_RMS_LIMIT_M = 10e-3

#: Accepted range of the registration scale (table length unit / humerus
#: mesh length).  Adult humeri vary by well under a factor of two, so a
#: scale outside [0.5, 2] (or a non-positive one, which mirrors or
#: collapses the table) means the table and meshes do not belong together.
SCALE_RANGE = (0.5, 2.0)


@dataclass(frozen=True, kw_only=True, eq=False, repr=False)
class SphereFit:
    """Least-squares sphere (thesis Equ. 3).

    center : (3,) float, m; radius : float, m; rms_m : float, m (radial
    residual); n_points : int; points : (n, 3) float, the points used.
    """

    center: np.ndarray
    radius: float
    rms_m: float
    n_points: int
    points: np.ndarray

    __repr__ = summary_repr


def fit_sphere(points: np.ndarray, center0: np.ndarray | None = None) -> SphereFit:
    """Fit a sphere to points (n, 3), n >= 4, by minimising sum (r - |p - C|)^2.

    Starts from the algebraic (linear) fit, then refines the geometric
    residual with Levenberg-Marquardt.
    """
    p = np.asarray(points, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) < 4:
        raise ModelError(f"fit_sphere needs at least 4 points of shape (n, 3), given shape {p.shape}.")
    if center0 is None:
        # |p|^2 = 2 p.C + (r^2 - |C|^2): linear in (C, k).
        A = np.c_[2.0 * p, np.ones(len(p))]
        sol, *_ = np.linalg.lstsq(A, (p * p).sum(1), rcond=None)
        center0 = sol[:3]
    r0 = float(np.linalg.norm(p - center0, axis=1).mean())
    res = least_squares(lambda x: np.linalg.norm(p - x[:3], axis=1) - x[3], np.r_[center0, r0], method="lm")
    return SphereFit(center=res.x[:3].copy(), radius=float(res.x[3]), rms_m=float(np.sqrt(np.mean(res.fun**2))),
                     n_points=len(p), points=p)


def fit_humeral_head(vertices: np.ndarray, vertex_normals: np.ndarray, iterations: int = 12) -> SphereFit:
    """Find the articular surface of a humerus in J axes and fit its sphere.

    Parameters
    ----------
    vertices : (n, 3) float, m
        Humerus vertices with J's axes (shaft towards -Z), any origin.
    vertex_normals : (n, 3) float
        Outward unit normals.
    """
    v = np.asarray(vertices, float)
    nrm = np.asarray(vertex_normals, float)
    top = v[:, 2] > v[:, 2].max() - 0.045
    if top.sum() < 8:
        raise ModelError("humerus mesh has too few vertices near its proximal end to fit the head sphere.")
    fit = fit_sphere(v[top])
    for _ in range(iterations):
        d = np.linalg.norm(v - fit.center, axis=1)
        radial = (v - fit.center) / np.maximum(d, 1e-12)[:, None]
        keep = (np.abs(d - fit.radius) < 1.5e-3) & ((nrm * radial).sum(1) > 0.85) & (v[:, 2] > fit.center[2] - 0.02)
        if keep.sum() < 8:
            raise ModelError(f"humeral head sphere fit found only {int(keep.sum())} articular vertices.")
        new = fit_sphere(v[keep], fit.center)
        if np.allclose(new.center, fit.center, atol=1e-7) and abs(new.radius - fit.radius) < 1e-7:
            fit = new
            break
        fit = new
    if not 0.01 < fit.radius < 0.04:
        raise ModelError(f"humeral head radius {fit.radius * 1e3:.1f} mm is outside 10-40 mm; "
                         "is the mesh in metres and in the stated axis convention?")
    return fit


def epicondyle_midpoint(vertices: np.ndarray) -> np.ndarray:
    """Midpoint (3,) of the medial and lateral epicondyles, m.

    Taken as the medial-most and lateral-most vertices (J's X) of the
    distal 30 mm of a humerus with J's axes.
    """
    v = np.asarray(vertices, float)
    distal = v[v[:, 2] < v[:, 2].min() + 0.03]
    return 0.5 * (distal[np.argmin(distal[:, 0])] + distal[np.argmax(distal[:, 0])])


@dataclass(frozen=True, kw_only=True, repr=False)
class PointResidual:
    """Distance of one table point to its bone after registration (before snap).

    id : str, segment id; kind : ``insertion`` or ``origin``; body : the
    bone (``humerus`` or ``scapula``); distance_m : float, m.
    """

    id: str
    kind: str
    body: str
    distance_m: float

    __repr__ = summary_repr

    def describe(self) -> str:
        """``SSC2 origin on scapula 12.3 mm``: one point for messages."""
        return f"{self.id} {self.kind} on {self.body} {self.distance_m * 1e3:.1f} mm"


@dataclass(frozen=True, kw_only=True, eq=False, repr=False)
class Registration:
    """Result of placing the bones in J.

    Attributes
    ----------
    scale : float
        Uniform factor on the table's normalised coordinates (times
        ``humerus_length_m``).
    humerus_length_m : float, m
        Length of the humerus mesh along its long axis (head top to the
        distal end); the table's unit of length before ``scale``.
    R_JH_mesh, R_J_scapula_mesh : (3, 3) float
        Rotations taking mesh-frame vectors into H (= J at rest) and J.
    p_mesh_head_center : (3,) float, m
        Fitted head centre in the humerus mesh frame.
    p_scapula_mesh_joint_center : (3,) float, m
        Joint centre in the scapula mesh frame.
    humerus_rms_m, scapula_rms_m : float, m
        RMS point-to-surface distance of the fitted table points.
    humerus_axis_tilt_rad : float
        Angle between the registered ISB long axis and -Z.
    residuals : tuple of PointResidual
        The per-point table.
    problems : tuple of str
        What the quality gate found (:func:`registration_problems`); empty
        for a good fit.
    scapula_warp_max_m, scapula_warp_min_jacobian : float
        The non-rigid warp of the scapula onto the table (:mod:`.warp`): its
        largest vertex displacement, m, and smallest Jacobian determinant
        (0 and 1 without a warp).
    gate_skipped : bool
        True when the anatomy was loaded with
        ``allow_poor_registration=True``, so ``problems`` did not stop it.
    """

    scale: float
    humerus_length_m: float
    R_JH_mesh: np.ndarray
    R_J_scapula_mesh: np.ndarray
    p_mesh_head_center: np.ndarray
    p_scapula_mesh_joint_center: np.ndarray
    humerus_rms_m: float
    scapula_rms_m: float
    humerus_axis_tilt_rad: float
    residuals: tuple[PointResidual, ...]
    problems: tuple[str, ...] = ()
    gate_skipped: bool = False
    scapula_warp_max_m: float = 0.0
    scapula_warp_min_jacobian: float = 1.0

    __repr__ = summary_repr

    def worst(self, body: str | None = None, n: int = 3) -> tuple[PointResidual, ...]:
        """The ``n`` residuals farthest from their bone (on ``body`` only, if given), largest first."""
        return _worst(self.residuals, body, n)


def _worst(residuals: tuple[PointResidual, ...], body: str | None, n: int = 3) -> tuple[PointResidual, ...]:
    pts = [r for r in residuals if body is None or r.body == body]
    return tuple(sorted(pts, key=lambda r: -r.distance_m)[:n])


def registration_problems(scale: float, humerus_rms_m: float, scapula_rms_m: float,
                          residuals: tuple[PointResidual, ...]) -> tuple[str, ...]:
    """The quality gate: one sentence per failed check, empty if the fit is acceptable.

    Checks the scale against :data:`SCALE_RANGE` and the RMS distances
    against :data:`HUMERUS_RMS_LIMIT_M` and :data:`SCAPULA_RMS_LIMIT_M`;
    each sentence names the worst points (id, kind, body, distance in mm).
    """
    def worst(body: str | None) -> str:
        return ", ".join(r.describe() for r in _worst(residuals, body)) or "none"

    out: list[str] = []
    lo, hi = SCALE_RANGE
    if not (np.isfinite(scale) and lo <= scale <= hi):
        out.append(f"registration scale {scale:.4g} is outside the plausible range [{lo:g}, {hi:g}] "
                   f"(table points farthest from their bones: {worst(None)})")
    for body, rms, limit in (("humerus", humerus_rms_m, HUMERUS_RMS_LIMIT_M),
                             ("scapula", scapula_rms_m, SCAPULA_RMS_LIMIT_M)):
        if not rms <= limit:  # also catches NaN
            out.append(f"{body} RMS {rms * 1e3:.2f} mm exceeds the limit {limit * 1e3:g} mm "
                       f"(worst points: {worst(body)})")
    return tuple(out)


def fit_rotations(
    humerus_distance: Callable[[np.ndarray], np.ndarray],
    scapula_distance: Callable[[np.ndarray], np.ndarray],
    insertions: np.ndarray,
    origins: np.ndarray,
    humerus_length: float,
    p_elbow: np.ndarray,
) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """Least-squares rotations and scale (steps 2-4 of the module docstring).

    Parameters
    ----------
    humerus_distance, scapula_distance : callable
        Map points (k, 3) to unsigned distances (k,) from the refined
        meshes with J axes, centred on the joint centre, before the fitted
        rotation.
    insertions, origins : (n, 3), (m, 3) float
        Normalised table points (humerus, scapula).
    humerus_length : float, m
    p_elbow : (3,) float, m
        Epicondyle midpoint in the centred humerus mesh.

    Returns
    -------
    scale, R_h, R_s, residuals
        ``R_h``/``R_s`` rotate the centred meshes into J; residuals are the
        (n + m,) point-to-surface distances, m.
    """
    n_ins = len(insertions)

    def distances(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        s = x[0]
        R_h = Rotation.from_rotvec(x[1:4]).as_matrix()
        R_s = Rotation.from_rotvec(x[4:7]).as_matrix()
        # Table points p_J -> mesh frame: R^T p_J (row vectors: p_J @ R).
        d_h = humerus_distance((s * humerus_length * insertions) @ R_h)
        d_s = scapula_distance((s * humerus_length * origins) @ R_s)
        return d_h, d_s, R_h @ p_elbow

    def fun(x: np.ndarray) -> np.ndarray:
        d_h, d_s, elbow = distances(x)
        return np.r_[d_h, elbow[:2], d_s]

    # Start at identity: the meshes come in their source model's rest pose.
    sol = least_squares(fun, np.r_[1.0, np.zeros(6)], x_scale=np.r_[0.1, np.full(6, 0.1)])
    if not sol.success:
        raise ModelError(f"bone registration did not converge: {sol.message}")
    d_h, d_s, _ = distances(sol.x)
    if n_ins and not np.all(np.isfinite(d_h)):
        raise ModelError("bone registration produced non-finite residuals.")
    return (float(sol.x[0]), Rotation.from_rotvec(sol.x[1:4]).as_matrix(),
            Rotation.from_rotvec(sol.x[4:7]).as_matrix(), np.r_[d_h, d_s])


__all__ = ["SphereFit", "fit_sphere", "fit_humeral_head", "epicondyle_midpoint", "Registration",
           "PointResidual", "fit_rotations", "registration_problems", "R_J_OPENSIM", "DEFAULT_SCAPULA_JOINT_CENTER",
           "HUMERUS_RMS_LIMIT_M", "SCAPULA_RMS_LIMIT_M", "SCALE_RANGE"]
