"""Bone meshes: loading, validation, refinement and inside/outside queries.

The source meshes are coarse (the default humerus has 309 vertices) and not
watertight.  For wrapping they are refined by two Loop subdivisions
(:func:`loop_subdivide`; edges not shared by exactly two faces are
creases); the prototype found two converged (<= 0.2 mm rms change after a
third).  Inside/outside is decided by the generalised winding number
(libigl's fast winding number), which stays reliable on meshes with holes
where ray parity tests fail.  Mesh "repair" is deliberately not used: it
moved vertices by up to 12 mm on these meshes.

The acromion and coracoid are excluded volumes
(:class:`~.regions.HalfSpaceRegion`, built from the glenoid frame in
:mod:`.glenoid`): the thesis let muscles pass through these two processes.
A point inside one is never "inside" the wrapping surface, whose signed
distance is the CSG difference bone minus the volumes.  The refined faces
inside them carry region labels (``face_region``) for display and tests.
"""

from __future__ import annotations

import atexit
import hashlib
import weakref
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING
from pathlib import Path

import numpy as np

if TYPE_CHECKING:
    import igl
    import trimesh

    from .regions import HalfSpaceRegion

from .._checks import finite_array, readonly
from .._repr import summary_repr
from ..errors import InputError

#: Face region codes on a refined mesh.
REGION_WRAP = 0
REGION_ACROMION = 1
REGION_CORACOID = 2
REGION_NAMES = ("wrapping", "acromion", "coracoid")

#: Loop subdivisions applied to build the wrapping surface.
DEFAULT_SUBDIVISIONS = 2


def loop_subdivide(vertices: np.ndarray, faces: np.ndarray, levels: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Loop subdivision that tolerates holes and non-manifold edges.

    Why our own: trimesh's ``subdivide_loop`` produced 40-180 mm spikes on
    the default meshes (they have 3 and 23 edges shared by three faces) and
    ``igl.loop`` crashes on such input.  Here every edge not shared by
    exactly two faces is treated as a crease (boundary rule), which is
    what Loop's scheme prescribes for boundaries, so no input can break it.

    Rules (Loop 1987, Warren's weights): interior edge point
    3/8 (a + b) + 1/8 (c + d); crease edge point (a + b) / 2; interior vertex
    (1 - n beta) v + beta sum(neighbours), beta = 3/(8n) (n > 3), 3/16 (n = 3);
    vertex on exactly two crease edges 3/4 v + 1/8 (p + q); other crease
    vertices stay fixed.

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (f, 3) int
    levels : int, number of subdivisions

    Returns
    -------
    vertices : (n', 3) float, faces : (4**levels * f, 3) int
    """
    import scipy.sparse as sp

    V = np.asarray(vertices, dtype=float)
    F = np.asarray(faces, dtype=np.int64)
    for _ in range(int(levels)):
        nv, nf = len(V), len(F)
        he = np.vstack([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])  # half-edges, face-major blocks
        opp = np.concatenate([F[:, 2], F[:, 0], F[:, 1]])  # vertex opposite each half-edge
        key = np.sort(he, axis=1)
        edges, inv, count = np.unique(key, axis=0, return_inverse=True, return_counts=True)
        inv = inv.ravel()
        ne = len(edges)
        crease = count != 2
        # Odd (edge) points.
        opp_sum = np.zeros((ne, 3))
        np.add.at(opp_sum, inv, V[opp])
        odd = 0.375 * (V[edges[:, 0]] + V[edges[:, 1]]) + 0.125 * opp_sum
        odd[crease] = 0.5 * (V[edges[crease, 0]] + V[edges[crease, 1]])
        # Even (vertex) points.
        a, b = edges[:, 0], edges[:, 1]
        adj = sp.coo_matrix((np.ones(2 * ne), (np.r_[a, b], np.r_[b, a])), shape=(nv, nv)).tocsr()
        valence = np.asarray(adj.sum(1)).ravel()
        nb_sum = adj @ V
        beta = np.where(valence > 3, 3.0 / (8.0 * np.maximum(valence, 1)), 3.0 / 16.0)
        even = (1.0 - valence * beta)[:, None] * V + beta[:, None] * nb_sum
        cadj = sp.coo_matrix((np.ones(2 * crease.sum()), (np.r_[a[crease], b[crease]], np.r_[b[crease], a[crease]])),
                             shape=(nv, nv)).tocsr()
        n_crease = np.asarray(cadj.sum(1)).ravel()
        two = n_crease == 2
        even[two] = 0.75 * V[two] + 0.125 * (cadj @ V)[two]
        corner = (n_crease > 0) & ~two
        even[corner] = V[corner]
        even[valence == 0] = V[valence == 0]
        # Four children per face.
        e = (inv + nv).reshape(3, nf).T  # edge-point ids of edges (01, 12, 20)
        F = np.vstack([
            np.column_stack([F[:, 0], e[:, 0], e[:, 2]]),
            np.column_stack([F[:, 1], e[:, 1], e[:, 0]]),
            np.column_stack([F[:, 2], e[:, 2], e[:, 1]]),
            e,
        ])
        V = np.vstack([even, odd])
    return V, F


def file_sha256(path: str | Path) -> str:
    """Hex SHA-256 of a file's bytes (used to key caches and name anatomies)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def load_mesh(path: str | Path, argument: str = "mesh") -> trimesh.Trimesh:
    """Load and validate a triangle mesh file (STL, OBJ, PLY, ...).

    Parameters
    ----------
    path : str or Path
        Mesh file, coordinates in metres.
    argument : str
        Name of the argument, used in error messages.

    Raises
    ------
    InputError
        If the file is missing or not a readable mesh (empty, an STL whose
        bytes are neither binary nor ASCII STL, no triangles), or the mesh is degenerate:
        fewer than 4 faces, non-finite vertices, zero area, or a size that
        is not bone-like in metres (bounding box diagonal outside 1 cm - 2 m).
    """
    p = Path(path)
    if not p.is_file():
        raise InputError(f"{argument} file does not exist: {str(p)!r}.")
    unreadable = f"{argument} file {str(p)!r} is not a readable mesh"
    if p.stat().st_size == 0:
        raise InputError(f"{unreadable}: the file is empty.")
    if p.suffix.lower() == ".stl":
        problem = _stl_problem(p)
        if problem:
            raise InputError(f"{unreadable}: {problem}.")
    import trimesh  # here, not at import: a cached anatomy needs neither trimesh nor libigl (1.4 s)

    try:
        mesh = trimesh.load(p, force="mesh", process=True)
    except Exception as exc:  # trimesh raises many types on bad files
        raise InputError(f"{unreadable}: {type(exc).__name__}: {exc}.") from None
    if not isinstance(mesh, trimesh.Trimesh) or len(getattr(mesh, "faces", [])) == 0:
        raise InputError(f"{unreadable}: no triangles found.")
    if len(mesh.faces) < 4:
        n = len(getattr(mesh, "faces", []))
        raise InputError(f"{argument} {str(p)!r} is degenerate: it has {n} faces, at least 4 are needed.")
    if not np.all(np.isfinite(mesh.vertices)):
        raise InputError(f"{argument} {str(p)!r} has non-finite vertex coordinates.")
    if mesh.area <= 0.0:
        raise InputError(f"{argument} {str(p)!r} is degenerate: zero surface area.")
    diag = float(np.linalg.norm(mesh.bounds[1] - mesh.bounds[0]))
    if not 0.01 <= diag <= 2.0:
        raise InputError(
            f"{argument} {str(p)!r} has a bounding-box diagonal of {diag:g}; bone meshes must be "
            "in metres (allowed 0.01 to 2). Convert millimetres by scaling with 0.001."
        )
    return mesh


def _stl_problem(p: Path) -> str:
    """Why a file is not an STL (empty string if it looks like one).

    Checked here rather than left to trimesh: on bytes that are neither
    binary nor ASCII STL it guesses a text encoding (needing the optional
    ``charset_normalizer``) and may return an empty mesh or an obscure error.
    """
    with p.open("rb") as fh:
        head = fh.read(84)
    size = p.stat().st_size
    # Binary STL: 80-byte header, uint32 triangle count, 50 bytes per triangle.
    if len(head) == 84 and size == 84 + 50 * int.from_bytes(head[80:84], "little"):
        return ""
    text = p.read_bytes()
    try:
        body = text.decode("ascii")
    except UnicodeDecodeError:
        return (f"neither a binary STL ({size} bytes, which does not match the triangle count in the header) "
                "nor an ASCII STL (non-ASCII bytes)")
    if not body.lstrip().lower().startswith("solid") or "facet" not in body.lower():
        return "an ASCII file that is not an STL (no 'solid ... facet' records)"
    return ""


#: Bones that built an AABB tree; their trees are dropped at exit (see :func:`_drop_trees`).
_TREE_OWNERS: "weakref.WeakSet" = weakref.WeakSet()


@atexit.register
def _drop_trees() -> None:
    """Free the libigl AABB trees before interpreter teardown.

    nanobind reports every libigl object still alive when its module is torn
    down ("nanobind: leaked 2 instances!") on stderr, which broke the CLI's
    promise that ``--quiet`` prints nothing but errors.
    """
    for bone in list(_TREE_OWNERS):
        bone.__dict__.pop("_aabb", None)


@dataclass(frozen=True, kw_only=True, eq=False, repr=False)
class BoneMesh:
    """A bone in its body frame, raw and refined, with wrapping regions.

    Attributes
    ----------
    name : str
        ``humerus`` (frame H) or ``scapula`` (frame J).
    vertices : (n, 3) float, m
        Source vertices, registered into the body frame.
    faces : (f, 3) int
    refined_vertices : (N, 3) float, m
        After :data:`DEFAULT_SUBDIVISIONS` Loop subdivisions.
    refined_faces : (F, 3) int
    face_region : (F,) int8
        Region code of each refined face (:data:`REGION_NAMES`).
    exclusions : tuple of HalfSpaceRegion
        Volumes (body frame) that are not part of the wrapping body.
    source : str
        File the mesh came from; ``sha256`` its content hash.
    """

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    refined_vertices: np.ndarray
    refined_faces: np.ndarray
    face_region: np.ndarray
    source: str
    sha256: str
    exclusions: tuple[HalfSpaceRegion, ...] = ()

    __repr__ = summary_repr

    @classmethod
    def build(cls, name: str, vertices: np.ndarray, faces: np.ndarray, source: str, sha256: str,
              subdivisions: int = DEFAULT_SUBDIVISIONS) -> "BoneMesh":
        """Refine a registered mesh; regions start all-wrapping."""
        v, f = np.asarray(vertices, dtype=float), np.asarray(faces, dtype=np.int64)
        rv, rf = loop_subdivide(v, f, int(subdivisions))
        return cls(name=name, vertices=readonly(v), faces=readonly(f, np.int64), refined_vertices=readonly(rv),
                   refined_faces=readonly(rf, np.int64), face_region=readonly(np.zeros(len(rf)), np.int8),
                   source=source, sha256=sha256)

    def with_regions(self, face_region: np.ndarray, exclusions: tuple = ()) -> "BoneMesh":
        """Copy with face region codes (F,) int and the excluded volumes they came from."""
        r = np.asarray(face_region, dtype=np.int8)
        if r.shape != (len(self.refined_faces),):
            raise InputError(f"face_region must have shape ({len(self.refined_faces)},), given {r.shape}.")
        return BoneMesh(name=self.name, vertices=self.vertices, faces=self.faces,
                        refined_vertices=self.refined_vertices, refined_faces=self.refined_faces,
                        face_region=readonly(r, np.int8), source=self.source, sha256=self.sha256,
                        exclusions=tuple(exclusions))

    # -- queries -----------------------------------------------------------
    @property
    def trimesh(self) -> trimesh.Trimesh:
        """The refined mesh as a :class:`trimesh.Trimesh` (new object each call)."""
        import trimesh

        return trimesh.Trimesh(self.refined_vertices, self.refined_faces, process=False)

    def region_mask(self, region: int) -> np.ndarray:
        """(F,) bool mask of refined faces with the given region code."""
        return self.face_region == region

    def winding_number(self, points: np.ndarray) -> np.ndarray:
        """Generalised winding number (n,) of points (n, 3) in the body frame, m."""
        q = finite_array("points", points, (None, 3))
        import igl

        return np.asarray(igl.fast_winding_number(self.refined_vertices, self.refined_faces, q))

    def closest(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Closest points on the refined surface.

        Returns
        -------
        closest : (n, 3) float, m
        distance : (n,) float, m (unsigned)
        face : (n,) int, refined face index
        """
        q = finite_array("points", points, (None, 3))
        d2, face, c = self._aabb.squared_distance(self.refined_vertices, self.refined_faces, q)
        return np.asarray(c), np.sqrt(np.asarray(d2)), np.asarray(face)

    def __getstate__(self) -> dict:
        # The AABB tree (a libigl object) does not pickle; workers rebuild it on first use.
        state = dict(self.__dict__)
        state.pop("_aabb", None)
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)

    @cached_property
    def _aabb(self) -> "igl.AABB":
        # Built once per bone (~30 ms); makes each distance query ~1 ms.
        import igl

        tree = igl.AABB()
        tree.init(self.refined_vertices, self.refined_faces)
        _TREE_OWNERS.add(self)
        return tree

    def contains(self, points: np.ndarray, *, wrapping_only: bool = True) -> np.ndarray:
        """(n,) bool: is each point inside the bone?

        With ``wrapping_only`` a point inside an excluded volume (acromion,
        coracoid) counts as outside, so wrapping paths may cross those
        processes.
        """
        inside = self.winding_number(points) > 0.5
        if wrapping_only:
            for region in self.exclusions:
                inside &= ~region.contains(points)
        return inside

    def signed_distance(self, points: np.ndarray, *, wrapping_only: bool = True) -> np.ndarray:
        """(n,) signed distance to the surface, m; negative inside.

        With ``wrapping_only`` this is the CSG difference bone minus the
        excluded volumes with rounded cut edges (:func:`~.regions.csg_difference`),
        the surface the wrapper uses.
        """
        from .regions import csg_difference, regions_signed_distance

        _, d, _ = self.closest(points)
        phi = np.where(self.winding_number(points) > 0.5, -d, d)
        if wrapping_only and self.exclusions:
            phi = csg_difference(phi, regions_signed_distance(self.exclusions, points))
        return phi


__all__ = ["BoneMesh", "load_mesh", "file_sha256", "REGION_NAMES", "REGION_WRAP", "REGION_ACROMION",
           "REGION_CORACOID", "DEFAULT_SUBDIVISIONS"]
