"""Smooth non-rigid warp of a bone mesh onto the muscle table's landmarks.

The rigid registration (:mod:`.registration`) leaves the scapula's table
points up to ~12 mm off the source mesh (RMS 6 mm): the MoBL-ARMS scapula
is not the thesis's.  Snapping each attachment to the nearest surface point
then moves origins off their anatomical side (the middle deltoid's onto the
acromion's medial half, the biceps long head's towards the joint gap), and
the paths inherit it.  The disagreement is fixed at its source instead:
the bone is warped so it carries the thesis's attachments.

A thin-plate-spline displacement field (``scipy.interpolate.RBFInterpolator``,
regularised by ``smoothing``, with an affine part) is fitted to landmark
displacements and applied to the mesh vertices:

* each attachment on the bone moves its nearest surface point onto the
  table point;
* the glenoid fossa moves along its normal onto the articular position the
  contact model uses (the cartilage-bone interface ``R_head + clearance``
  from the head centre, SPEC §5), so bone and socket are congruent.

The warp is checked for folding: the Jacobian determinant of
``x -> x + u(x)`` at every vertex must stay above :data:`MIN_JACOBIAN`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._repr import summary_repr
from ..errors import ModelError

#: Smallest Jacobian determinant of the warp at any vertex before the warp is refused (folding).
MIN_JACOBIAN = 0.25
#: Regularisation of the thin-plate spline (``RBFInterpolator(smoothing=...)``), m^2 scale.
DEFAULT_SMOOTHING = 1e-6
#: Glenoid fossa vertices used as landmarks (evenly subsampled).
FOSSA_LANDMARKS = 40


@dataclass(frozen=True, kw_only=True, eq=False, repr=False)
class Warp:
    """A fitted warp and how it went (all in the bone's frame, m).

    sources : (L, 3) landmark positions before the warp
    displacements : (L, 3) their wanted displacements
    labels : (L,) what each landmark is (attachment id or ``glenoid``)
    residual_m : (L,) distance between each landmark's warped position and its target
    max_displacement_m : largest vertex displacement
    min_jacobian : smallest Jacobian determinant over the vertices
    """

    sources: np.ndarray
    displacements: np.ndarray
    labels: tuple[str, ...]
    residual_m: np.ndarray
    max_displacement_m: float
    min_jacobian: float
    smoothing: float
    _rbf: object = None

    __repr__ = summary_repr

    def __call__(self, points: np.ndarray) -> np.ndarray:
        """Warped points (n, 3), m."""
        p = np.asarray(points, float)
        return p + self._rbf(p)


def fit_warp(sources: np.ndarray, displacements: np.ndarray, labels, vertices: np.ndarray,
             smoothing: float = DEFAULT_SMOOTHING, name: str = "bone") -> Warp:
    """Fit the thin-plate-spline displacement field and check it on ``vertices`` (n, 3).

    Raises
    ------
    ModelError
        If the warp folds the mesh (Jacobian determinant below :data:`MIN_JACOBIAN`).
    """
    from scipy.interpolate import RBFInterpolator

    src = np.asarray(sources, float)
    disp = np.asarray(displacements, float)
    rbf = RBFInterpolator(src, disp, kernel="thin_plate_spline", smoothing=smoothing, degree=1)
    V = np.asarray(vertices, float)
    u = rbf(V)
    h = 1e-4
    J = np.empty((len(V), 3, 3))
    for k in range(3):
        e = np.zeros(3)
        e[k] = h
        J[:, :, k] = (rbf(V + e) - rbf(V - e)) / (2 * h)
    J += np.eye(3)
    det = np.linalg.det(J)
    residual = np.linalg.norm(src + rbf(src) - (src + disp), axis=1)
    warp = Warp(sources=src, displacements=disp, labels=tuple(labels), residual_m=residual,
                max_displacement_m=float(np.linalg.norm(u, axis=1).max()), min_jacobian=float(det.min()),
                smoothing=float(smoothing), _rbf=rbf)
    if warp.min_jacobian < MIN_JACOBIAN:
        worst = int(np.argmin(det))
        raise ModelError(f"the {name} warp folds the mesh: Jacobian determinant {det[worst]:.3f} at vertex "
                         f"{worst} ({np.round(V[worst] * 1e3, 1).tolist()} mm; allowed >= {MIN_JACOBIAN}); the "
                         "table's points are too far from this mesh for a smooth warp.")
    return warp


__all__ = ["Warp", "fit_warp", "MIN_JACOBIAN", "DEFAULT_SMOOTHING", "FOSSA_LANDMARKS"]
