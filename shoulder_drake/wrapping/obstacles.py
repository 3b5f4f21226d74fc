"""The joint's articular surfaces as wrapping obstacles: one joint for wrapping and contact.

The bone meshes were not built for contact: the source humeral head lies up
to 4 mm inside its fitted sphere around the equator, and the bony glenoid
sits ~31 mm from the head centre, leaving an ~8 mm gap that the contact
model fills with cartilage and labrum placed on the head sphere (SPEC §5).
A string wrapped over the bare meshes can run through that gap (the
biceps long head did) or miss the round head (the posterior deltoid did).
So the wrapping bodies carry the same articular geometry as the contact
model:

* humerus: the mesh united with the **head cap**
  (:class:`shoulder_drake.anatomy.articular.HeadCap`, ``Anatomy.head_cap``):
  the fitted head sphere (radius R_h about H's origin) on its articular side,
  tapering smoothly below the bone beyond it;
* scapula: the mesh (without acromion and coracoid) united with the
  **socket**, the contact model's glenoid cartilage and labrum
  (:func:`shoulder_drake.anatomy.articular.build_articular`, the same
  parameters: a labrum removed or a version change moves both stages)
  extended behind to the bony glenoid, so nothing can pass between head and
  socket.  Its articular face is the head sphere (the contact model's 0.5 mm
  conformity mismatch closed, :data:`CLOSED_JOINT_M`) with the contact
  model's labrum lip rising from it; its back lies ``SOCKET_BACK_MARGIN_M``
  beyond the measured bony glenoid, inside the bone.

The socket's is the exact signed distance of a closed triangle mesh
(closest point and winding number); the cap's is exact on the sphere and
nearly so on its taper.  Both are united with the bone's field by ``min``
before the fields are sampled and splined.
"""

from __future__ import annotations

import inspect
from dataclasses import dataclass
from functools import cache, cached_property

import numpy as np

from .._cache import content_key
from .._repr import summary_repr

#: The socket block reaches this far beyond the measured bony glenoid, into the bone, m.
SOCKET_BACK_MARGIN_M = 3e-3
#: The wrapping socket's face overlaps the head sphere by this much, m: the contact model's 0.5 mm
#: conformity mismatch is closed for the wrapping, so no string slips between head and cartilage.
CLOSED_JOINT_M = 0.3e-3
@dataclass(frozen=True, kw_only=True, eq=False, repr=False)
class Socket:
    """The glenoid socket as a closed triangle surface in J (m): cartilage and labrum faces, filled behind.

    vertices : (n, 3) m; faces : (f, 3) int, outward-oriented
    clip_radius_m : the solid is cut to ``|x| >= clip_radius_m`` (None: not cut): the contact model's
        labrum lip rises into the head sphere (it is compressed by the head there, the contact model's
        interpenetration), which no tendon can reach; for the wrapping the socket keeps only what lies
        outside the head sphere less :data:`CLOSED_JOINT_M`, or a tuberosity passing the rim at high
        elevation (SSP2 at 110-120 deg) met lip that the head itself holds down.
    """

    vertices: np.ndarray
    faces: np.ndarray
    clip_radius_m: float | None = None

    __repr__ = summary_repr

    @classmethod
    def build(cls, glenoid, head_radius_m: float, params=None) -> "Socket":
        """From the contact model's articular geometry (same parameters) and the measured bony glenoid."""
        from ..anatomy.articular import socket_solid

        V, T = socket_solid(glenoid, head_radius_m, params,
                            back_radius_m=float(glenoid.mesh_offset_m) + SOCKET_BACK_MARGIN_M,
                            closed_joint_m=CLOSED_JOINT_M)
        return cls(vertices=V, faces=_boundary(T), clip_radius_m=float(head_radius_m) - CLOSED_JOINT_M)

    def signed_distance(self, points: np.ndarray) -> np.ndarray:
        """(m,) exact signed distance, m (negative inside): closest point on the surface, sign by winding number."""
        import igl

        q = np.ascontiguousarray(np.asarray(points, float))
        V = np.ascontiguousarray(self.vertices, dtype=float)
        F = np.ascontiguousarray(self.faces, dtype=np.int64)
        d2, _, _ = igl.point_mesh_squared_distance(q, V, F)
        w = np.asarray(igl.fast_winding_number(V, F, q))
        d = np.where(w > 0.5, -1.0, 1.0) * np.sqrt(np.asarray(d2))
        if self.clip_radius_m is None:
            return d
        return np.maximum(d, self.clip_radius_m - np.linalg.norm(q, axis=1))  # CSG intersection with |x| >= clip

    def bounding_ball(self) -> tuple[np.ndarray, float]:
        """(centre (3,), radius) of a ball holding the surface, m: the signed distance is at least
        ``|x - centre| - radius`` (what lets a field build skip points far from the socket)."""
        c = self.vertices.mean(axis=0)
        return c, float(np.linalg.norm(self.vertices - c, axis=1).max())

    def key(self) -> tuple:
        return ("socket", content_key(self.vertices, self.faces), self.clip_radius_m)


@dataclass(frozen=True, kw_only=True, eq=False, repr=False)
class SocketRecipe:
    """The socket of :meth:`Socket.build` by what it is built from; the mesh is built on first use.

    A wrapper whose fields are in the cache never needs the mesh, only the
    key, and building it imports matplotlib (its polygon test): 0.2 s of a
    0.45 s cold start.  The key is the inputs and the source of the code
    that turns them into the mesh (:data:`_SOCKET_CODE`), so editing that
    code rebuilds the fields as a change of the mesh's bytes did.

    glenoid : the anatomy's Glenoid; head_radius_m : m; params : ArticularParameters or None
    """

    glenoid: object
    head_radius_m: float
    params: object = None

    __repr__ = summary_repr

    @cached_property
    def solid(self) -> Socket:
        return Socket.build(self.glenoid, self.head_radius_m, self.params)

    def signed_distance(self, points: np.ndarray) -> np.ndarray:
        """As :meth:`Socket.signed_distance` (builds the mesh the first time)."""
        return self.solid.signed_distance(points)

    def bounding_ball(self) -> tuple[np.ndarray, float]:
        """As :meth:`Socket.bounding_ball`."""
        return self.solid.bounding_ball()

    def key(self) -> tuple:
        from ..anatomy.articular import ArticularParameters

        g = self.glenoid
        params = self.params or ArticularParameters()
        return ("socket recipe", content_key(_socket_code(), g.normal, g.superior, g.anterior, g.rim_outline_m,
                                             g.bone_center_m, float(g.clearance_m), float(g.mesh_offset_m),
                                             float(self.head_radius_m), params.key(), SOCKET_BACK_MARGIN_M,
                                             CLOSED_JOINT_M))


@cache
def _socket_code() -> str:
    """Source of every function between the recipe's inputs and the socket mesh (digested by the key)."""
    from ..anatomy import articular as art
    from ..anatomy.glenoid import Glenoid

    parts = [art.build_articular, art.socket_solid, art._patch, art._extrude, art._orient, Glenoid.outline_2d,
             art.ArticularParameters.key, Socket.build, Socket.signed_distance, _boundary]
    return "\n".join(inspect.getsource(f) for f in parts)


def articular_solids(anatomy, articular) -> tuple[tuple, tuple]:
    """(humerus solids, scapula solids) united with the bones' fields for ``articular`` (None: none)."""
    if articular is None:
        return (), ()
    cap = getattr(anatomy, "head_cap", None)
    return ((cap,) if cap is not None else ()), (SocketRecipe(glenoid=anatomy.glenoid,
                                                             head_radius_m=float(anatomy.head_radius_m),
                                                             params=articular),)


def _boundary(tets: np.ndarray) -> np.ndarray:
    """Outward boundary triangles of a positively oriented tetrahedral mesh (faces used once)."""
    # Faces of tet (a, b, c, d) with outward orientation for positive volume.
    f = np.concatenate([tets[:, [1, 2, 3]], tets[:, [0, 3, 2]], tets[:, [0, 1, 3]], tets[:, [0, 2, 1]]])
    key = np.sort(f, axis=1)
    _, inv, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    return f[counts[inv.ravel()] == 1]


__all__ = ["Socket", "SocketRecipe", "articular_solids", "SOCKET_BACK_MARGIN_M", "CLOSED_JOINT_M"]
