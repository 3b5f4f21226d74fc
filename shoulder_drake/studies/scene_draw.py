"""Drawing a :class:`~.scene.StudyScene` into Meshcat, and the elevation slider (see :mod:`.scene`)."""

from __future__ import annotations

import numpy as np

from .scene import (
    BONE_RGBA, CONTEXT_RGBA, HUMERUS_ALPHA, INSET_SCALE, SLIDER, TUBE_RADIUS_M, StudyScene, camera_frame,
    context_geometry, ellipsoid_mesh, muscle_key, muscle_rgb, pressure_scale_Pa, tube, _rgb,
)


def _mesh(V: np.ndarray, T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(3, n) float and (3, t) int32 Fortran-ordered arrays, as Meshcat's mesh calls take them."""
    return np.asfortranarray(np.asarray(V, float).T), np.asfortranarray(np.asarray(T).T.astype(np.int32))


class SceneView:
    """A drawn scene: its Meshcat, the legend page, the pose shown and the elevation slider.

    Attributes
    ----------
    meshcat : pydrake.geometry.Meshcat
    scene : StudyScene
    index : int, the pose shown
    pressure_scale_Pa : float, top of the pressure colour bar (the study's peak, rounded up)
    page : the legend page (:class:`~.scene_page.LegendPage`) once :meth:`serve_page` ran
    """

    def __init__(self, scene: StudyScene, meshcat):
        self.scene = scene
        self.meshcat = meshcat
        self.index = -1
        self.pressure_scale_Pa = pressure_scale_Pa(scene)
        self.context = context_geometry(scene.anatomy)
        self.eye, self.target, self.radius = camera_frame(scene, self.context)
        f = (self.target - self.eye) / np.linalg.norm(self.target - self.eye)
        right = np.cross(f, [0.0, 0.0, 1.0])
        right /= np.linalg.norm(right)
        self.right, self.up, self.forward = right, np.cross(right, f), f
        self.key = muscle_key(scene.anatomy)
        self.page = None

    # -- static parts -----------------------------------------------------------------------
    def draw_static(self) -> None:
        from pydrake.geometry import Rgba

        mc, a, ctx = self.meshcat, self.scene.anatomy, self.context
        mc.Delete("/shoulder")
        mc.SetProperty("/Grid", "visible", False)
        mc.SetProperty("/Axes", "visible", False)
        mc.SetTriangleMesh("/shoulder/scapula", *_mesh(a.scapula.vertices, a.scapula.faces), Rgba(*BONE_RGBA))
        mc.SetTriangleMesh("/shoulder/humerus/bone", *_mesh(a.humerus.vertices, a.humerus.faces),
                           Rgba(*BONE_RGBA[:3], HUMERUS_ALPHA))
        mc.SetTriangleMesh("/shoulder/thorax", *_mesh(*ellipsoid_mesh(ctx.thorax_center_m, ctx.thorax_axes,
                                                                      ctx.thorax_semi_axes_m)), Rgba(*CONTEXT_RGBA))
        if len(ctx.clavicle_m) >= 2:
            mc.SetTriangleMesh("/shoulder/clavicle", *_mesh(*tube(ctx.clavicle_m, 6e-3, 14)),
                               Rgba(*BONE_RGBA[:3], 0.85))
        # The inset's socket: a pale disc behind the rim, the rim as a ring (glenoid face seen en face).
        g = a.glenoid
        rim = g.rim_outline_m - 3e-4 * g.normal
        c = rim.mean(axis=0)
        V = np.vstack([c, rim])
        T = np.array([(0, 1 + k, 1 + (k + 1) % len(rim)) for k in range(len(rim))])
        mc.SetTriangleMesh("/shoulder/inset/socket", *_mesh(self._inset(V), T), Rgba(0.55, 0.57, 0.62, 1.0))
        mc.SetTriangleMesh("/shoulder/inset/rim", *_mesh(*tube(self._inset(np.vstack([g.rim_outline_m,
                                                                                     g.rim_outline_m[:1]])),
                                                                 0.5e-3 * INSET_SCALE, 8)),
                           Rgba(0.35, 0.35, 0.38, 1.0))
        mc.SetCameraPose(self.eye, self.target)
        mc.AddSlider(SLIDER, self.scene.elevations_deg[0], self.scene.elevations_deg[-1], self._step(),
                     self.scene.elevations_deg[self.scene.start])

    def _step(self) -> float:
        e = self.scene.elevations_deg
        return float(min(np.diff(e))) if len(e) > 1 else 1.0

    def _inset(self, P: np.ndarray) -> np.ndarray:
        """Glenoid-face points into the inset: en face to the camera, x INSET_SCALE, up-right of the shoulder."""
        g = self.scene.anatomy.glenoid
        # glenoid frame (normal, anterior, superior) -> (towards the camera, right, up) on the screen.
        R = np.column_stack([-self.forward, self.right, self.up]) @ np.vstack([g.normal, g.anterior, g.superior])
        centre = self.target + 0.95 * self.radius * self.right + 0.55 * self.radius * self.up
        return centre + INSET_SCALE * (np.asarray(P, float) - g.center_m) @ R.T

    # -- one pose ---------------------------------------------------------------------------
    def draw_pose(self, index: int) -> None:
        from pydrake.geometry import Rgba, Sphere
        from pydrake.math import RigidTransform, RotationMatrix

        mc, sc, a = self.meshcat, self.scene, self.scene.anatomy
        index = int(np.clip(index, 0, len(sc.states) - 1))
        s = sc.states[index]
        st = sc.study
        paths, sol = st.paths[index], st.solutions[index]
        mc.Delete("/shoulder/pose")
        mc.SetTransform("/shoulder/humerus", RigidTransform(RotationMatrix(s.R_JH), s.p_J))
        fmax = np.array(st.fmax_N)
        act = np.divide(np.asarray(s.row.forces_N), fmax, out=np.zeros(len(fmax)), where=fmax > 0)
        mids = {}
        for k, mp in enumerate(paths.paths):
            r = TUBE_RADIUS_M[0] + TUBE_RADIUS_M[1] * np.sqrt(max(act[k], 0.0))
            mc.SetTriangleMesh(f"/shoulder/pose/muscles/{mp.id}", *_mesh(*tube(mp.points, r)),
                               Rgba(*muscle_rgb(act[k]), 1.0))
            mids[mp.id] = mp.points[len(mp.points) // 2]
        for name, seg, rgb in self.key:
            if seg in mids:
                path = f"/shoulder/pose/markers/{name}"
                mc.SetObject(path, Sphere(2.6e-3), Rgba(*rgb, 1.0))
                mc.SetTransform(path, RigidTransform(mids[seg]))
        lift = 2e-4 * a.glenoid.normal  # off the cartilage, no z-fighting
        for surf in s.surfaces:
            name = surf.name.split("::")[-1]
            C = np.asfortranarray(_rgb("viridis", surf.pressure_Pa / self.pressure_scale_Pa).T)
            mc.SetTriangleColorMesh(f"/shoulder/pose/contact/{name}", *_mesh(surf.vertices_J_m + lift,
                                                                              surf.triangles), C)
            # The same patch in the inset, relative to the socket (the head's translation taken out).
            mc.SetTriangleColorMesh(f"/shoulder/pose/inset/{name}",
                                    *_mesh(self._inset(surf.vertices_J_m + 2 * lift), surf.triangles), C)
        R = np.asarray(sol.joint_reaction_J_N, float)
        if np.linalg.norm(R) > 0:
            # The reaction on the glenoid, drawn from the head centre: 1 mm per 20 N.
            pts = np.array([s.p_J, s.p_J + R / 20.0 * 1e-3])
            mc.SetTriangleMesh("/shoulder/pose/reaction", *_mesh(*tube(pts, 1.2e-3, sides=12)),
                               Rgba(0.1, 0.1, 0.1, 1.0))
        self.index = index
        if self.page is not None:
            self.page.set_state(self.state())
        mc.Flush()

    def state(self) -> dict:
        """The shown pose's numbers, as the legend page shows them (SI and display units)."""
        r = self.scene.states[self.index].row
        return {"method": r.method, "elevation_deg": r.elevation_deg, "index": self.index,
                "joint_reaction_N": r.joint_reaction_N, "joint_reaction_percent_bw": r.joint_reaction_percent_bw,
                "peak_pressure_MPa": r.peak_pressure_MPa, "contact_area_mm2": r.contact_area_mm2,
                "translation_superior_mm": r.translation_superior_mm,
                "translation_anterior_mm": r.translation_anterior_mm, "force_status": r.force_status,
                "equilibrium_status": r.equilibrium_status, "stable": bool(r.stable)}

    # -- the slider -------------------------------------------------------------------------
    def pose_for(self, elevation_deg: float) -> int:
        """Index of the pose nearest ``elevation_deg``."""
        return int(np.argmin(np.abs(np.array(self.scene.elevations_deg) - float(elevation_deg))))

    def poll(self) -> bool:
        """Follow the slider: redraw when it names another pose; True if it did."""
        k = self.pose_for(self.meshcat.GetSliderValue(SLIDER))
        if k != self.index:
            self.draw_pose(k)
            return True
        return False

    def serve_page(self, port: int = 0):
        """Serve the legend page (framing Meshcat) on localhost; returns its URL."""
        from .scene_page import LegendPage

        self.page = LegendPage(self, port=port)
        self.page.set_state(self.state())
        return self.page.url

    def close(self) -> None:
        if self.page is not None:
            self.page.close()


def show(scene: StudyScene, meshcat=None, *, port: int | None = None, index: int | None = None) -> SceneView:
    """Draw ``scene`` into ``meshcat`` (a new :class:`pydrake.geometry.Meshcat` on ``port`` if None).

    Draws the static parts, the slider and the pose ``index`` (default
    ``scene.start``); returns the :class:`SceneView` (``.meshcat``).
    """
    from pydrake.geometry import Meshcat, MeshcatParams

    from .._log import follow_drake

    follow_drake()  # importing pydrake resets its logger's level
    if meshcat is None:
        params = MeshcatParams()
        params.show_stats_plot = False
        if port is not None:
            params.port = int(port)
        meshcat = Meshcat(params)
    view = SceneView(scene, meshcat)
    view.draw_static()
    view.draw_pose(scene.start if index is None else index)
    return view


__all__ = ["SceneView", "show"]
