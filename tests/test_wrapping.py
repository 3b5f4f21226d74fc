"""Wrapping: analytic strings, the moment-arm identity, penetration, smoothness, routes."""

from __future__ import annotations

import copy
import functools
import json
import logging
import multiprocessing as mp
import pickle
import shutil
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pytest
import trimesh
from scipy.linalg.lapack import dpbsv
from hypothesis import given, settings
from hypothesis import strategies as st

import shoulder_drake as sd
from shoulder_drake import _cache, _pool
from shoulder_drake.anatomy.bones import BoneMesh
from shoulder_drake.wrapping import Wrapper, build_field, get_wrapper, string_path
from shoulder_drake.wrapping import _string_reference
from shoulder_drake.wrapping import solver as solver_mod
from shoulder_drake.wrapping.distance import field_key
from shoulder_drake.wrapping.solver import Chain, solve_strings

RADIUS = 0.024  # humeral-head size


@pytest.fixture(scope="module")
def sphere_field():
    s = trimesh.creation.icosphere(4, radius=RADIUS)
    return build_field(BoneMesh.build("sphere", s.vertices, s.faces, "analytic", "sphere", subdivisions=1),
                       use_cache=False)


@pytest.fixture(scope="module")
def cylinder_field():
    c = trimesh.creation.cylinder(radius=0.012, height=0.12, sections=256).subdivide_to_size(0.003)
    return build_field(BoneMesh.build("cylinder", c.vertices, c.faces, "analytic", "cyl", subdivisions=0),
                       use_cache=False)


def _sphere_length(A, B, R=RADIUS):
    a, b = np.linalg.norm(A), np.linalg.norm(B)
    arc = np.arccos(A @ B / a / b) - np.arccos(R / a) - np.arccos(R / b)
    return np.linalg.norm(B - A) if arc <= 0 else np.sqrt(a * a - R * R) + np.sqrt(b * b - R * R) + R * arc


def _cylinder_length(A, B, r=0.012):
    a, b = np.hypot(*A[:2]), np.hypot(*B[:2])
    arc = np.arccos(A[:2] @ B[:2] / a / b) - np.arccos(r / a) - np.arccos(r / b)
    lxy = np.linalg.norm(B[:2] - A[:2]) if arc <= 0 else np.sqrt(a * a - r * r) + np.sqrt(b * b - r * r) + r * arc
    return np.hypot(lxy, B[2] - A[2])  # the cylinder is developable: the path unrolls to a line


@pytest.mark.parametrize("seed", range(4))
def test_string_over_sphere(sphere_field, seed):
    rng = np.random.default_rng(seed)
    A = rng.normal(size=3)
    A *= (RADIUS + 0.005 + 0.03 * rng.uniform()) / np.linalg.norm(A)
    B = -A + 0.01 * rng.normal(size=3)
    B *= (RADIUS + 0.01 + 0.05 * rng.uniform()) / np.linalg.norm(B)
    via = np.cross(A, B)
    pts, L, ok = string_path([sphere_field], A, B, n_nodes=48, via=0.05 * via / np.linalg.norm(via))
    assert ok
    assert abs(L - _sphere_length(A, B)) < 1e-4
    assert np.linalg.norm(pts, axis=1).min() > RADIUS - 1e-4  # no node inside the ball


@pytest.mark.parametrize("seed", range(4))
def test_string_over_cylinder(cylinder_field, seed):
    rng = np.random.default_rng(10 + seed)
    th = rng.uniform(0, 2 * np.pi)
    th2 = th + np.pi + rng.uniform(-0.6, 0.6)
    A = np.r_[(0.016 + 0.02 * rng.uniform()) * np.array([np.cos(th), np.sin(th)]), rng.uniform(-0.03, 0.03)]
    B = np.r_[(0.016 + 0.02 * rng.uniform()) * np.array([np.cos(th2), np.sin(th2)]), rng.uniform(-0.03, 0.03)]
    mid = A[:2] / np.linalg.norm(A[:2]) + B[:2] / np.linalg.norm(B[:2])
    via = np.r_[0.04 * mid / np.linalg.norm(mid), 0.0]  # the side of the shorter arc
    pts, L, ok = string_path([cylinder_field], A, B, n_nodes=64, via=via)
    assert ok
    assert abs(L - _cylinder_length(A, B)) < 1e-4


def test_missed_obstacle_is_straight(sphere_field):
    A, B = np.array([0.05, 0.03, 0.0]), np.array([0.05, -0.03, 0.01])
    pts, L, ok = string_path([sphere_field], A, B, n_nodes=20)
    assert ok
    assert L == pytest.approx(np.linalg.norm(B - A), rel=0, abs=1e-15)
    assert np.abs(np.cross(pts - A, B - A)).max() < 1e-15


def test_field_interpolates_and_differentiates(sphere_field):
    f = sphere_field
    rng = np.random.default_rng(3)
    idx = rng.integers(2, np.array(f.shape) - 3, size=(100, 3))
    phi, _ = f.evaluate(f.origin + idx * f.spacing)
    assert np.allclose(phi, f.values[tuple(idx.T)], atol=1e-12)
    q = rng.normal(size=(200, 3))
    q *= (RADIUS + rng.uniform(-0.003, 0.003, size=(200, 1))) / np.linalg.norm(q, axis=1)[:, None]
    phi, g = f.evaluate(q)
    assert np.abs(phi - (np.linalg.norm(q, axis=1) - RADIUS)).max() < 1e-4
    h = 1e-6
    num = np.stack([(f.evaluate(q + h * e)[0] - f.evaluate(q - h * e)[0]) / (2 * h) for e in np.eye(3)], 1)
    assert np.abs(num - g).max() < 1e-5


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2 ** 32 - 1), st.floats(0.0, 0.03))
def test_compiled_field_matches_the_numpy_reference(sphere_field, seed, beyond):
    # Points across the grid and up to 3 cm beyond it (lower bound, zero gradient), in small and large batches.
    f = sphere_field
    rng = np.random.default_rng(seed)
    for m in (1, 7, 500):
        P = rng.uniform(f.origin - beyond, f.upper + beyond, size=(m, 3))
        (phi, g), (phi_ref, g_ref) = f.evaluate(P), f.evaluate_numpy(P)
        assert phi.shape == (m,) and g.shape == (m, 3)
        assert np.allclose(phi, phi_ref, rtol=0, atol=1e-15) and np.allclose(g, g_ref, rtol=0, atol=1e-12)
    assert f.evaluate(np.zeros((0, 3)))[0].shape == (0,)
    bad = np.array([[np.nan, 0.0, 0.0], [0.0, np.inf, 0.0], [0.0, 0.0, -np.inf], [0.0, 0.0, 0.0]])
    with np.errstate(invalid="ignore"):  # the reference casts NaN to an index before masking it out
        (phi, g), (phi_ref, g_ref) = f.evaluate(bad), f.evaluate_numpy(bad)
    assert np.isnan(phi[0]) and np.isnan(phi_ref[0]) and phi[1] == phi[2] == phi_ref[1] == phi_ref[2] == np.inf
    assert np.array_equal(g[:3], g_ref[:3]) and not g[:3].any()
    assert phi[3] == pytest.approx(phi_ref[3], abs=1e-15) and np.allclose(g[3], g_ref[3], rtol=0, atol=1e-12)


# -- the muscle model ---------------------------------------------------------

@pytest.fixture(scope="module")
def rest(anatomy):
    return sd.wrap(anatomy, sd.Pose())


def test_rest_paths_are_complete(anatomy, rest):
    assert rest.ids == anatomy.muscle_ids and rest.converged
    for p, m in zip(rest, anatomy.muscles):
        assert np.allclose(p.points[0], m.p_H_insertion) and np.allclose(p.points[-1], m.p_J_origin)
        assert np.isclose(np.linalg.norm(p.line_of_action), 1.0)
        assert np.allclose(p.moment_arm_vector_m, np.cross(p.exit_point_m, p.line_of_action))
        assert p.length_m >= np.linalg.norm(p.points[-1] - p.points[0]) - 1e-12
        assert 0.04 < p.length_m < 0.35


def _depth(anatomy, paths, exempt, articular=None):
    """Deepest path node inside either bone (exact meshes) and inside the articular surfaces the paths wrap over
    (the head cap outside the clearance balls of the insertions it buries, the socket: exact), outside the
    origin exemption balls: (bones, articular surfaces), m."""
    from shoulder_drake.wrapping.obstacles import articular_solids
    from shoulder_drake.wrapping.wrapper import INSERTION_CLEARANCE_M

    caps, sockets = articular_solids(anatomy, articular)
    bone = joint = 0.0
    for mps in paths:
        R = mps.pose.R_JH
        for p, m in zip(mps, anatomy.muscles):
            q = p.points[1:-1]
            q_H = q @ R
            bone = max(bone, -anatomy.humerus.signed_distance(q_H).min())
            for cap in caps:
                clear = np.linalg.norm(q_H - m.p_H_insertion, axis=1) > INSERTION_CLEARANCE_M + 1e-4
                if clear.any():
                    joint = max(joint, -cap.signed_distance(q_H[clear]).min())
            far = np.linalg.norm(q - m.p_J_origin, axis=1) > exempt
            if far.any():
                bone = max(bone, -anatomy.scapula.signed_distance(q[far]).min())
                for sock in sockets:
                    joint = max(joint, -sock.signed_distance(q[far]).min())
    return bone, joint


def test_no_path_point_inside_a_bone(anatomy):
    poses = [sd.Pose.from_degrees(0, e, 0) for e in (0, 30, 60, 90, 120)] + \
        [sd.Pose.from_degrees(0, 0, g) for g in (-60, 60)] + [sd.Pose.from_degrees(60, 60, 20)]
    res = [sd.wrap(anatomy, p) for p in poses]
    exempt = sd.WrapOptions().origin_clearance_m + 1e-4
    bone, joint = _depth(anatomy, res, exempt, sd.WrapOptions().articular)
    assert bone < 1e-4
    # Known (issue 12): the 1 mm spline rounds the labrum's sharp edges, so a string wrapping the rim can end
    # up to 0.28 mm inside the exact socket (SSP2 at 93-115 deg elevation, BICL at 56-60 deg internal rotation).
    assert joint < 3e-4


def test_wrap_many_matches_wrap_and_is_process_independent(anatomy):
    poses = [sd.Pose.from_degrees(0, e, 0) for e in np.linspace(0, 60, 31)]
    one = sd.wrap_many(anatomy, poses, processes=1, progress=False)
    two = sd.wrap_many(anatomy, poses, processes=2, progress=False)
    for a, b in zip(one, two):
        assert np.array_equal(a.lengths_m, b.lengths_m)
        assert np.array_equal(a.moment_arms_m, b.moment_arms_m)
    direct = sd.wrap(anatomy, poses[10])
    assert np.allclose(direct.lengths_m, one[10].lengths_m, atol=5e-5)
    again = sd.wrap_many(anatomy, poses, processes=1, progress=False)
    assert all(np.array_equal(a.lengths_m, b.lengths_m) for a, b in zip(one, again))


@pytest.mark.parametrize("axis,poses", [
    ("elevation", [sd.Pose.from_degrees(0, e, 0) for e in range(0, 121, 20)]),
    ("axial_rotation", [sd.Pose.from_degrees(0, 0, g) for g in range(-60, 61, 20)]),
])
def test_moment_arm_equals_minus_dL_dtheta(anatomy, axis, poses):
    check = sd.moment_arm_identity(anatomy, poses, axis=axis, step_rad=np.radians(0.2))
    err, mid, pose = check.worst()
    assert err < 1e-3, f"worst {err * 1e3:.2f} mm for {mid} at {pose.degrees}"
    assert check.transition.sum() <= 0.02 * check.transition.size, check.transitions()


@pytest.mark.slow
@pytest.mark.parametrize("axis,poses", [
    ("elevation", [sd.Pose.from_degrees(0, e, 0) for e in range(0, 121, 5)]),
    ("axial_rotation", [sd.Pose.from_degrees(0, 0, g) for g in range(-60, 61, 5)]),
    ("plane_of_elevation", [sd.Pose.from_degrees(0, e, 0) for e in range(10, 121, 10)]),
])
def test_moment_arm_identity_fine_grid(anatomy, axis, poses):
    check = sd.moment_arm_identity(anatomy, poses, axis=axis, step_rad=np.radians(0.2))
    e = np.where(check.transition, 0.0, np.abs(check.error_m))
    # Known (issue 12): where a tuberosity meets the socket's rim at the edge of the range the string is
    # pinched between the two bones at its first nodes -- SSC2 at 55 deg internal rotation (1.21 mm, next to
    # its route change at 56-60 deg) and SSP2 at 120 deg elevation about the plane axis (1.12 mm).
    known = {("axial_rotation", "SSC2", 55.0): 1.5e-3, ("plane_of_elevation", "SSP2", 120.0): 1.5e-3}
    for p, k in zip(*np.nonzero(e >= 1e-3)):
        where = (axis, check.ids[k], round(float(max(check.poses[p].degrees, key=abs)), 6))
        assert e[p, k] < known.get(where, 1e-3), f"{e[p, k] * 1e3:.2f} mm for {where}"
    assert check.transition.sum() <= 0.02 * check.transition.size, check.transitions()


def _smoothness(anatomy, poses):
    from scipy.spatial.transform import Rotation

    res = sd.wrap_many(anatomy, poses, progress=False)
    bad = []
    for a, b in zip(res[:-1], res[1:]):
        rv = Rotation.from_matrix(b.pose.R_JH @ a.pose.R_JH.T).as_rotvec()
        for p, q in zip(a, b):
            dL = abs(q.length_m - p.length_m)
            dM = np.abs(q.moment_arms_m - p.moment_arms_m).max()
            if q.route_event:
                continue  # documented transition
            assert dL <= 1e-3, (q.id, b.pose.degrees, dL)
            # Virtual work: the length change is what the moment arms predict.
            assert abs(q.length_m - p.length_m + 0.5 * (p.moment_arm_vector_m + q.moment_arm_vector_m) @ rv) < 5e-5
            if dM > 2e-3:
                bad.append((q.id, b.pose.degrees, dM))
    return res, bad


def test_smoothness_one_degree_steps(anatomy):
    poses = [sd.Pose.from_degrees(0, e, 0) for e in range(0, 41)]
    _, bad = _smoothness(anatomy, poses)
    # Steep but continuous changes (verified by virtual work above) are allowed, rarely.
    assert len(bad) <= 0.02 * 27 * 40, bad


@pytest.mark.slow
def test_smoothness_full_ranges(anatomy):
    for poses in ([sd.Pose.from_degrees(0, e, 0) for e in range(0, 121)],
                  [sd.Pose.from_degrees(0, 0, g) for g in range(-60, 61)]):
        _, bad = _smoothness(anatomy, poses)
        assert len(bad) <= 0.02 * 27 * len(poses), bad


@settings(max_examples=40, deadline=None)
# Moment-arm rates up to 0.05 m/rad (0.9 mm/deg): the smooth second difference rate h^2 is then <= 0.6 um,
# so hops from 12 um stand out of the 10 um test (its resolution is hop_tol_m + |rate| h^2).
@given(st.floats(-0.03, 0.03), st.floats(-0.05, 0.05), st.sampled_from([-1, 1]), st.floats(1.2e-5, 4e-5))
def test_route_transition_finds_small_hops_and_spares_smooth_lengths(ma0, rate, side, hop):
    """A smooth length L(theta) = L0 - ma0 theta - rate theta^2 / 2 (moment arm ma0 + rate theta) is no
    transition; a hop of 12-40 um on one side is one, though the length test (50 um) alone misses it --
    and it would pass for 1.7-5.7 mm of moment-arm error at h = 0.2 deg."""
    from shoulder_drake.wrapping.validation import route_transition

    h = np.radians(0.2)
    L0 = np.array([0.1])

    def L(t):
        return L0 - ma0 * t - 0.5 * rate * t * t

    ma = (np.array([ma0 + rate * h]), np.array([ma0 - rate * h]))
    smooth = (L(h), L(-h))
    assert not route_transition(ma, smooth, L0, h, 2e-3, 5e-5, 1e-5)[0]
    hopped = (smooth[0] + hop, smooth[1]) if side > 0 else (smooth[0], smooth[1] - hop)
    assert route_transition(ma, hopped, L0, h, 2e-3, 5e-5, 1e-5)[0]
    assert not route_transition(ma, hopped, L0, h, 2e-3, 5e-5, 1.0)[0]  # what the check missed before


def test_infraspinatus_keeps_its_route_in_internal_rotation(anatomy):
    """Swept from 35 deg in 5 deg steps of internal rotation, ISP1 used to 'slide off the head onto the
    neck' near 50 deg (an 8-14 mm apparent error, flagged as a route transition): it was a solver cycle
    that ran to the iteration limit, not a route.  With the cycle broken (session 12) the identity holds
    at every pose and nothing is flagged.  (The flag itself: the route_transition property test above.)"""
    poses = [sd.Pose.from_degrees(0, 0, g) for g in range(35, 56, 5)]
    check = sd.moment_arm_identity(anatomy, poses, axis="axial_rotation", muscles=["ISP1", "SSP1"])
    assert not check.transition.any(), check.transitions()
    assert np.abs(check.error_m).max() < 1e-3


def test_published_roles_at_low_elevation(anatomy):
    """T4 (Liu 1997, Kuechle 1997, Hik & Ackland 2019): signs of the main actions."""
    p30 = sd.wrap(anatomy, sd.Pose.from_degrees(0, 30, 0))
    elev = dict(zip(p30.ids, p30.moment_arms_m[:, 0]))
    axial = dict(zip(p30.ids, p30.moment_arms_m[:, 2]))
    assert elev["DEL3"] > 0.005 and elev["DEL2"] > 0.005  # middle deltoid abducts
    assert elev["SSP1"] > 0.01 and elev["SSP2"] > 0.01  # supraspinatus abducts
    assert elev["DEL5"] < 0 and elev["DEL6"] < 0  # posterior deltoid adducts at low elevation
    for mid in ("TMAJ", "LAT1", "LAT2", "LAT3"):
        assert elev[mid] < 0, mid
    for mid in ("ISP1", "ISP2", "ISP3", "TMIN1", "TMIN2"):
        assert axial[mid] < -0.005, mid  # external rotators
    for mid in ("SSC1", "SSC2", "SSC3"):
        assert axial[mid] > 0.005, mid  # internal rotators


def test_bad_input(anatomy):
    with pytest.raises(sd.InputError, match="pose"):
        sd.wrap(anatomy, (0, 0, 0))
    with pytest.raises(sd.InputError, match="XYZ"):
        sd.wrap(anatomy, sd.Pose(), muscles=["XYZ"])
    with pytest.raises(sd.InputError, match="at least one"):
        sd.wrap(anatomy, sd.Pose(), muscles="")
    with pytest.raises(sd.InputError, match="processes"):
        sd.wrap_many(anatomy, [sd.Pose()], processes=0)
    with pytest.raises(sd.InputError, match="at least one"):
        sd.wrap(anatomy, sd.Pose(), muscles=" , ")
    with pytest.raises(sd.InputError, match="muscles"):
        sd.wrap(anatomy, sd.Pose(), muscles=5)


def test_selection_gives_the_same_paths(anatomy, rest):
    sub = sd.wrap(anatomy, sd.Pose(), muscles="DEL3, SSP1")
    assert sub.ids == ("DEL3", "SSP1")
    assert sd.wrap(anatomy, sd.Pose(), muscles=("DEL3", "SSP1")).ids == sub.ids
    assert sub["SSP1"].length_m == pytest.approx(rest["SSP1"].length_m, abs=1e-9)


@pytest.fixture
def logs(caplog, monkeypatch):
    """The package's log records (also when the CLI's handler made the package logger stop propagating)."""
    monkeypatch.setattr(logging.getLogger("shoulder_drake"), "propagate", True)
    caplog.set_level(logging.INFO, logger="shoulder_drake")
    return caplog


@pytest.fixture(scope="module")
def ball():
    s = trimesh.creation.icosphere(2, radius=0.01)
    return BoneMesh.build("ball", s.vertices, s.faces, "analytic", "ball", subdivisions=0)


def test_fields_are_cached_on_disk(ball, tmp_path, monkeypatch, logs):
    monkeypatch.setenv("SHOULDER_DRAKE_CACHE", str(tmp_path))
    f1 = build_field(ball)
    assert any("preparing the ball distance field" in m for m in logs.messages)
    files = list(tmp_path.glob("fields/ball_*.npz"))
    assert [f.name for f in files] == [f"ball_{f1.key}.npz"]
    logs.clear()
    f2 = build_field(ball)
    assert not any("preparing" in m for m in logs.messages)
    assert np.array_equal(f1.coeffs, f2.coeffs) and np.array_equal(f1.origin, f2.origin) and f1.key == f2.key
    # The entry keeps what evaluation needs, not the samples: the field read back evaluates the same.
    assert sorted(_cache.load_arrays(f"fields/ball_{f1.key}.npz")) == ["coeffs", "origin"] and f2.values is None
    q = np.random.default_rng(5).normal(scale=0.012, size=(50, 3))
    assert all(np.array_equal(a, b) for a, b in zip(f1.evaluate(q), f2.evaluate(q))) and f2.shape == f1.shape
    assert field_key(ball, (), 1.5e-3) != f1.key  # the spacing is part of the key


@pytest.mark.parametrize("planes", [1, 5, 16, 1000])
def test_upsampling_in_blocks_is_the_whole_grid_interpolation(monkeypatch, planes):
    """_upsample gives map_coordinates' numbers for the whole grid, bit for bit, whatever the block size."""
    from scipy import ndimage

    from shoulder_drake.wrapping import distance

    monkeypatch.setattr(distance, "_UPSAMPLE_PLANES", planes)
    coarse = np.random.default_rng(11).normal(size=(7, 5, 6))
    axes = [np.arange(n) * 0.25 for n in (37, 19, 23)]  # the fine grid runs past the coarse one's last nodes
    idx = np.stack(np.meshgrid(*axes, indexing="ij")).reshape(3, -1)
    whole = ndimage.map_coordinates(coarse, idx, order=1, mode="nearest")
    assert np.array_equal(distance._upsample(coarse, axes), whole)


DAMAGE = ("truncated", "garbage", "wrong_shape", "nan")


def _damage(root: Path, rel: str, kind: str, arrays: dict[str, np.ndarray]) -> None:
    """Spoil a cache entry: cut short, random bytes, or a valid checksum over wrong content."""
    path = root / rel
    assert path.is_file()
    if kind == "truncated":
        data = path.read_bytes()
        path.write_bytes(data[:len(data) // 2])
    elif kind == "garbage":
        path.write_bytes(np.random.default_rng(7).bytes(4096))
    else:
        bad = {k: np.array(v) for k, v in arrays.items()}
        k = sorted(bad)[0]
        if kind == "wrong_shape":
            bad[k] = bad[k][:-1]
        else:
            bad[k] = bad[k].astype(float)
            bad[k].flat[bad[k].size // 2] = np.nan
        _cache.save_arrays(rel, bad)  # checksum valid: only the content check can catch it
    assert _cache.load_arrays(rel) is None or kind in ("wrong_shape", "nan")


@pytest.mark.parametrize("kind", DAMAGE)
def test_damaged_field_entry_is_rebuilt(ball, tmp_path, monkeypatch, logs, kind):
    monkeypatch.setenv("SHOULDER_DRAKE_CACHE", str(tmp_path))
    f1 = build_field(ball)
    rel = f"fields/ball_{f1.key}.npz"
    _damage(tmp_path, rel, kind, {"coeffs": f1.coeffs, "origin": f1.origin})
    logs.clear()
    f2 = build_field(ball)
    assert any("damaged" in m for m in logs.messages), logs.messages
    assert any("preparing" in m for m in logs.messages)
    assert f1.values is None and f2.values is None  # cached fields keep no samples, built or read back
    assert np.array_equal(f1.coeffs, f2.coeffs) and np.array_equal(f1.origin, f2.origin)
    assert _cache.load_arrays(rel) is not None  # the entry was rewritten, valid
    logs.clear()
    build_field(ball)
    assert not logs.messages


def test_fields_load_together_and_a_damaged_one_is_rebuilt_alone(ball, tmp_path, monkeypatch, logs):
    """build_fields reads cached entries in parallel threads: the same fields as build_field, and a damaged
    entry among them is warned about once and rebuilt while the valid one is read."""
    from shoulder_drake.wrapping.distance import build_fields

    monkeypatch.setenv("SHOULDER_DRAKE_CACHE", str(tmp_path))
    ball2 = BoneMesh.build("ball2", ball.vertices * 1.2, ball.faces, "analytic", "ball2", subdivisions=0)
    one, two = build_field(ball), build_field(ball2)
    logs.clear()
    both = build_fields(((ball, (), ()), (ball2, (), ())))
    assert not logs.messages
    assert [f.key for f in both] == [one.key, two.key]
    assert all(np.array_equal(a.coeffs, b.coeffs) for a, b in zip(both, (one, two)))
    _damage(tmp_path, f"fields/ball2_{two.key}.npz", "garbage", {})
    logs.clear()
    both = build_fields(((ball, (), ()), (ball2, (), ())))
    damaged = [m for m in logs.messages if "damaged" in m]
    assert len(damaged) == 1 and "ball2_" in damaged[0], damaged
    assert [m for m in logs.messages if "preparing" in m] == [m for m in logs.messages if "preparing the ball2" in m]
    assert np.array_equal(both[1].coeffs, two.coeffs)


@pytest.fixture(scope="module")
def base_wrapper(anatomy):
    """A Wrapper of its own (fields from the default cache), so tests can reset its rest routes."""
    return Wrapper(anatomy)


def _fresh(w: Wrapper) -> Wrapper:
    """The same prepared fields, no rest routes in memory (so they are read or solved again)."""
    c = copy.copy(w)
    c._rest = {}
    return c


@pytest.mark.parametrize("kind", DAMAGE)
def test_damaged_rest_route_entry_is_rebuilt(base_wrapper, tmp_path, monkeypatch, logs, kind):
    monkeypatch.setenv("SHOULDER_DRAKE_CACHE", str(tmp_path))
    w = _fresh(base_wrapper)
    idx = list(range(len(w.ids)))
    X1 = w.rest_nodes(idx)
    rel = f"rest_routes/rest_{w.rest_key()}.npz"
    _damage(tmp_path, rel, kind, dict(w._rest))
    logs.clear()
    X2 = _fresh(base_wrapper).rest_nodes(idx)
    assert any("damaged" in m for m in logs.messages), logs.messages
    assert np.array_equal(X1, X2)
    assert _cache.load_arrays(rel) is not None


def test_read_only_cache_is_read_and_not_written(ball, base_wrapper, tmp_path, monkeypatch, logs):
    ro = tmp_path / "ro"
    monkeypatch.setenv("SHOULDER_DRAKE_CACHE", str(ro))
    f1 = build_field(ball)
    idx = list(range(len(base_wrapper.ids)))
    X1 = _fresh(base_wrapper).rest_nodes(idx)
    before = {p: p.stat().st_mtime_ns for p in ro.rglob("*")}
    real = _cache._is_writable
    monkeypatch.setattr(_cache, "_is_writable", lambda root: False if Path(root) == ro else real(root))
    monkeypatch.setattr(_cache, "_FALLBACK", None)
    logs.clear()
    f2 = build_field(ball)
    w = _fresh(base_wrapper)
    w._solve_rest = lambda missing: pytest.fail(f"rest routes solved again: {missing}") if missing else None
    X2 = w.rest_nodes(idx)
    assert not any("preparing" in m or "damaged" in m for m in logs.messages), logs.messages
    assert np.array_equal(f1.coeffs, f2.coeffs) and np.array_equal(X1, X2)
    f3 = build_field(ball, spacing=1.5e-3)  # a new entry goes to the fallback folder
    fallback = _cache._FALLBACK
    try:
        assert fallback is not None and fallback != ro
        assert [p.name for p in fallback.glob("fields/ball_*.npz")] == [f"ball_{f3.key}.npz"]
        assert any("cannot be written" in m for m in logs.messages)
        assert {p: p.stat().st_mtime_ns for p in ro.rglob("*")} == before  # nothing written there
        logs.clear()
        build_field(ball, spacing=1.5e-3)  # and is read back from there
        assert not any("preparing" in m for m in logs.messages)
    finally:
        if fallback is not None:
            shutil.rmtree(fallback, ignore_errors=True)


def test_wrapper_pickles_and_solves_the_same(base_wrapper):
    w = base_wrapper
    w2 = pickle.loads(pickle.dumps(w))
    idx = w.indices("SSP1,ISP1,DEL3")
    R = sd.Pose.from_degrees(20, 45, 10).R_JH
    (s1, i1), (s2, i2) = w.continuation(idx, R), w2.continuation(idx, R)
    assert np.array_equal(s1.result.nodes, s2.result.nodes) and np.array_equal(i1, i2)
    assert np.array_equal(s1.A_J, s2.A_J) and np.array_equal(s1.B_J, s2.B_J)


def test_wrap_many_blocks_under_spawn(anatomy, monkeypatch):
    """map_jobs takes no start method, so its executor is patched to use spawn (the macOS/Windows
    default): the Wrapper is pickled to the workers and the results are those of one process."""
    spawn = functools.partial(ProcessPoolExecutor, mp_context=mp.get_context("spawn"))
    opts = sd.WrapOptions(anchor_every=2)
    poses = [sd.Pose.from_degrees(0, e, 0) for e in (0, 2, 4, 6)]
    one = sd.wrap_many(anatomy, poses, muscles="SSP1,DEL3", options=opts, processes=1, progress=True)
    monkeypatch.setattr(_pool, "ProcessPoolExecutor", spawn)
    two = sd.wrap_many(anatomy, poses, muscles="SSP1,DEL3", options=opts, processes=2, progress=True)
    for a, b in zip(one, two, strict=True):
        assert np.array_equal(a.lengths_m, b.lengths_m) and np.array_equal(a.moment_arms_m, b.moment_arms_m)
        assert [p.route_event for p in a] == [p.route_event for p in b]


def test_progress_bar_counts_poses(anatomy, monkeypatch):
    from shoulder_drake import _log

    bars = []

    def fake_progress(iterable, *, total, desc, logger, min_items=2):
        bars.append([total, 0])
        for x in iterable:
            yield x
            bars[-1][1] += 1  # resumed only when the bar is advanced

    monkeypatch.setattr(_log, "progress", fake_progress)  # what the callback bar (_log.Bar) iterates
    poses = [sd.Pose.from_degrees(0, e, 0) for e in (0, 2, 4)]
    opts = sd.WrapOptions(anchor_every=2)
    for processes in (1, 2):
        sd.wrap_many(anatomy, poses, muscles="SSP1", options=opts, processes=processes, progress=True)
    assert bars == [[3, 3], [3, 3]]
    sd.wrap_many(anatomy, poses, muscles="SSP1", options=opts)  # 20 poses or fewer: no bar by default
    sd.wrap_many(anatomy, poses * 7, muscles="SSP1", options=opts, progress=False)
    assert len(bars) == 2


def _fake_inner(monkeypatch, bad_for):
    """Make the compiled inner QP report node ``bad_for(n_nodes)`` (None = fine) as not positive definite."""
    real = solver_mod._inner

    def fake(first, *args):
        delta, bad = real(first, *args)
        b = bad_for(len(first))
        return delta, bad if b is None else b

    monkeypatch.setattr(solver_mod, "_inner", fake)


def over_the_top(a, b, k):
    """Initial nodes: the chord from a to b lifted 30 mm above the ball."""
    t = np.linspace(0.0, 1.0, k + 2)[1:-1, None]
    return (1 - t) * a + t * b + np.r_[0.0, 0.0, 0.03]


def test_non_positive_definite_system_fails_the_solve(sphere_field, monkeypatch):
    """The reference solver (the compiled loop takes the same branch on the kernel's bad-node index)."""
    A, B = np.array([0.03, 0.0, 0.005]), np.array([-0.03, 0.002, 0.0])
    X0 = over_the_top(A, B, 24)
    ok = solve_strings(Chain.from_counts([24]), X0, A[None], B[None], [sphere_field.evaluate])
    assert ok.converged[0]
    _fake_inner(monkeypatch, lambda n: 0)
    res = solve_strings(Chain.from_counts([24]), X0, A[None], B[None], [sphere_field.evaluate])
    assert res.failed[0] and not res.converged[0] and np.all(np.isfinite(res.nodes))


def test_failed_segment_leaves_the_others_intact(sphere_field, monkeypatch):
    A = np.array([[0.03, 0.0, 0.005], [0.0, 0.03, 0.004]])
    B = np.array([[-0.03, 0.002, 0.0], [0.0, -0.03, -0.003]])
    n = (20, 24)

    X0 = np.vstack([over_the_top(A[j], B[j], n[j]) for j in range(2)])
    alone = solve_strings(Chain.from_counts([20]), X0[:20], A[:1], B[:1], [sphere_field.evaluate])
    # A block failing in segment 1 (node 20 + 1) while both segments are solved together.
    _fake_inner(monkeypatch, lambda m: 21 if m == sum(n) else None)
    res = solve_strings(Chain.from_counts(n), X0, A, B, [sphere_field.evaluate])
    assert res.failed.tolist() == [False, True] and res.converged.tolist() == [True, False]
    assert alone.converged[0] and np.allclose(res.nodes[:20], alone.nodes, atol=1e-12, rtol=0)
    assert np.array_equal(res.nodes[20:], X0[20:])  # frozen where it was (its first step failed)


def _inner_case(rng, counts, nb=2):
    """A random inner QP: a chain of strings, distances and unit gradients, some constraints active."""
    chain = Chain.from_counts(counts)
    R = chain.n_nodes
    g = rng.normal(size=(R, nb, 3))
    g /= np.linalg.norm(g, axis=2, keepdims=True)
    ph = rng.uniform(-1e-4, 2e-3, size=(R, nb))
    return (chain.first.copy(), rng.normal(scale=1e-3, size=(R, 3)), ph, g, ph < 1.5e-3,
            rng.random((R, nb)) < 0.3)


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2 ** 32 - 1), st.lists(st.integers(1, 30), min_size=1, max_size=5))
def test_compiled_inner_qp_matches_the_lapack_reference(seed, counts):
    first, rhs0, ph, g, cand, act = _inner_case(np.random.default_rng(seed), counts)
    a1, a2 = act.copy(), act.copy()
    d1, bad1 = solver_mod._inner(first, rhs0, ph, g, cand, a1, 1e6, 2e-7, 12)
    d2, bad2 = _string_reference.inner_numpy(first, rhs0, ph, g, cand, a2, 1e6, 2e-7, 12)
    assert bad1 == bad2 == -1 and np.array_equal(a1, a2)
    assert np.allclose(d1, d2, rtol=1e-7, atol=1e-12)  # the 1e6 penalty amplifies rounding: 1e-12 m is nothing


def test_compiled_chain_solve_names_the_first_bad_block():
    from shoulder_drake.wrapping._string_kernel import chain_solve

    first = Chain.from_counts([3, 4]).first
    D = np.broadcast_to(4.0 * np.eye(3), (7, 3, 3)).copy()
    x = np.zeros((7, 3))
    rhs = np.arange(21.0).reshape(7, 3)
    assert chain_solve(first, D, rhs, x) == -1
    # The banded reference gives the same solution.
    ab = _string_reference.banded(first, D)
    assert np.allclose(x.ravel(), dpbsv(ab, rhs.reshape(-1, 1))[1].ravel(), rtol=1e-12)
    D[5, 1, 1] = np.nan  # a non-finite gradient: that block is not positive definite
    assert chain_solve(first, D, rhs, x) == 5
    D[5, 1, 1], D[2] = 4.0, -np.eye(3)
    assert chain_solve(first, D, rhs, x) == 2


def test_lapack_reference_raises_on_an_illegal_argument(monkeypatch):
    monkeypatch.setattr(_string_reference, "dpbsv", lambda ab, b, **kw: (ab, b, -3))
    first, rhs0, ph, g, cand, act = _inner_case(np.random.default_rng(0), [5])
    with pytest.raises(sd.SolverError, match="dpbsv"):
        _string_reference.inner_numpy(first, rhs0, ph, g, cand, act, 1e6, 2e-7, 12)


def test_to_dict_is_the_paths_json_schema(anatomy):
    mp_ = sd.wrap(anatomy, sd.Pose.from_degrees(10, 30, 5), muscles="SSP1,DEL3")
    d = mp_.to_dict()
    assert list(d) == ["anatomy", "pose_deg", "segments", "warnings"]
    assert d["anatomy"] == anatomy.identifier
    assert d["pose_deg"] == pytest.approx({"plane_of_elevation": 10, "elevation": 30, "axial_rotation": 5})
    assert [s["id"] for s in d["segments"]] == ["SSP1", "DEL3"]
    s, p = d["segments"][0], mp_["SSP1"]
    assert list(s) == ["id", "length_m", "moment_arm_m", "line_of_action", "exit_point_m", "contact_bodies",
                       "n_contact_nodes", "min_clearance_m", "status", "iterations"]
    assert s["length_m"] == p.length_m and s["moment_arm_m"]["axial_rotation"] == p.moment_arms_m[2]
    assert s["line_of_action"] == p.line_of_action.tolist() and s["contact_bodies"] == list(p.touches)
    assert s["n_contact_nodes"] == len(p.contact_points) and s["status"] == "converged"
    assert json.loads(json.dumps(d, allow_nan=False)) == d


def test_results_print_briefly(rest):
    for obj in (rest, rest["SSP1"]):
        text = repr(obj)
        assert len(text) < 800 and "\n" not in text, text
    assert "paths=<27 × MusclePath>" in repr(rest) and "points=array(shape=" in repr(rest["SSP1"])
    with pytest.raises(AttributeError):
        rest.wall_time_s = 0.0  # frozen
    with pytest.raises(TypeError):
        sd.MusclePaths(rest.pose, rest.anatomy_id, rest.paths, 0.0)  # keyword-only


def test_wrapper_is_reused(anatomy):
    assert get_wrapper(anatomy) is get_wrapper(anatomy)


def test_mesh_with_large_holes_is_refused():
    s = trimesh.creation.icosphere(3, radius=0.02)
    keep = s.triangles_center[:, 2] < 0.005  # an open bowl: inside/outside is meaningless
    bowl = BoneMesh.build("bowl", s.vertices, s.faces[keep], "analytic", "bowl", subdivisions=0)
    with pytest.raises(sd.ModelError, match="holes"):
        build_field(bowl, use_cache=False)


def test_initial_directions_choose_the_side(rest):
    """SSC starts anteriorly (+Y), ISP/TMIN posteriorly: their rest paths go round those sides of the head."""
    for mid in ("SSC1", "SSC2"):
        assert rest[mid].points[1:-1, 1].max() > 0.015, mid
    for mid in ("ISP1", "ISP2", "TMIN1"):
        assert rest[mid].points[1:-1, 1].min() < -0.015, mid
    assert rest["SSP1"].points[1:-1, 2].max() > 0.02  # over the top of the head


def test_attachment_inside_a_bone_is_reported(tmp_path, anatomy):
    import csv

    from shoulder_drake.anatomy.muscles import default_muscle_table_path

    with default_muscle_table_path().open() as fh:
        r = csv.DictReader(fh)
        cols = r.fieldnames
        rows = [row for row in r if row["id"] in ("LAT1", "SSP1")]
    rows[1]["org_x"], rows[1]["org_y"], rows[1]["org_z"] = "0.0", "0.0", "0.01"  # LAT1 origin in the head
    p = tmp_path / "bad.csv"
    with p.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols)
        w.writeheader()
        w.writerows(rows)
    a = sd.load_anatomy(muscle_table=p)
    res = sd.wrap(a, sd.Pose())
    assert any("LAT1" in w_ and "inside the humerus" in w_ for w_ in res.warnings)
    assert not any("SSP1" in w_ for w_ in res.warnings)
