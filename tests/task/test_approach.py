"""The approach arc's geometry: heights, azimuths, radius and gaze of its poses, and bad input."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from rgbgrasp_task.approach import ApproachArc, approach_arc_poses, arc_target, pose_on_circle
from rgbgrasp_task.frames import project
from rgbgrasp_task.workspace import Workspace

CENTRE = Workspace().table_center
K = np.array([[100.0, 0.0, 31.5], [0.0, 100.0, 23.5], [0.0, 0.0, 1.0]])


def _azimuths_deg(poses: np.ndarray, target: np.ndarray) -> np.ndarray:
    offset = poses[:, :2, 3] - target[:2]
    return np.degrees(np.unwrap(np.arctan2(offset[:, 1], offset[:, 0])))


@pytest.mark.parametrize(
    "arc",
    [
        ApproachArc(),
        ApproachArc(radius_m=0.35, start_height_m=0.55, arc_deg=180.0, target_height_m=0.0),
        ApproachArc(arc_deg=360.0, centre_azimuth_deg=90.0),
    ],
)
def test_views_descend_linearly_over_the_arc_at_the_radius_looking_at_the_target(arc):
    poses = approach_arc_poses(CENTRE, 9, arc)
    target = arc_target(CENTRE, arc.target_height_m)
    np.testing.assert_allclose(target, CENTRE + [0, 0, arc.target_height_m])
    np.testing.assert_allclose(
        poses[:, 2, 3], np.linspace(arc.start_height_m, arc.end_height_m, 9), atol=1e-12
    )
    np.testing.assert_allclose(
        np.linalg.norm(poses[:, :2, 3] - target[:2], axis=1), arc.radius_m, atol=1e-12
    )
    azimuths = _azimuths_deg(poses, target)
    np.testing.assert_allclose(np.diff(azimuths), arc.arc_deg / 8, atol=1e-9)
    assert (azimuths[0] + azimuths[-1]) / 2 % 360 == pytest.approx(arc.centre_azimuth_deg)
    # the target projects to the principal point of every view, in front of the camera
    for pose in poses:
        ((u, v, z),) = project(target[None], pose, K)
        assert (u, v) == pytest.approx((K[0, 2], K[1, 2]), abs=1e-9)
        assert z == pytest.approx(np.linalg.norm(pose[:3, 3] - target))


def test_the_default_arc_faces_the_robot_from_above_the_height_threshold():
    poses = approach_arc_poses(CENTRE, 12)
    # azimuth 180 is the robot's side: every camera sits between the base (x = 0) and the scene
    assert np.all(poses[:, 0, 3] < CENTRE[0])
    assert poses[0, 2, 3] == pytest.approx(0.60) and poses[-1, 2, 3] == pytest.approx(0.40)


def test_a_shift_turns_the_whole_arc_about_the_vertical_axis():
    arc = ApproachArc()
    base = approach_arc_poses(CENTRE, 5, arc)
    shifted = approach_arc_poses(CENTRE, 5, arc, azimuth_shift_deg=20.0)
    turned = approach_arc_poses(
        CENTRE, 5, dataclasses.replace(arc, centre_azimuth_deg=arc.centre_azimuth_deg + 20.0)
    )
    assert shifted.tobytes() == turned.tobytes()
    target = arc_target(CENTRE, arc.target_height_m)
    np.testing.assert_allclose(
        _azimuths_deg(shifted, target) - _azimuths_deg(base, target), 20.0, atol=1e-9
    )


def test_one_view_sits_at_the_start_of_the_arc():
    arc = ApproachArc()
    (pose,) = approach_arc_poses(CENTRE, 1, arc)
    start = np.radians(arc.centre_azimuth_deg - arc.arc_deg / 2)
    expected = pose_on_circle(
        arc_target(CENTRE, arc.target_height_m), arc.radius_m, arc.start_height_m, start
    )
    np.testing.assert_allclose(pose, expected, atol=1e-12)


@pytest.mark.parametrize(
    ("num_views", "arc", "message"),
    [
        (0, ApproachArc(), "num_views must be at least 1"),
        (4, ApproachArc(arc_deg=0.0), r"approach arc must be in \(0, 360\]"),
        (4, ApproachArc(arc_deg=361.0), r"approach arc must be in \(0, 360\]"),
        (4, ApproachArc(arc_deg=float("nan")), r"approach arc must be in \(0, 360\]"),
    ],
)
def test_bad_views_or_arcs_are_refused(num_views, arc, message):
    with pytest.raises(ValueError, match=message):
        approach_arc_poses(CENTRE, num_views, arc)
