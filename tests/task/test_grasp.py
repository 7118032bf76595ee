"""The Grasp record and its pose conversions."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from rgbgrasp_task.grasp import Grasp, grasp_action, no_grasp_action, parse_action
from rgbgrasp_task.rotations import (
    frame_from_axes,
    matrix_from_quaternion,
    pose_from_position_quaternion,
    position_quaternion_from_pose,
    quaternion_from_matrix,
)


def test_quaternion_matches_scipy_and_round_trips():
    rotations = Rotation.random(200, random_state=7)
    for r in rotations:
        m = r.as_matrix()
        q = quaternion_from_matrix(m)
        x, y, z, w = r.as_quat()  # scipy is scalar-last
        expected = np.array([w, x, y, z]) * (1.0 if w >= 0 else -1.0)
        np.testing.assert_allclose(q, expected, atol=1e-9)
        np.testing.assert_allclose(matrix_from_quaternion(q), m, atol=1e-9)


def test_quaternion_of_half_turns():
    # Half turns have w = 0, the branch where the trace is -1.
    np.testing.assert_allclose(quaternion_from_matrix(np.diag([1.0, -1.0, -1.0])), [0, 1, 0, 0])
    np.testing.assert_allclose(quaternion_from_matrix(np.diag([-1.0, 1.0, -1.0])), [0, 0, 1, 0])
    np.testing.assert_allclose(quaternion_from_matrix(np.diag([-1.0, -1.0, 1.0])), [0, 0, 0, 1])


def test_pose_round_trip_and_grasp_views():
    position = np.array([0.4, -0.05, 0.03])
    q = np.array([0.0, 1.0, 0.0, 0.0])  # straight down: TCP z = world -z
    pose = pose_from_position_quaternion(position, q)
    p2, q2 = position_quaternion_from_pose(pose)
    np.testing.assert_allclose(p2, position)
    np.testing.assert_allclose(q2, q)
    g = Grasp.from_position_quaternion(position, q, width=0.05, score=0.7)
    np.testing.assert_allclose(g.approach, [0, 0, -1], atol=1e-12)
    np.testing.assert_allclose(g.closing, [0, -1, 0], atol=1e-12)
    np.testing.assert_allclose(g.pose7(), np.concatenate([position, q]), atol=1e-12)


def test_grasp_is_immutable_and_copies_its_input():
    pose = np.eye(4)
    g = Grasp(pose, width=0.04, score=1.0)
    pose[0, 3] = 5.0
    assert g.position[0] == 0.0
    with pytest.raises(ValueError):
        g.T_world_tcp[0, 3] = 1.0
    with pytest.raises(AttributeError):
        g.width = 0.05  # type: ignore[misc]
    assert g == Grasp(np.eye(4), width=0.04, score=1.0)
    assert hash(g) == hash(Grasp(np.eye(4), width=0.04, score=1.0))


@pytest.mark.parametrize(
    "pose, width",
    [
        (np.diag([1.0, 1.0, -1.0, 1.0]), 0.04),  # a reflection
        (np.diag([2.0, 1.0, 1.0, 1.0]), 0.04),  # not orthonormal
        (np.eye(4), 0.0),
        (np.eye(4), float("nan")),
        (np.full((4, 4), np.nan), 0.04),
    ],
)
def test_invalid_grasps_raise(pose, width):
    with pytest.raises(ValueError):
        Grasp(pose, width=width, score=0.0)


def test_flipped_is_a_half_turn_about_the_approach():
    r = Rotation.from_euler("xyz", [0.3, -0.2, 1.1]).as_matrix()
    pose = np.eye(4)
    pose[:3, :3] = r
    g = Grasp(pose, 0.05, 0.5)
    f = g.flipped()
    np.testing.assert_allclose(f.approach, g.approach)
    np.testing.assert_allclose(f.closing, -g.closing)
    np.testing.assert_allclose(f.position, g.position)


def test_frame_from_axes_orthonormalises_closing():
    r = frame_from_axes([0, 0, -1], [1.0, 1.0, 0.3])
    np.testing.assert_allclose(r.T @ r, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(r[:, 2], [0, 0, -1])
    np.testing.assert_allclose(r[:, 1], np.array([1, 1, 0]) / np.sqrt(2), atol=1e-12)
    assert np.linalg.det(r) > 0
    with pytest.raises(ValueError):
        frame_from_axes([0, 0, 1], [0, 0, 2])


def test_actions_round_trip_and_bad_no_grasp_flags_are_refused():
    pose = pose_from_position_quaternion([0.4, 0.0, 0.05], [0.0, 1.0, 0.0, 0.0])
    grasp = Grasp(pose, 0.05, 0.9)
    for action in (grasp_action(grasp), grasp_action(pose, 0.05)):
        pose7, width, no_grasp = parse_action(action)
        np.testing.assert_allclose(pose7, grasp.pose7())
        assert width == 0.05 and not no_grasp
    assert parse_action(no_grasp_action())[2]
    for flag in (2, 0.5, -1, [0, 1]):
        with pytest.raises(ValueError, match="no_grasp must be 0 or 1"):
            parse_action({**no_grasp_action(), "no_grasp": flag})
    with pytest.raises(ValueError, match="width"):
        grasp_action(pose)
