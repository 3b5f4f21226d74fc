"""The 3-D view: tube geometry, and the Meshcat page rendered in headless Chromium."""

from __future__ import annotations

import os
import subprocess
import sys
import time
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
    """``shoulder-drake view`` serves a Meshcat page on localhost; Chromium renders it with the muscles on it."""
    exe = _chromium_or_skip()
    from shoulder_drake.studies.scene import screenshot

    proc = subprocess.Popen([sys.executable, "-m", "shoulder_drake.cli", "view", "--elevation-deg", "45",
                             "--port", "0", "--duration", "300"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)
    try:
        url, deadline, log = None, time.time() + 240, []
        while url is None and time.time() < deadline:
            line = proc.stdout.readline()
            if not line:
                break
            log.append(line)
            if line.startswith("meshcat: "):
                url = line.split(" ", 1)[1].strip()
        assert url and url.startswith("http://localhost:"), "".join(log)
        html = urllib.request.urlopen(url, timeout=30).read().decode()
        assert "meshcat" in html.lower()
        png = screenshot(url, tmp_path / "view.png", width=800, height=600, chromium=exe)
        import matplotlib.image

        img = matplotlib.image.imread(png)[..., :3]
        assert img.shape[:2] == (600, 800)
        # Active muscles are drawn orange-red; an empty or unrendered scene has none.
        orange = (img[..., 0] > 0.8) & (img[..., 1] < 0.7) & (img[..., 2] < 0.35)
        assert orange.sum() > 500, orange.sum()
        # Bone (light beige) is on the page too.
        bone = (np.abs(img[..., 0] - 0.88) < 0.08) & (np.abs(img[..., 1] - 0.85) < 0.08) & (img[..., 2] < 0.82)
        assert bone.sum() > 500, bone.sum()
    finally:
        proc.terminate()
        proc.wait(timeout=30)
