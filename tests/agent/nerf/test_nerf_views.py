"""Views validation, camera rays (OpenCV convention, t = z-depth) and the box."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from rgbgrasp_agent.nerf.views import (
    Box,
    Views,
    camera_rays,
    ends_on_ground,
    intersect_box,
)
from rgbgrasp_task.frames import look_at


def _k():
    return np.array([[100.0, 0, 31.5], [0, 100.0, 23.5], [0, 0, 1]])


def test_camera_ray_reaches_a_known_point_at_its_z_depth():
    pose = look_at(np.array([0.0, -0.5, 0.4]), np.array([0.1, 0.0, 0.0]))
    point = np.array([0.12, 0.03, 0.05])
    cam = np.linalg.inv(pose) @ np.append(point, 1.0)
    k = _k()
    u, v = k[0, 0] * cam[0] / cam[2] + k[0, 2], k[1, 1] * cam[1] / cam[2] + k[1, 2]
    o, d = camera_rays(
        torch.tensor(pose).float(),
        torch.tensor(k).float(),
        torch.tensor([u]).float(),
        torch.tensor([v]).float(),
    )
    np.testing.assert_allclose((o + d * float(cam[2])).numpy()[0], point, atol=1e-5)


def test_look_at_is_opencv():
    pose = look_at(np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.01, 0.0]))
    np.testing.assert_allclose(
        pose[:3, 2], [0, 0.01, -1] / np.linalg.norm([0, 0.01, -1]), atol=1e-6
    )
    assert np.linalg.det(pose[:3, :3]) == pytest.approx(1.0)


def test_views_reject_bad_input():
    rgb = np.zeros((2, 4, 5, 3), np.uint8)
    poses = np.stack([np.eye(4)] * 2)
    Views(rgb, poses, _k())
    with pytest.raises(ValueError, match="uint8"):
        Views(rgb.astype(np.float32), poses, _k())
    with pytest.raises(ValueError, match="NaN"):
        bad = poses.copy()
        bad[0, 0, 3] = np.nan
        Views(rgb, bad, _k())
    with pytest.raises(ValueError, match="empty"):
        Views(np.zeros((0, 4, 5, 3), np.uint8), np.zeros((0, 4, 4)), _k())
    with pytest.raises(ValueError, match="match rgb"):
        Views(rgb, poses[:1], _k())
    with pytest.raises(ValueError, match="orthonormal"):
        skew = poses.copy()
        skew[0, :3, :3] *= 2
        Views(rgb, skew, _k())


def test_box_around_workspace_contains_table_and_intersects_rays(workspace):
    box = Box.around(workspace, margin=0.03, below=0.02)
    assert box.lower[2] == pytest.approx(-0.02) and box.ground_z == pytest.approx(0.0)
    o = torch.tensor([[0.45, 0.0, 1.0], [0.45, 0.0, 1.0]])
    d = torch.tensor([[0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])
    near, far, hit = intersect_box(o, d, box)
    assert hit.tolist() == [True, False]
    assert near[0].item() == pytest.approx(1.0 - 0.33, abs=1e-6)
    assert far[0].item() == pytest.approx(1.02, abs=1e-6)


def test_only_rays_that_reach_the_table_inside_the_box_end_on_ground(workspace):
    box = Box.around(workspace, margin=0.03, below=0.02)
    o = torch.tensor([[0.45, 0.0, 0.6]] * 4)
    d = torch.tensor(
        [
            [0.0, 0.0, -1.0],  # straight down onto the table inside the box
            [0.2, 0.1, -1.0],  # slanted, still lands inside the footprint
            [1.0, 0.0, -0.5],  # leaves through a side wall, lands on the table outside
            [0.0, 0.0, 1.0],  # points up
        ]
    )
    assert ends_on_ground(o, d, box).tolist() == [True, True, False, False]
    no_ground = Box(box.lower, box.upper)
    assert ends_on_ground(o, d, no_ground).all()
