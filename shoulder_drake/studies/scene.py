"""3-D view of one pose in Drake's Meshcat: bones, muscle paths coloured by force, contact pressure.

:func:`solve_pose` runs the study's pipeline at one elevation (wrapping ->
forces with the contact model's stability limits -> equilibrium) and
:func:`show` draws it into a :class:`pydrake.geometry.Meshcat` served on
localhost.  Muscles are tubes: radius and colour grow with activation
F / Fmax (grey = silent).  The contact surfaces are coloured by hydroelastic
pressure; the humerus is drawn translucent so the patch on the glenoid
shows through it.  :func:`screenshot` renders the page in headless
Chromium (used by the tests and by ``shoulder-drake view --screenshot``).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Sequence

import numpy as np

from .._repr import summary_repr
from ..anatomy.model import Anatomy
from ..errors import InputError, ModelError
from .elevation import DEFAULT_PROCESSES, DEFAULT_STABILITY_MARGIN, elevation_study
from .results import ElevationStudy, StudyRow

if TYPE_CHECKING:
    from ..contact.plant import PressureSurface

BONE_RGBA = (0.90, 0.86, 0.78, 1.0)
HUMERUS_ALPHA = 0.3
#: Tube radius of a silent muscle and the extra radius at full activation, m.
TUBE_RADIUS_M = (0.6e-3, 2.4e-3)
#: Pressure at the top of the colour scale, Pa.
PRESSURE_SCALE_PA = 10e6
#: The pose the view shows by default: 45 deg scapular-plane elevation, rad.
DEFAULT_VIEW_ELEVATION_RAD = float(np.radians(45.0))


@dataclass(frozen=True, kw_only=True, eq=False, repr=False)
class PoseScene:
    """Everything drawn for one pose.

    anatomy : Anatomy
    study : the one-pose :class:`ElevationStudy` (its row, paths, solution, equilibrium)
    R_JH : (3, 3) humerus orientation; p_J : (3,) head-centre translation, m
    surfaces : contact surfaces at the equilibrium (:class:`~shoulder_drake.contact.plant.PressureSurface`)
    """

    anatomy: Anatomy
    study: ElevationStudy
    R_JH: np.ndarray
    p_J: np.ndarray
    surfaces: tuple[PressureSurface, ...]

    __repr__ = summary_repr

    @property
    def row(self) -> StudyRow:
        return self.study.rows[0]


def solve_pose(anatomy: Anatomy, elevation_rad: float, method: str = "asfe", *, hand_load_N: float = 0.0,
               disable: Sequence[str] = (), articular=None, stability_margin: float = DEFAULT_STABILITY_MARGIN,
               processes: int = DEFAULT_PROCESSES) -> PoseScene:
    """Run the study's pipeline at one scapular-plane elevation and keep what the view needs.

    Parameters
    ----------
    anatomy : Anatomy
    elevation_rad : GH elevation in the scapular plane, rad (0..120 deg)
    method : force method (:data:`shoulder_drake.forces.METHODS`)
    hand_load_N, disable, articular, stability_margin, processes :
        as :func:`~shoulder_drake.studies.elevation_study`

    Returns
    -------
    PoseScene
        With the humerus at its equilibrium translation and the contact
        surfaces there (none when the head does not touch).
    """
    st = elevation_study(anatomy, [elevation_rad], method, hand_load_N=hand_load_N, disable=disable,
                         articular=articular, stability_margin=stability_margin, processes=processes)
    eq = st.equilibria[0]
    R = st.paths[0].pose.R_JH
    cp = st.contact_plant  # the study's own plant: no second build
    # Only a seat is drawn as one: an unseated head (dislocated, no contact, not converged)
    # is shown at the reference seat, and the row's status says why.
    p = np.asarray(eq.translation_J_m, float) if eq.seated else np.zeros(3)
    cp.set_pose(R, p)
    return PoseScene(anatomy=anatomy, study=st, R_JH=R, p_J=p, surfaces=tuple(cp.pressure_surfaces()))


def tube(points: np.ndarray, radius: float, sides: int = 10) -> tuple[np.ndarray, np.ndarray]:
    """A closed tube around a polyline.

    Parameters
    ----------
    points : (n, 3) polyline, n >= 2 (repeated points are dropped)
    radius : m
    sides : vertices per ring

    Returns
    -------
    vertices (n * sides + 2, 3), triangles (t, 3) int, outward-facing
    """
    P = np.asarray(points, float)
    keep = np.r_[True, np.linalg.norm(np.diff(P, axis=0), axis=1) > 1e-9]
    P = P[keep]
    if len(P) < 2:
        raise InputError(f"points must hold at least 2 distinct points, given {len(P)}.")
    t = np.gradient(P, axis=0)
    t /= np.linalg.norm(t, axis=1)[:, None]
    # Parallel-transported normals: no twisting where the path bends.
    a = np.eye(3)[int(np.argmin(np.abs(t[0])))]
    nrm = [np.cross(t[0], a) / np.linalg.norm(np.cross(t[0], a))]
    for k in range(1, len(P)):
        v = nrm[-1] - (nrm[-1] @ t[k]) * t[k]
        nrm.append(v / np.linalg.norm(v))
    N = np.array(nrm)
    B = np.cross(t, N)
    ang = 2 * np.pi * np.arange(sides) / sides
    rings = P[:, None, :] + radius * (np.cos(ang)[None, :, None] * N[:, None, :] +
                                      np.sin(ang)[None, :, None] * B[:, None, :])
    V = np.vstack([rings.reshape(-1, 3), P[0], P[-1]])
    tris = []
    for k in range(len(P) - 1):
        for j in range(sides):
            a0, a1 = k * sides + j, k * sides + (j + 1) % sides
            b0, b1 = a0 + sides, a1 + sides
            tris += [(a0, a1, b1), (a0, b1, b0)]
    c0, c1 = len(V) - 2, len(V) - 1
    last = (len(P) - 1) * sides
    for j in range(sides):
        tris.append((c0, (j + 1) % sides, j))
        tris.append((c1, last + j, last + (j + 1) % sides))
    return V, np.array(tris, int)


def _rgb(cmap: str, x: np.ndarray) -> np.ndarray:
    import matplotlib

    return np.asarray(matplotlib.colormaps[cmap](np.clip(x, 0.0, 1.0)))[..., :3]


def show(scene: PoseScene, meshcat=None, *, port: int | None = None):
    """Draw ``scene`` into ``meshcat`` (a new :class:`pydrake.geometry.Meshcat` on ``port`` if None).

    Paths in the scene tree: ``/shoulder/scapula``, ``/shoulder/humerus``,
    ``/shoulder/muscles/<id>``, ``/shoulder/contact/<surface>``,
    ``/shoulder/reaction``.  Returns the Meshcat instance.
    """
    from pydrake.geometry import Meshcat, MeshcatParams, Rgba
    from pydrake.math import RigidTransform, RotationMatrix

    from .._log import follow_drake

    follow_drake()  # importing pydrake resets its logger's level

    st = scene.study
    a = scene.anatomy
    row = scene.row
    if meshcat is None:
        params = MeshcatParams()
        params.show_stats_plot = False
        if port is not None:
            params.port = int(port)
        meshcat = Meshcat(params)
    mc = meshcat
    mc.Delete("/shoulder")
    mc.SetProperty("/Grid", "visible", False)
    mc.SetProperty("/Axes", "visible", False)
    mc.SetTriangleMesh("/shoulder/scapula", *_mesh(a.scapula.vertices, a.scapula.faces), Rgba(*BONE_RGBA))
    mc.SetTriangleMesh("/shoulder/humerus/bone", *_mesh(a.humerus.vertices, a.humerus.faces),
                       Rgba(*BONE_RGBA[:3], HUMERUS_ALPHA))
    mc.SetTransform("/shoulder/humerus", RigidTransform(RotationMatrix(scene.R_JH), scene.p_J))
    act = np.asarray(row.forces_N) / np.maximum(a.fmax_N, 1e-9)
    for k, mp in enumerate(st.paths[0].paths):
        r = TUBE_RADIUS_M[0] + TUBE_RADIUS_M[1] * np.sqrt(max(act[k], 0.0))
        V, T = tube(mp.points, r)
        rgba = Rgba(0.62, 0.64, 0.68, 1.0) if act[k] < 1e-3 else Rgba(*_rgb("autumn_r", 0.15 + 0.85 * act[k]), 1.0)
        mc.SetTriangleMesh(f"/shoulder/muscles/{mp.id}", *_mesh(V, T), rgba)
    for s in scene.surfaces:
        name = s.name.split("::")[-1]
        C = _rgb("viridis", s.pressure_Pa / PRESSURE_SCALE_PA)
        # Lift the patch 0.2 mm off the head along the outward normal of the
        # glenoid so it is not z-fighting with the bone surfaces.
        lift = 2e-4 * a.glenoid.normal
        mc.SetTriangleColorMesh(f"/shoulder/contact/{name}", *_mesh(s.vertices_J_m + lift, s.triangles),
                                np.asfortranarray(C.T))
    R = np.asarray(st.solutions[0].joint_reaction_J_N, float)
    if np.linalg.norm(R) > 0:
        # The reaction on the glenoid, drawn from the head centre: 1 mm per 20 N.
        pts = np.array([scene.p_J, scene.p_J + R / 20.0 * 1e-3])
        V, T = tube(pts, 1.2e-3, sides=12)
        mc.SetTriangleMesh("/shoulder/reaction", *_mesh(V, T), Rgba(0.1, 0.1, 0.1, 1.0))
    # Looking into the glenoid from lateral, a little from the front and from
    # above: the pressure patch through the translucent head, the cuff and
    # the deltoid around it.
    g = a.glenoid
    target = scene.p_J - a.head_radius_m * g.normal
    mc.SetCameraPose(target + 0.11 * g.normal + 0.05 * g.anterior + 0.04 * g.superior, target)
    mc.Flush()
    return mc


def _mesh(V: np.ndarray, T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(3, n) float and (3, t) int32 Fortran-ordered arrays, as Meshcat's mesh calls take them."""
    return np.asfortranarray(np.asarray(V, float).T), np.asfortranarray(np.asarray(T).T.astype(np.int32))


def find_chromium() -> str | None:
    """Path of a Chromium executable (``$CHROMIUM``, ``chromium``, ``chromium-browser``, ``google-chrome``)."""
    env = os.environ.get("CHROMIUM")
    if env:
        return env
    for name in ("chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name)
        if path:
            return path
    return None


def screenshot(url: str, png: Path, *, width: int = 1200, height: int = 900, wait_ms: int = 8000,
               chromium: str | None = None, timeout_s: float = 120.0) -> Path:
    """Render ``url`` in headless Chromium (software WebGL) and save a PNG.

    ``wait_ms`` is Chromium's virtual-time budget: the page's scripts,
    its websocket to the Meshcat server and the first frames run before the
    capture.  Raises :class:`~shoulder_drake.errors.ModelError` when no
    Chromium is found or it fails.
    """
    exe = chromium or find_chromium()
    if exe is None:
        raise ModelError("no Chromium found (install Debian's chromium, or set $CHROMIUM to its path).")
    png = Path(png).resolve()
    png.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="sd-chromium-") as profile:
        cmd = [exe, "--headless", "--no-sandbox", "--disable-gpu", "--use-angle=swiftshader",
               "--enable-unsafe-swiftshader", "--disable-quic", "--no-first-run",
               "--disable-background-networking", "--disable-component-update", "--disable-sync",
               f"--user-data-dir={profile}", f"--window-size={int(width)},{int(height)}",
               f"--virtual-time-budget={int(wait_ms)}", f"--screenshot={png}", url]
        res = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s)
    if res.returncode != 0 or not png.exists():
        raise ModelError(f"Chromium failed (exit {res.returncode}) rendering {url}: {res.stderr[-500:]}")
    return png


__all__ = ["PoseScene", "solve_pose", "show", "tube", "screenshot", "find_chromium"]
