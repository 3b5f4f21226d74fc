"""Pose conventions of SPEC §1: signs, orthonormality, motion axes, rhythm."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import shoulder_drake as sd
from shoulder_drake.anatomy.frames import AXIAL_RANGE, ELEVATION_RANGE, PLANE_RANGE

poses = st.builds(
    sd.Pose,
    st.floats(*PLANE_RANGE), st.floats(*ELEVATION_RANGE), st.floats(*AXIAL_RANGE),
)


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


def test_rhythm_rotates_gravity():
    g_T = np.array([0.0, 0.0, -1.0])
    assert np.allclose(sd.thorax_to_joint(g_T, 0.0), g_T)
    g = sd.thorax_to_joint(g_T, np.pi / 2)  # scapula turned up 45 deg: gravity tilts medially in J
    assert np.allclose(g, [-np.sin(np.pi / 4), 0.0, -np.cos(np.pi / 4)])
    assert np.allclose(sd.thorax_to_joint(g_T, np.pi / 2, ratio=0.0), g_T)


def test_rhythm_rejects_bad_vectors():
    with pytest.raises(sd.InputError, match="v_T"):
        sd.thorax_to_joint(np.array([0.0, np.nan, 1.0]), 0.1)
