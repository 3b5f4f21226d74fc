"""The 3-D view: tube geometry, and the Meshcat page rendered in headless Chromium."""

from __future__ import annotations

import os
import subprocess
import sys
import urllib.request

import numpy as np
import pytest

from shoulder_drake.studies.scene import find_chromium, tube


def test_tube_around_a_straight_line():
    r, L, sides = 2e-3, 0.05, 16
    pts = np.c_[np.zeros(11), np.zeros(11), np.linspace(0, L, 11)]
    V, T = tube(pts, r, sides)
    ring = V[:-2]
    assert np.allclose(np.hypot(ring[:, 0], ring[:, 1]), r)
    import trimesh

    m = trimesh.Trimesh(V, T, process=False)
    assert m.is_watertight and m.is_winding_consistent
    # A prism with a regular polygon section: volume = (sides/2) sin(2 pi/sides) r^2 L, outward normals.
    assert m.volume == pytest.approx(0.5 * sides * np.sin(2 * np.pi / sides) * r * r * L, rel=1e-9)


def test_tube_rings_lie_normal_to_a_bent_path():
    s = np.linspace(0, np.pi / 2, 30)
    pts = 0.05 * np.c_[np.cos(s), np.sin(s), np.zeros_like(s)]
    V, T = tube(pts, 1e-3, 8)
    ring = V[:-2].reshape(len(pts), 8, 3)
    # Every ring vertex is one radius from its centre and in the plane normal to the path.
    assert np.allclose(np.linalg.norm(ring - pts[:, None, :], axis=2), 1e-3)
    tangent = np.gradient(pts, axis=0)
    tangent /= np.linalg.norm(tangent, axis=1)[:, None]
    assert np.abs(np.einsum("rsk,rk->rs", ring - pts[:, None, :], tangent)).max() < 1e-3 * 0.05
    with pytest.raises(ValueError, match="points"):
        tube(np.zeros((3, 3)), 1e-3)


def _chromium_or_skip() -> str:
    exe = find_chromium()
    if exe is None:
        if os.environ.get("CI"):
            pytest.fail("CI must provide Chromium (.ci/run installs Debian's chromium)")
        pytest.skip("no Chromium on this machine")
    return exe


def test_view_page_renders_in_headless_chromium(tmp_path):
    """``shoulder-drake view`` serves its page on localhost; Chromium renders it with the muscles on it."""
    exe = _chromium_or_skip()
    from shoulder_drake.studies.scene import screenshot

    proc = subprocess.Popen([sys.executable, "-m", "shoulder_drake.cli", "view", "--elevation-deg", "45",
                             "--elevations-deg", "40", "50", "10", "--method", "sum-stress2", "--port", "0",
                             "--duration", "300"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    import threading

    log: list[str] = []
    seen = threading.Event()

    def drain():  # read all the child's output (a full pipe would block it), note the page URL
        for line in proc.stdout:
            log.append(line)
            if line.startswith("view: "):
                seen.set()

    threading.Thread(target=drain, daemon=True).start()
    try:
        seen.wait(240)
        url = next((ln.split(" ", 1)[1].strip() for ln in log if ln.startswith("view: ")), None)
        assert url and url.startswith("http://127.0.0.1:"), "".join(log)
        html = urllib.request.urlopen(url, timeout=30).read().decode()
        assert "<iframe" in html and "F / Fmax" in html
        assert proc.poll() is None, "".join(log)
        png = screenshot(url, tmp_path / "view.png", width=800, height=600, chromium=exe, timeout_s=400)
        assert proc.poll() is None, "".join(log)  # still serving after a browser connected
        import matplotlib.image

        img = matplotlib.image.imread(png)[..., :3]
        assert img.shape[:2] == (600, 800)
        # Active muscles are drawn orange-red and bone light beige; an empty or unrendered scene has
        # neither.  Counted right of the legend (lower left, 280 px wide), whose force bar is orange too:
        # the whole picture passed while the framed scene was an empty default viewer.
        scene_px = img[:, 300:]
        orange = (scene_px[..., 0] > 0.8) & (scene_px[..., 1] < 0.7) & (scene_px[..., 2] < 0.35)
        assert orange.sum() > 300, orange.sum()
        bone = ((np.abs(scene_px[..., 0] - 0.88) < 0.08) & (np.abs(scene_px[..., 1] - 0.85) < 0.08)
                & (scene_px[..., 2] < 0.82))
        assert bone.sum() > 300, bone.sum()
    finally:
        proc.terminate()
        proc.wait(timeout=30)


def _near(img, rgb, tol=0.05) -> int:
    return int(np.all(np.abs(img - np.asarray(rgb)) < tol, axis=2).sum())


def _viridis_bar_pixels(img) -> int:
    """Pixels of both ends of the pressure colour bar (viridis(0) = #440154, viridis(1) = #fde725), the
    smaller count, inside the legend's box (lower left, 280 px wide) so the scene's own patch does not count."""
    box = img[img.shape[0] // 4:, :280]
    return min(_near(box, (0.267, 0.005, 0.329)), _near(box, (0.993, 0.906, 0.144)))


def test_slider_moves_the_study_and_the_legend_is_on_the_page(anatomy, tmp_path):
    """Issue 16: the legend is on the page, and moving the elevation slider changes the picture."""
    exe = _chromium_or_skip()
    import json

    import matplotlib.image

    from shoulder_drake.studies.scene import SLIDER, pressure_scale_Pa, screenshot, show, solve_scene

    scene = solve_scene(anatomy, np.radians([30.0, 90.0]), "sum-stress2")
    view = show(scene, port=0)
    try:
        url = view.serve_page()
        html = urllib.request.urlopen(url, timeout=30).read().decode()
        for text in ("muscle force F / Fmax", "contact pressure (MPa)", "supraspinatus", "deltoid", SLIDER):
            assert text in html, text
        # The pressure scale adapts to the study: never below its peak, at most a third above it.
        peak = max(float(s.pressure_Pa.max()) for st in scene.states for s in st.surfaces)
        assert peak <= view.pressure_scale_Pa <= 4 / 3 * peak
        assert f"0-{view.pressure_scale_Pa * 1e-6:g}" in html and pressure_scale_Pa(scene) == view.pressure_scale_Pa
        state = json.loads(urllib.request.urlopen(url + "state.json", timeout=30).read())
        assert state["elevation_deg"] == 30.0
        shot = dict(width=900, height=700, chromium=exe, timeout_s=400)  # generous: 2 shared cores
        # The picture of the scene itself, before and after the slider moves, shot on Meshcat's own page
        # (test_view_page_renders_in_headless_chromium shoots the framed page).
        a = matplotlib.image.imread(screenshot(view.meshcat.web_url(), tmp_path / "a.png", **shot))[..., :3]
        assert not view.poll()  # the slider has not moved: nothing redrawn
        view.meshcat.SetSliderValue(SLIDER, 90.0)  # move the slider, as a user would in the Controls panel
        assert view.poll() and view.index == 1
        state = json.loads(urllib.request.urlopen(url + "state.json", timeout=30).read())
        assert state["elevation_deg"] == 90.0
        b = matplotlib.image.imread(screenshot(view.meshcat.web_url(), tmp_path / "b.png", **shot))[..., :3]
        changed = np.abs(a - b).max(axis=2) > 0.1
        assert changed.mean() > 0.01, changed.mean()  # the arm rose: a visibly different picture
        orange = (b[..., 0] > 0.8) & (b[..., 1] < 0.7) & (b[..., 2] < 0.35)
        assert orange.sum() > 100  # and it is the scene, with its active muscles
        legend = matplotlib.image.imread(screenshot(url, tmp_path / "legend.png", **shot))[..., :3]
        assert _viridis_bar_pixels(legend) > 12  # the legend's colour bar is on the page's picture
    finally:
        view.close()
