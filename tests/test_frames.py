"""Pose conventions of SPEC §1: signs, orthonormality, motion axes, rhythm."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

import shoulder_drake as sd
from shoulder_drake.anatomy.frames import (
    AXIAL_COUPLING_ELEVATION, AXIAL_RANGE, ELEVATION_RANGE, PLANE_RANGE, rot_y, rot_z,
)

angles = st.tuples(st.floats(*PLANE_RANGE), st.floats(*ELEVATION_RANGE), st.floats(*AXIAL_RANGE))


def _pose_or_none(a: float, b: float, g: float):
    try:
        return sd.Pose(a, b, g)
    except sd.InputError:
        return None


# Supported poses only (a few near rest are refused by the plane/axial coupling).
poses = angles.map(lambda t: _pose_or_none(*t)).filter(lambda p: p is not None)


def _twist_from_rest(R: np.ndarray) -> float:
    """Turn about the long axis in the swing-twist split R = swing @ Rz(twist), rad in (-pi, pi].

    Computed from the matrix alone (the swing is the shortest turn taking Z to R Z), as an
    independent check on the angle arithmetic of Pose.
    """
    x, y, z, w = Rotation.from_matrix(R).as_quat()
    t = 2.0 * np.arctan2(z, w)
    return float((t + np.pi) % (2 * np.pi) - np.pi)


def test_rest_shaft_points_down():
    assert np.allclose(sd.Pose().shaft_direction, [0, 0, -1])
    assert np.allclose(sd.Pose().R_JH, np.eye(3))


def test_elevation_in_scapular_plane_points_lateral():
    assert np.allclose(sd.Pose(0.0, np.pi / 2, 0.0).shaft_direction, [1, 0, 0], atol=1e-12)


def test_plane_of_elevation_90_points_anterior():
    assert np.allclose(sd.Pose(np.pi / 2, np.pi / 2, 0.0).shaft_direction, [0, 1, 0], atol=1e-12)


def test_positive_axial_rotation_is_internal():
    # Right arm at rest: internal rotation turns the anterior surface (+Y) medially (-X).
    p_H_anterior = np.array([0.0, 0.02, -0.1])
    moved = sd.Pose(0.0, 0.0, 0.3).to_joint(p_H_anterior)
    assert moved[0] < -0.005


def test_from_degrees_matches_radians():
    a = sd.Pose.from_degrees(30, 60, -20)
    b = sd.Pose(np.radians(30), np.radians(60), np.radians(-20))
    assert np.allclose(a.R_JH, b.R_JH)
    assert np.allclose(a.degrees, (30, 60, -20))


@given(poses)
@settings(max_examples=60, deadline=None)
def test_rotation_is_proper(pose):
    R = pose.R_JH
    assert np.allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.isclose(np.linalg.det(R), 1.0)


@given(poses)
@settings(max_examples=60, deadline=None)
def test_motion_axes_orthonormal_right_handed(pose):
    ax = pose.motion_axes
    M = ax.matrix
    assert np.allclose(M @ M.T, np.eye(3), atol=1e-12)
    assert np.allclose(np.cross(ax.elevation, ax.plane_of_elevation), ax.axial_rotation, atol=1e-12)
    assert np.allclose(ax.axial_rotation, -pose.shaft_direction)


def _angular_velocity(f, t, h=1e-6):
    dR = (f(t + h) - f(t - h)) / (2 * h)
    W = dR @ f(t).T
    return np.array([W[2, 1], W[0, 2], W[1, 0]])


@given(st.floats(-1.2, 2.8), st.floats(0.05, 2.9), st.floats(-1.4, 1.4))
@settings(max_examples=40, deadline=None)
def test_axes_are_the_rotation_axes(a, b, g):
    """Increasing elevation rotates about e_elev; increasing axial rotation about e_axial."""
    assume(all(_pose_or_none(a, t, u) is not None for t in (b - 1e-6, b + 1e-6) for u in (g - 1e-6, g + 1e-6)))
    ax = sd.Pose(a, b, g).motion_axes
    w_b = _angular_velocity(lambda t: sd.Pose(a, t, g).R_JH, b)
    w_g = _angular_velocity(lambda t: sd.Pose(a, b, t).R_JH, g)
    assert np.allclose(w_b, ax.elevation, atol=1e-6)
    assert np.allclose(w_g, ax.axial_rotation, atol=1e-6)


def test_plane_axis_moves_humerus_anteriorly():
    for pose in (sd.Pose(), sd.Pose(0.0, np.pi / 2, 0.0)):
        ax = pose.motion_axes
        tip = pose.shaft_direction
        assert np.cross(ax.plane_of_elevation, tip)[1] > 0.99  # tip velocity along +Y


def test_elevation_axis_lifts_arm_at_rest():
    ax = sd.Pose().motion_axes
    v = np.cross(ax.elevation, sd.Pose().shaft_direction)
    assert v[0] > 0.99  # the distal humerus moves laterally (abduction in the scapular plane)


@pytest.mark.parametrize("bad", [
    dict(elevation=-0.1), dict(elevation=4.0), dict(plane_of_elevation=3.5),
    dict(axial_rotation=2.0), dict(elevation=float("nan")), dict(axial_rotation=float("inf")),
    dict(elevation="up"),
])
def test_bad_pose_raises_naming_argument(bad):
    name = next(iter(bad))
    with pytest.raises(sd.InputError, match=name):
        sd.Pose(**bad)


def test_degrees_by_mistake_mentions_radians():
    with pytest.raises(sd.InputError, match="rad"):
        sd.Pose(0.0, 90.0, 0.0)


# -- plane and axial rotation near rest -----------------------------------------

def test_plane_180_at_rest_is_an_axial_rotation_and_is_refused():
    # At zero elevation R_JH = Rz(plane + axial): (pi, 0, 0) turns the humerus 180 deg about its axis.
    assert np.allclose(sd.Pose(0.0, 0.0, np.pi / 2).R_JH, sd.Pose(np.pi / 2, 0.0, 0.0).R_JH)
    with pytest.raises(sd.InputError, match="axial_rotation.*3.1416 rad") as err:
        sd.Pose(np.pi, 0.0, 0.0)
    msg = str(err.value)
    assert "plane_of_elevation" in msg and "deg" not in msg and "\n" not in msg  # radians only, one line
    with pytest.raises(sd.InputError, match="effective axial rotation"):
        sd.Pose(np.pi / 2, 0.0, 0.1)
    with pytest.raises(sd.InputError, match="effective axial rotation"):
        sd.Pose(-np.pi / 2, 0.0, -0.1)
    with pytest.raises(sd.InputError, match="effective axial rotation"):  # still coupled a little above rest
        sd.Pose(np.pi, 0.5 * AXIAL_COUPLING_ELEVATION, 0.2)


def test_effective_axial_rotation_values():
    assert sd.Pose(np.pi / 2, 0.0, 0.0).effective_axial_rotation == pytest.approx(np.pi / 2)  # on the limit: kept
    assert sd.Pose(1.0, 0.0, -0.5).effective_axial_rotation == pytest.approx(0.5)
    assert sd.Pose(1.0, 0.5 * AXIAL_COUPLING_ELEVATION, -0.5).effective_axial_rotation == pytest.approx(0.0)
    assert sd.Pose(np.pi, AXIAL_COUPLING_ELEVATION, 0.3).effective_axial_rotation == pytest.approx(0.3)
    assert sd.Pose.from_degrees(180, 10, 90).effective_axial_rotation == pytest.approx(np.pi / 2)


@given(angles)
@settings(max_examples=150, deadline=None)
def test_accepted_poses_respect_the_axial_limit(t):
    a, b, g = t
    pose = _pose_or_none(a, b, g)
    w = max(0.0, 1.0 - b / AXIAL_COUPLING_ELEVATION)
    expected_ok = abs(g + w * a) <= np.pi / 2 + 1e-12
    assert (pose is not None) == expected_ok
    if pose is None:
        return
    assert AXIAL_RANGE[0] - 1e-12 <= pose.effective_axial_rotation <= AXIAL_RANGE[1] + 1e-12
    # From the matrix alone: near rest, no supported pose hides a large twist of the humerus.
    # |twist| <= |a + g| <= pi/2 + (1 - w) |a|, exact at rest.
    assert abs(_twist_from_rest(pose.R_JH)) <= np.pi / 2 + np.pi * (1.0 - w) + 1e-9


@given(st.floats(*PLANE_RANGE), st.floats(*AXIAL_RANGE))
@settings(max_examples=80, deadline=None)
def test_at_rest_acceptance_is_the_true_twist(a, g):
    """At zero elevation a pose is supported exactly when the humerus turns at most 90 deg about its axis."""
    twist = _twist_from_rest(rot_z(a) @ rot_y(-0.0) @ rot_z(g))  # the ISB sequence at zero elevation
    assume(abs(abs(twist) - np.pi / 2) > 1e-9)  # away from the limit itself
    pose = _pose_or_none(a, 0.0, g)
    assert (pose is not None) == (abs(twist) < np.pi / 2)


@given(st.floats(*PLANE_RANGE), st.floats(AXIAL_COUPLING_ELEVATION, ELEVATION_RANGE[1]), st.floats(*AXIAL_RANGE))
@settings(max_examples=60, deadline=None)
def test_independent_ranges_from_10_degrees_up(a, b, g):
    assert _pose_or_none(a, b, g) is not None


@given(st.floats(*ELEVATION_RANGE), st.floats(*AXIAL_RANGE))
@settings(max_examples=60, deadline=None)
def test_scapular_plane_poses_stay_supported(b, g):
    assert sd.Pose(0.0, b, g).effective_axial_rotation == g


def test_rhythm_rotates_gravity():
    g_T = np.array([0.0, 0.0, -1.0])
    assert np.allclose(sd.thorax_to_joint(g_T, 0.0), g_T)
    g = sd.thorax_to_joint(g_T, np.pi / 2)  # scapula turned up 45 deg: gravity tilts medially in J
    assert np.allclose(g, [-np.sin(np.pi / 4), 0.0, -np.cos(np.pi / 4)])
    assert np.allclose(sd.thorax_to_joint(g_T, np.pi / 2, ratio=0.0), g_T)


def test_rhythm_rejects_bad_vectors():
    with pytest.raises(sd.InputError, match="v_T"):
        sd.thorax_to_joint(np.array([0.0, np.nan, 1.0]), 0.1)
