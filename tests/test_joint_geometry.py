"""Joint geometry for the wrapping stage (issue 12, in progress): head cap, socket, sheaths, scapula warp.

These pieces are opt-in for now (``WrapOptions(articular=..., sheaths=True)``,
``load_anatomy(warp_scapula=True)``); the tests check their geometry and, with
all three on, the biceps long head's route (the thesis: it abducts at 0-60 deg).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import shoulder_drake as sd
from shoulder_drake.anatomy.frames import rot_x
from shoulder_drake.anatomy.articular import HEAD_CAP_HALF_ANGLE_RAD, ArticularParameters, HeadCap, socket_solid
from shoulder_drake.anatomy.sheaths import Sheath
from shoulder_drake.errors import InputError, ModelError
from shoulder_drake.wrapping.obstacles import Socket, SocketRecipe, _boundary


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


def test_socket_recipe_keys_without_building_and_builds_the_socket(anatomy):
    g, R = anatomy.glenoid, anatomy.head_radius_m
    recipe = SocketRecipe(glenoid=g, head_radius_m=R, params=ArticularParameters())
    key = recipe.key()
    assert "solid" not in recipe.__dict__  # keying a cached field needs no mesh (nor matplotlib)
    # Every input moves the key: parameters, head radius, glenoid.
    others = [SocketRecipe(glenoid=g, head_radius_m=R, params=ArticularParameters(labrum=False)),
              SocketRecipe(glenoid=g, head_radius_m=R + 1e-4, params=ArticularParameters()),
              SocketRecipe(glenoid=g.rotated(rot_x(0.01)), head_radius_m=R, params=ArticularParameters())]
    assert len({key} | {o.key() for o in others}) == 4
    assert SocketRecipe(glenoid=g, head_radius_m=R, params=None).key() == key  # None is the default parameters
    built = Socket.build(g, R, ArticularParameters())
    x = np.random.default_rng(1).normal(size=(50, 3)) * 0.02
    assert np.array_equal(recipe.signed_distance(x), built.signed_distance(x))
    assert np.array_equal(recipe.solid.vertices, built.vertices)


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


def test_socket_union_skips_only_points_where_the_bone_is_nearer(anatomy):
    """The field build evaluates the socket only inside its bounding ball's reach (``_union``): the same
    numbers as evaluating it everywhere, for points around the glenoid, deep in the bone and far off."""
    from shoulder_drake.wrapping.distance import _sample, _union

    socket = SocketRecipe(glenoid=anatomy.glenoid, head_radius_m=float(anatomy.head_radius_m))
    c, r = socket.bounding_ball()
    assert np.linalg.norm(socket.solid.vertices - c, axis=1).max() <= r
    rng = np.random.default_rng(3)
    pts = np.concatenate([c + rng.normal(0.0, r, size=(600, 3)),
                          anatomy.scapula.refined_vertices[rng.integers(0, len(anatomy.scapula.refined_vertices), 600)]
                          + rng.normal(0.0, 4e-3, size=(600, 3))])
    phi = _sample(anatomy.scapula, anatomy.scapula.exclusions, pts)
    full = np.minimum(phi, socket.signed_distance(pts))
    skipped = np.linalg.norm(pts - c, axis=1) - r >= np.maximum(phi, 0.0)
    assert 0.2 < skipped.mean() < 0.95  # both branches are exercised
    assert np.array_equal(_union(phi, socket, pts), full)


def test_sheath_holds_inside_opens_as_a_funnel_and_lets_go():
    sh = Sheath(name="t", body="humerus", segments=("X",), centre_line=np.array([[0, 0, 0], [0, 0, -0.04]]),
                radius_m=2.5e-3, funnel_slope=0.5, funnel_length_m=6e-3)
    pts = np.array([[0, 0, -0.02], [0.002, 0, -0.02], [0.004, 0, -0.02], [0.003, 0, 0.002], [0.008, 0, 0.0059],
                    [0.0, 0, 0.0061]])
    phi, g = sh.evaluate(pts)
    assert phi[0] == pytest.approx(2.5e-3) and phi[1] == pytest.approx(0.5e-3) and phi[2] < 0
    # 2 mm beyond the end: r = 2.5 + 0.5 * 2^2 / (6 - 2) = 3 mm.
    assert phi[3] == pytest.approx(0.0, abs=1e-12)
    assert phi[4] > 0  # near the funnel's end its radius has grown without bound
    assert phi[5] == 1.0 and np.all(g[5] == 0)  # beyond it the sheath holds nothing
    assert list(sh.holds(pts)) == [True, True, True, False, False, False]
    # Gradients against central differences (away from the funnel's end).
    h = 1e-7
    for k in range(3):
        e = np.zeros(3)
        e[k] = h
        fd = (sh.evaluate(pts[:4] + e)[0] - sh.evaluate(pts[:4] - e)[0]) / (2 * h)
        assert np.allclose(fd, g[:4, k], atol=1e-5)


def test_sheath_mouth_is_smooth_and_the_funnel_reaches_only_near_it():
    """The funnel leaves the tube with zero slope (no rim edge for a string to catch on), and beyond an end
    it holds nothing farther than FUNNEL_REACH funnel lengths from the mouth (its wall is nearly the end's
    plane far out: a string curving back towards that plane was held 50 mm from the tunnel)."""
    from shoulder_drake.anatomy.sheaths import FUNNEL_REACH

    L = 6e-3
    sh = Sheath(name="t", body="humerus", segments=("X",), centre_line=np.array([[0, 0, 0], [0, 0, -0.04]]),
                radius_m=2.5e-3, funnel_slope=0.5, funnel_length_m=L)
    o = np.array([1e-7, 1e-4, 1e-3])
    phi, g = sh.evaluate(np.column_stack([np.full(3, 2.5e-3), np.zeros(3), o]))
    r = 2.5e-3 + 0.5 * o ** 2 / (L - o)
    assert np.allclose(phi, r - np.hypot(2.5e-3, 0.0), atol=1e-15)
    assert abs(g[0, 2]) < 1e-4 and g[2, 2] > 0.1  # the wall's axial slope grows from zero
    far = FUNNEL_REACH * L
    inside_reach = np.array([[0.9 * far, 0, 0.9 * L], [0.0, 0.9 * far, 0.5e-3]])
    beyond_reach = np.array([[1.01 * far, 0, 0.5 * L], [0.05, 0.0, 0.9 * L]])
    assert np.all(sh.evaluate(inside_reach)[0] < 1.0)  # still held (inside or outside the horn)
    assert np.all(sh.evaluate(beyond_reach)[0] == 1.0)
    # Alongside the tube (not beyond an end) it holds at any distance: the tendon must pass through it.
    assert sh.evaluate(np.array([[0.05, 0.0, -0.02]]))[0][0] < -0.04


def test_a_bent_sheath_is_the_union_of_its_pieces():
    # An L-shaped centre line: inside either arm, and round the bend, the tunnel holds; outside both it does not.
    sh = Sheath(name="L", body="humerus", segments=("X",),
                centre_line=np.array([[0.02, 0, 0], [0, 0, 0], [0, 0, -0.02]]), radius_m=2e-3)
    pts = np.array([[0.01, 0.001, 0], [0, 0.001, -0.01], [0.001, 0.001, -0.001], [0.01, 0, -0.01]])
    phi, _ = sh.evaluate(pts)
    assert phi[0] == pytest.approx(1e-3) and phi[1] == pytest.approx(1e-3) and phi[2] > 0 and phi[3] < 0
    with pytest.raises(ModelError):
        Sheath(name="bad", body="humerus", segments=("X",), centre_line=np.zeros((1, 3)), radius_m=2e-3)


def test_bicipital_groove_is_found_on_the_anterior_proximal_humerus(anatomy):
    from shoulder_drake.anatomy.sheaths import GROOVE_TENDON_RADIUS_M, PULLEY_ARC_RAD

    (groove,) = anatomy.sheaths
    assert groove.segments == ("BICL",) and groove.body == "humerus"
    C = groove.centre_line
    top, bottom = C[-2], C[-1]  # the groove proper: its last piece
    assert top[2] > bottom[2] and 0.03 < np.linalg.norm(bottom - top) < 0.05
    for p in (top, bottom):
        assert p[1] > 0.005  # anterior
        # The tendon's centre line lies just outside the bone, in the groove.
        d = anatomy.humerus.closest(p[None])[1][0]
        assert 0.5e-3 < d < 4e-3
    # Above the groove, the pulley follows the head at its radius plus the tendon's, over PULLEY_ARC_RAD.
    arc = C[:-1]
    r = np.linalg.norm(arc, axis=1)
    assert r[0] == pytest.approx(anatomy.head_radius_m + GROOVE_TENDON_RADIUS_M, abs=1e-9)
    assert np.all(np.diff(r) * np.sign(r[-1] - r[0]) >= -1e-12)  # monotone blend
    cosang = arc[0] @ arc[-1] / (r[0] * r[-1])
    assert math.acos(cosang) == pytest.approx(PULLEY_ARC_RAD, abs=1e-9)
    assert arc[0][2] > top[2]  # it rises over the head


def test_scapula_warp_carries_the_table_origins_and_keeps_the_socket():
    a = sd.load_anatomy()  # the default: warped (the packaged scapula with the packaged table)
    b = sd.load_anatomy(warp_scapula=False)
    assert a.identifier != b.identifier and a is sd.load_anatomy(warp_scapula=True)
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


def test_biceps_long_head_runs_over_the_head_and_abducts_in_the_one_joint_model():
    """With the warped scapula, the articular obstacles and the groove's sheath with its pulley, BICL
    converges and abducts in the scapular plane at 0, 15 and 30 deg (issue 12).  Before the sheath's
    funnel ended and its steps were judged in cycles, it did not converge at rest (a two-state cycle at
    the groove's mouth) and the endless cone held it across the whole head; without the pulley it ran
    medially round the head and adducted (-7 mm at 0 deg)."""
    a = sd.load_anatomy(warp_scapula=True)
    opts = sd.WrapOptions(articular=ArticularParameters(), sheaths=True)
    res = sd.wrap_many(a, [sd.Pose.from_degrees(0, e, 0) for e in (0, 15, 30)], "BICL", opts, progress=False)
    for r in res:
        (p,) = r.paths
        assert p.converged, r.pose.degrees
        assert p.moment_arms_m[0] > 5e-3, (r.pose.degrees, p.moment_arms_m)
        # The tendon stays outside both bones and inside its groove between the tubercles.
        assert p.min_clearance_m > -1e-4
        (groove,) = a.sheaths
        held = groove.holds(np.asarray(p.points) @ r.pose.R_JH)
        assert held.sum() >= 10


def test_insertions_buried_in_the_head_cap_get_a_clearance_ball(anatomy):
    """The cap's taper stands up to 2.2 mm proud of the tuberosities at the cuff's insertions: those
    segments get a ball cut from the humerus body around the insertion (a string cannot start inside an
    obstacle); without the articular obstacles no insertion is buried."""
    from shoulder_drake.wrapping.wrapper import INSERTION_CLEARANCE_M, Wrapper

    w = Wrapper(anatomy, sd.WrapOptions(articular=ArticularParameters()))
    buried = [mid for mid, c in zip(w.ids, w.insertion_holes) if not np.isnan(c[0])]
    depth = anatomy.head_cap.signed_distance(w.A_H)
    assert buried == [mid for mid, d in zip(w.ids, depth) if d < 0] and buried
    assert -depth.min() < INSERTION_CLEARANCE_M
    assert np.isnan(Wrapper(anatomy, sd.WrapOptions(articular=None)).insertion_holes).all()
    paths = sd.wrap(anatomy, sd.Pose.from_degrees(0, 30, 0), buried, sd.WrapOptions(articular=ArticularParameters()))
    for p in paths:
        assert p.converged, p.id
        # Outside the clearance ball the string stays outside the cap.
        P = np.asarray(p.points) @ paths.pose.R_JH
        far = np.linalg.norm(P - w.A_H[w.ids.index(p.id)], axis=1) > INSERTION_CLEARANCE_M
        assert anatomy.head_cap.signed_distance(P[far]).min() > -1e-4, p.id


def test_rest_routes_are_keyed_by_the_sheaths(anatomy):
    """A changed sheath (here its radius) must not reuse the rest routes cached for the old one."""
    import dataclasses

    from shoulder_drake.wrapping.wrapper import Wrapper

    (groove,) = anatomy.sheaths
    wider = dataclasses.replace(anatomy, sheaths=(dataclasses.replace(groove, radius_m=3e-3),))
    opts = sd.WrapOptions(sheaths=True)
    assert Wrapper(anatomy, opts).rest_key() != Wrapper(wider, opts).rest_key()
    assert Wrapper(anatomy, opts).rest_key() == Wrapper(anatomy, opts).rest_key()
