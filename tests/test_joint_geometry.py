"""Joint geometry for the wrapping stage (issue 12, in progress): head cap, socket, sheaths, scapula warp.

These pieces are opt-in for now (``WrapOptions(articular=..., sheaths=True)``,
``load_anatomy(warp_scapula=True)``); the tests check their geometry, not the
paths they will give.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import shoulder_drake as sd
from shoulder_drake.anatomy.articular import HEAD_CAP_HALF_ANGLE_RAD, ArticularParameters, HeadCap, socket_solid
from shoulder_drake.anatomy.sheaths import Sheath
from shoulder_drake.errors import InputError
from shoulder_drake.wrapping.obstacles import Socket, _boundary


def test_head_cap_is_the_fitted_sphere_on_its_articular_side(anatomy):
    cap = anatomy.head_cap
    assert cap.radius_m == anatomy.head_radius_m and cap.half_angle_rad == HEAD_CAP_HALF_ANGLE_RAD
    # The articular surface faces medially, superiorly and (retroverted) posteriorly in H at rest.
    assert cap.axis[0] < -0.3 and cap.axis[2] > 0.5 and cap.axis[1] < 0
    R = cap.radius_m
    pts = np.array([0.5 * R * cap.axis, (R + 1e-3) * cap.axis])
    assert np.allclose(cap.signed_distance(pts), [-0.5 * R, 1e-3])
    # The taper: the full radius up to the half-angle, smoothly less beyond, the full depth at its end.
    th = cap.half_angle_rad + np.array([0.0, 0.5, 1.0]) * cap.taper_rad
    assert np.allclose(cap.radius_at(th), [R, R - 0.5 * cap.taper_depth_m, R - cap.taper_depth_m])
    # Beyond the taper the cap lies inside the bone: no point of its surface there is outside the humerus.
    rng = np.random.default_rng(0)
    u = rng.normal(size=(4000, 3))
    u /= np.linalg.norm(u, axis=1)[:, None]
    theta = np.arccos(np.clip(u @ cap.axis, -1, 1))
    far = theta > cap.half_angle_rad + 0.75 * cap.taper_rad
    surface = u[far] * cap.radius_at(theta[far])[:, None]
    assert np.mean(anatomy.humerus.winding_number(surface) < 0.5) < 0.01


@settings(max_examples=30, deadline=None)
@given(st.tuples(*[st.floats(-0.05, 0.05)] * 3))
def test_head_cap_distance_is_nearly_1_lipschitz(p):
    cap = HeadCap(radius_m=0.023, axis=np.array([-0.6, -0.2, 0.77]) / np.linalg.norm([-0.6, -0.2, 0.77]))
    x = np.array(p)
    if np.linalg.norm(x) < 0.8 * cap.radius_m:  # deeper inside the head the value only says "inside"
        x = x + 0.8 * cap.radius_m * (x / np.linalg.norm(x) if np.linalg.norm(x) > 0 else cap.axis)
    d = np.random.default_rng(0).normal(size=(5, 3)) * 1e-4
    # Lipschitz at most 1.2 near the surface on the taper (documented); exactly 1 on the sphere.
    assert np.all(np.abs(cap.signed_distance(x + d) - cap.signed_distance(x[None])) <= 1.2 * np.linalg.norm(d, axis=1)
                  + 1e-12)


@pytest.mark.parametrize("params", [ArticularParameters(), ArticularParameters(labrum=False)])
def test_socket_fills_the_joint_gap_up_to_the_bone(anatomy, params):
    g = anatomy.glenoid
    back = g.mesh_offset_m + 3e-3
    V, T = socket_solid(g, anatomy.head_radius_m, params, back_radius_m=back)
    sock = Socket(vertices=V, faces=_boundary(T))
    n = g.normal
    R = anatomy.head_radius_m
    # Closed: every edge of the boundary is shared by an even number of faces.
    F = sock.faces
    e = np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1)
    _, counts = np.unique(e, axis=0, return_counts=True)
    assert np.all(counts % 2 == 0)
    depths = np.array([R + 1e-3, R + 0.5 * (g.mesh_offset_m - R), g.mesh_offset_m])  # gap between head and bone
    phi = sock.signed_distance(-depths[:, None] * n)
    assert np.all(phi < 0)  # nothing can pass between head and socket
    # Nearest to the head centre: the socket face (R) or, with the labrum, its lip rising towards the head.
    nearest = R - (params.labrum_height_m if params.labrum else 0.0)
    assert sock.signed_distance(np.zeros((1, 3)))[0] == pytest.approx(nearest, abs=0.3e-3)


def test_field_sampling_unites_bone_and_solids(anatomy):
    from shoulder_drake.wrapping.distance import _sample

    pts = np.random.default_rng(1).uniform(-0.03, 0.03, size=(200, 3))
    bone = _sample(anatomy.humerus, (), pts)
    cap = anatomy.head_cap
    both = _sample(anatomy.humerus, (), pts, solids=(cap,))
    assert np.allclose(both, np.minimum(bone, cap.signed_distance(pts)))


def test_sheath_holds_inside_and_opens_as_a_funnel():
    sh = Sheath(name="t", body="humerus", segments=("X",), p_top=np.zeros(3), p_bottom=np.array([0, 0, -0.04]),
                radius_m=2.5e-3)
    pts = np.array([[0, 0, -0.02], [0.002, 0, -0.02], [0.004, 0, -0.02], [0.004, 0, 0.005]])
    phi, g = sh.evaluate(pts)
    assert phi[0] == pytest.approx(2.5e-3) and phi[1] == pytest.approx(0.5e-3) and phi[2] < 0
    assert phi[3] > 0  # 5 mm beyond the end the cone has opened to 5 mm
    # Gradients against central differences.
    h = 1e-7
    for k in range(3):
        e = np.zeros(3)
        e[k] = h
        fd = (sh.evaluate(pts + e)[0] - sh.evaluate(pts - e)[0]) / (2 * h)
        assert np.allclose(fd, g[:, k], atol=1e-5)


def test_bicipital_groove_is_found_on_the_anterior_proximal_humerus(anatomy):
    (groove,) = anatomy.sheaths
    assert groove.segments == ("BICL",) and groove.body == "humerus"
    assert groove.p_top[2] > groove.p_bottom[2] and 0.03 < groove.length_m < 0.05
    for p in (groove.p_top, groove.p_bottom):
        assert p[1] > 0.005  # anterior
        # The tendon's centre line lies just outside the bone, in the groove.
        d = anatomy.humerus.closest(p[None])[1][0]
        assert 0.5e-3 < d < 4e-3


def test_scapula_warp_carries_the_table_origins_and_keeps_the_socket():
    a = sd.load_anatomy(warp_scapula=True)
    b = sd.load_anatomy()
    assert a.identifier != b.identifier
    for m in a.muscles:
        if m.origin_body == "scapula":
            assert m.origin_snap_m < 2e-3, (m.id, m.origin_snap_m)
    for mid in ("DEL2", "DEL3", "DEL4", "BICL"):
        assert b.muscle(mid).origin_snap_m > 8e-3 > 3e-3 > a.muscle(mid).origin_snap_m
    reg = a.registration
    assert 0.5 < reg.scapula_warp_min_jacobian <= 1.5 and reg.scapula_warp_max_m < 0.02
    # The contact model's socket is unchanged; the bony glenoid now lies at the cartilage-bone interface.
    g, g0 = a.glenoid, b.glenoid
    assert np.allclose(g.normal, g0.normal) and np.allclose(g.rim_outline_m, g0.rim_outline_m)
    assert g.mesh_offset_m == pytest.approx(a.head_radius_m + g.clearance_m, abs=1e-3)


def test_articular_parameters_are_checked():
    for kw in (dict(version_rad=float("nan")), dict(version_rad=1e6), dict(inclination_rad=2.0),
               dict(cartilage_thickness_m=0.0), dict(labrum_gap_deg=(10.0,))):
        with pytest.raises(InputError):
            ArticularParameters(**kw)
