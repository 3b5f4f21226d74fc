"""3-D view of a study in Drake's Meshcat: bones, muscles coloured by force, contact pressure, a slider.

:func:`solve_scene` runs the study's pipeline at a list of scapular-plane
elevations (wrapping -> forces with the contact model's stability limits
-> equilibrium) and keeps, per pose, what is drawn; :func:`show` draws it
into a :class:`pydrake.geometry.Meshcat` served on localhost and returns a
:class:`SceneView`, whose elevation slider (``Meshcat.AddSlider``, in the
page's Controls panel) steps through the poses (:meth:`SceneView.poll`).

What is drawn (paths in the scene tree under ``/shoulder``):

* ``scapula`` (opaque), ``humerus`` (translucent, at its equilibrium
  translation, so the contact patch shows through it);
* context, not part of the model: ``thorax``, a translucent ellipsoid of
  adult proportions (semi-axes :data:`THORAX_SEMI_AXES_M`, after the
  thoracic dimensions of anthropometric tables) fitted through the table's
  thoracic origins (pectoralis major, latissimus dorsi) and the scapula's
  vertebral border, and ``clavicle``, a
  tube through the table's clavicular origins (DEL1, PEC1) from the
  acromion point nearest DEL1 to a sternoclavicular end 40 mm medial of
  PEC1 (:func:`context_geometry`);
* ``muscles/<id>``: tubes whose radius and colour grow with activation
  F / Fmax (grey = silent), and ``markers/<muscle>``: a sphere in each
  muscle's identity colour at its middle segment's mid-point, keyed by name
  in the page's legend;
* ``contact/<surface>``: the hydroelastic contact surfaces coloured by
  pressure, on a scale that adapts to the study (:func:`pressure_scale_Pa`:
  the largest pressure over all poses, rounded up);
* ``inset``: the glenoid face seen en face, twice life size, beside the
  shoulder (the rim, the socket and the same contact patch);
* ``reaction``: the joint reaction on the glenoid as a black bar (1 mm per 20 N).

The legend (colour bars with units, the muscle key, the current pose's
numbers) is an HTML overlay on the page served by :mod:`.scene_page`,
which frames the Meshcat page.  :func:`screenshot` renders a page in
headless Chromium (tests, ``shoulder-drake view --screenshot``).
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
HUMERUS_ALPHA = 0.28
CONTEXT_RGBA = (0.80, 0.80, 0.86, 0.10)
#: Tube radius of a silent muscle and the extra radius at full activation, m.
TUBE_RADIUS_M = (0.6e-3, 2.4e-3)
#: Pressure scale used when no pose has contact, Pa.
PRESSURE_SCALE_PA = 10e6
#: The pose the view opens at by default: 45 deg scapular-plane elevation, rad.
DEFAULT_VIEW_ELEVATION_RAD = float(np.radians(45.0))
#: The poses of the slider by default: 0-120 deg every 10 deg, rad.
DEFAULT_VIEW_ELEVATIONS_RAD = tuple(float(x) for x in np.radians(np.arange(0.0, 121.0, 10.0)))
#: Thorax ellipsoid semi-axes (lateral, anteroposterior, vertical), m: an adult chest of
#: ~300 mm breadth and ~200 mm depth, 440 mm from the sternal notch to the lower ribs.
THORAX_SEMI_AXES_M = (0.15, 0.10, 0.22)
#: The scapular plane lies about this far anterior of the coronal plane, deg (the thorax is turned
#: by it about J's Z; 30-40 deg in the literature on scapular-plane elevation).
SCAPULAR_PLANE_DEG = 35.0
#: Meshcat's default vertical field of view, deg (three.js PerspectiveCamera of meshcat).
CAMERA_FOV_DEG = 75.0
#: Glenoid-face inset: scale and the slider's name.
INSET_SCALE = 3.0
SLIDER = "elevation (deg)"


@dataclass(frozen=True, kw_only=True, eq=False, repr=False)
class PoseState:
    """One pose as drawn: its row, humerus placement and contact surfaces.

    row : StudyRow; R_JH : (3, 3); p_J : (3,) head-centre translation, m (0 when not seated)
    surfaces : contact surfaces at the equilibrium (none when the head does not touch)
    """

    index: int
    row: StudyRow
    R_JH: np.ndarray
    p_J: np.ndarray
    surfaces: tuple[PressureSurface, ...]

    __repr__ = summary_repr


@dataclass(frozen=True, kw_only=True, eq=False, repr=False)
class StudyScene:
    """Everything drawn for a study of one method: the anatomy, the study and one :class:`PoseState` per pose.

    ``start`` is the pose the view opens at; :attr:`row` is its row.
    """

    anatomy: Anatomy
    study: ElevationStudy
    states: tuple[PoseState, ...]
    start: int = 0

    __repr__ = summary_repr

    @property
    def row(self) -> StudyRow:
        return self.states[self.start].row

    @property
    def elevations_deg(self) -> list[float]:
        return [s.row.elevation_deg for s in self.states]


#: The one-pose scene of earlier versions is a StudyScene with one pose.
PoseScene = StudyScene


def solve_scene(anatomy: Anatomy, elevations_rad: Sequence[float] | float = DEFAULT_VIEW_ELEVATIONS_RAD,
                method: str = "asfe", *, start_rad: float | None = None, hand_load_N: float = 0.0,
                disable: Sequence[str] | str = (), articular=None,
                stability_margin: float = DEFAULT_STABILITY_MARGIN, processes: int = DEFAULT_PROCESSES) -> StudyScene:
    """Run the study's pipeline at the elevations (rad) and keep what the view draws.

    ``start_rad`` (default the first elevation) is added to the poses if it
    is not one of them, and the view opens there.  Other arguments as
    :func:`~shoulder_drake.studies.elevation_study` (one force method).
    """
    elev = sorted({float(e) for e in np.atleast_1d(np.asarray(elevations_rad, float))}
                  | (set() if start_rad is None else {float(start_rad)}))
    st = elevation_study(anatomy, elev, method, hand_load_N=hand_load_N, disable=disable, articular=articular,
                         stability_margin=stability_margin, processes=processes)
    cp = st.contact_plant  # the study's own plant: no second build
    states = []
    for k, (paths, eq, row) in enumerate(zip(st.paths, st.equilibria, st.rows)):
        R = paths.pose.R_JH
        # Only a seat is drawn as one: an unseated head is shown at the reference seat,
        # and the row's status (on the page) says why.
        p = np.asarray(eq.translation_J_m, float) if eq.seated else np.zeros(3)
        cp.set_pose(R, p)
        states.append(PoseState(index=k, row=row, R_JH=R, p_J=p,
                                surfaces=tuple(cp.pressure_surfaces()) if eq.seated else ()))
    start = 0 if start_rad is None else int(np.argmin(np.abs(np.array(elev) - float(start_rad))))
    return StudyScene(anatomy=anatomy, study=st, states=tuple(states), start=start)


def solve_pose(anatomy: Anatomy, elevation_rad: float, method: str = "asfe", **kwargs) -> StudyScene:
    """:func:`solve_scene` at one elevation (no slider steps)."""
    return solve_scene(anatomy, [elevation_rad], method, **kwargs)


def pressure_scale_Pa(scene: StudyScene) -> float:
    """Top of the pressure colour scale: the study's largest contact pressure, rounded up to a round number
    (1, 1.2, 1.5, 2, 2.5, 3, 4, 5, 6 or 8 x 10^k Pa: never below the peak, at most a third above it)."""
    peak = max((float(np.max(s.pressure_Pa)) for st in scene.states for s in st.surfaces if len(s.pressure_Pa)),
               default=0.0)
    if peak <= 0:
        return PRESSURE_SCALE_PA
    e = 10.0 ** np.floor(np.log10(peak))
    return float(next(m * e for m in (1.0, 1.2, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0) if m * e >= peak))


# -- geometry -----------------------------------------------------------------------------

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


@dataclass(frozen=True, kw_only=True, eq=False, repr=False)
class Context:
    """Thorax ellipsoid (centre (3,) m, axes (3, 3) columns lateral/anterior/superior, semi-axes (3,) m)
    and the clavicle polyline ((n, 3) m), in J."""

    thorax_center_m: np.ndarray
    thorax_axes: np.ndarray
    thorax_semi_axes_m: np.ndarray
    clavicle_m: np.ndarray

    __repr__ = summary_repr


def context_geometry(anatomy: Anatomy) -> Context:
    """Thorax and clavicle for context (module docstring): fitted to the table's attachments (and the
    thorax to the scapula's vertebral border, which lies on the ribs)."""
    from scipy.optimize import least_squares

    by_id = {m.id: m for m in anatomy.muscles}
    thor = np.array([m.p_J_origin for m in anatomy.muscles if m.origin_body == "thorax"]).reshape(-1, 3)
    # The scapula's vertebral border lies on the ribs: its most medial vertices join the fit.
    sv = np.asarray(anatomy.scapula.vertices, float)
    border = sv[np.argsort(sv[:, 0])[:12]]
    thor = np.vstack([thor, border])
    semi = np.array(THORAX_SEMI_AXES_M)

    def axes(yaw: float) -> np.ndarray:  # the thorax turned about J's Z (the scapular plane is ~30 deg forward)
        c, s = np.cos(yaw), np.sin(yaw)
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

    R = axes(np.radians(-SCAPULAR_PLANE_DEG))

    def res(x):
        q = (thor - x) @ R / semi
        return np.linalg.norm(q, axis=1) - 1.0

    x0 = np.array([-0.17, 0.02, -0.12])
    x = least_squares(res, x0, bounds=([-0.4, -0.2, -0.4], [0.0, 0.2, 0.1])).x if len(thor) >= 4 else x0
    pts = [p for p in (by_id.get("DEL1"), by_id.get("PEC1")) if p is not None]
    if len(pts) == 2:
        d1, p1 = pts[0].p_J_origin, pts[1].p_J_origin
        sv = anatomy.scapula.vertices
        ac = sv[np.argmin(np.linalg.norm(sv - d1, axis=1))]  # the acromioclavicular end
        sc = p1 + 0.04 * (p1 - d1) / np.linalg.norm(p1 - d1)
        clav = np.array([ac, d1, p1, sc])
    else:
        clav = np.zeros((0, 3))
    return Context(thorax_center_m=x, thorax_axes=R, thorax_semi_axes_m=semi, clavicle_m=clav)


def ellipsoid_mesh(center, axes, semi, n: int = 24) -> tuple[np.ndarray, np.ndarray]:
    """A UV-sphere triangle mesh of an ellipsoid: vertices (m, 3), triangles (t, 3)."""
    th = np.linspace(0, np.pi, n // 2 + 1)
    ph = np.linspace(0, 2 * np.pi, n, endpoint=False)
    T, P = np.meshgrid(th, ph, indexing="ij")
    unit = np.stack([np.sin(T) * np.cos(P), np.sin(T) * np.sin(P), np.cos(T)], -1).reshape(-1, 3)
    V = center + (unit * semi) @ axes.T
    tris = []
    for i in range(n // 2):
        for j in range(n):
            a, b = i * n + j, i * n + (j + 1) % n
            tris += [(a, a + n, b + n), (a, b + n, b)]
    return V, np.array(tris, int)


def camera_frame(scene: StudyScene, ctx: Context) -> tuple[np.ndarray, np.ndarray, float]:
    """(eye (3,), target (3,), bounding radius m): the whole shoulder over every pose in view.

    The camera looks from anterior, a little lateral and superior (the
    scapular plane, where the arm rises, is seen nearly face on); its
    distance fits the bounding sphere of the scapula, the clavicle and the
    humerus at every pose into Meshcat's field of view.
    """
    a = scene.anatomy
    pts = [a.scapula.vertices, ctx.clavicle_m.reshape(-1, 3)]
    pts += [a.humerus.vertices @ s.R_JH.T + s.p_J for s in scene.states]
    P = np.vstack(pts)
    lo, hi = P.min(0), P.max(0)
    centre = 0.5 * (lo + hi)
    radius = float(np.linalg.norm(P - centre, axis=1).max())
    view = np.array([0.35, 1.0, 0.30])
    view /= np.linalg.norm(view)
    dist = 1.05 * radius / np.tan(np.radians(CAMERA_FOV_DEG) / 2)
    # Aim a little to the shoulder's lateral side, so the shoulder sits right of the legend (lower left).
    right = np.cross(-view, [0.0, 0.0, 1.0])
    target = centre - 0.25 * radius * right / np.linalg.norm(right)
    return target + dist * view, target, radius


def _rgb(cmap: str, x: np.ndarray) -> np.ndarray:
    import matplotlib

    return np.asarray(matplotlib.colormaps[cmap](np.clip(x, 0.0, 1.0)))[..., :3]


def muscle_rgb(activation: float) -> tuple[float, float, float]:
    """Tube colour: grey when silent (< 0.1 % Fmax), else autumn_r from yellow (low) to red (Fmax)."""
    if activation < 1e-3:
        return (0.62, 0.64, 0.68)
    return tuple(float(c) for c in _rgb("autumn_r", 0.15 + 0.85 * activation))


def muscle_key(anatomy: Anatomy) -> list[tuple[str, str, tuple[float, float, float]]]:
    """[(muscle name, marker segment id, rgb)]: one identity colour per muscle of the table (tab20)."""
    names = list(dict.fromkeys(m.muscle for m in anatomy.muscles))
    out = []
    for k, name in enumerate(names):
        segs = [m.id for m in anatomy.muscles if m.muscle == name]
        rgb = tuple(float(c) for c in _rgb("tab20", np.array(k % 20 / 19.0)))
        out.append((name, segs[len(segs) // 2], rgb))
    return out


from .scene_draw import SceneView, show  # noqa: E402  (drawing lives beside: this module stays small)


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


__all__ = ["StudyScene", "PoseScene", "PoseState", "SceneView", "solve_scene", "solve_pose", "show", "tube",
           "screenshot", "find_chromium", "pressure_scale_Pa", "context_geometry", "camera_frame", "muscle_key",
           "muscle_rgb", "SLIDER", "DEFAULT_VIEW_ELEVATIONS_RAD", "DEFAULT_VIEW_ELEVATION_RAD"]
