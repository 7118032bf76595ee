"""Depth-map reconstructors on a synthetic top-down camera over a flat table: back-projection
lands on the table, view choice, the oracle's ground-truth contract, and depth RMSE numbers."""

from __future__ import annotations

import numpy as np
import pytest

from rgbgrasp_agent.reconstruction import (
    PointCloudConfig,
    available_reconstructors,
    make_reconstructor,
)
from rgbgrasp_task.depth_metrics import depth_maps_rmse

WORKSPACE = ((0.30, -0.15, 0.0), (0.60, 0.15, 0.30))
H, W = 48, 64
K = np.array([[50.0, 0.0, 31.5], [0.0, 50.0, 23.5], [0.0, 0.0, 1.0]])
CAMERA_HEIGHT = 0.5


def _observation(tilt_last: bool = False) -> tuple[dict, np.ndarray]:
    """Three cameras looking straight down at the table from 0.5 m (the last one tilted by
    10 degrees about x when `tilt_last`) and the table's true z-depth in each."""
    poses = np.tile(np.eye(4), (3, 1, 1))
    for i, dx in enumerate((-0.03, 0.0, 0.03)):
        poses[i, :3, :3] = np.diag([1.0, -1.0, -1.0])  # OpenCV z forward = world -z
        poses[i, :3, 3] = [0.45 + dx, 0.0, CAMERA_HEIGHT]
    if tilt_last:
        a = np.deg2rad(10.0)
        tilt = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
        poses[2, :3, :3] = poses[2, :3, :3] @ tilt
    v, u = np.mgrid[0:H, 0:W].astype(float)
    depth = np.empty((3, H, W), np.float32)
    for i, pose in enumerate(poses):
        rays = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], -1)
        world_dirs = rays @ pose[:3, :3].T
        depth[i] = -pose[2, 3] / world_dirs[..., 2]  # z-depth: rays are scaled to camera z = 1
    obs = {
        "rgb": np.zeros((3, H, W, 3), np.uint8),
        "cam2world_cv": poses,
        "intrinsic_cv": K,
        "sensor_depth": depth.copy(),
    }
    return obs, depth


def test_registry_lists_the_builtin_reconstructors():
    assert {"rgbd-single", "rgbd-fused", "gt-depth", "nerf"} <= set(available_reconstructors())
    with pytest.raises(KeyError, match="registered"):
        make_reconstructor("no-such-thing")


def test_fused_sensor_depth_backprojects_onto_the_table_inside_the_workspace():
    obs, _ = _observation()
    cloud = make_reconstructor("rgbd-fused").reconstruct(obs).point_cloud(WORKSPACE)
    assert len(cloud) > 1000
    np.testing.assert_allclose(cloud[:, 2], 0.0, atol=1e-9)
    margin = PointCloudConfig().crop_margin_m
    lower, upper = np.array(WORKSPACE[0]) - margin, np.array(WORKSPACE[1]) + margin
    assert np.all(cloud >= lower) and np.all(cloud <= upper)
    # 2 mm voxels: no two points closer than a voxel's diagonal apart in the same voxel.
    keys = np.floor(cloud / 0.002).astype(int)
    assert len(np.unique(keys, axis=0)) == len(cloud)


def test_single_view_uses_the_last_or_the_most_downward_view():
    obs, _ = _observation(tilt_last=True)
    assert list(make_reconstructor("rgbd-single").reconstruct(obs).depth_maps()) == [2]
    top = make_reconstructor("rgbd-single", view="top-down").reconstruct(obs)
    assert list(top.depth_maps()) in ([0], [1])  # both straight down; the tilted one is not
    assert list(make_reconstructor("rgbd-fused").reconstruct(obs).depth_maps()) == [0, 1, 2]


def test_invalid_pixels_give_no_points_and_the_cap_holds():
    obs, _ = _observation()
    obs["sensor_depth"][:, : H // 2] = 0.0
    rec = make_reconstructor("rgbd-single", config=PointCloudConfig(max_points=300))
    cloud = rec.reconstruct(obs).point_cloud(WORKSPACE)
    assert len(cloud) == 300
    # The upper image half looks along world +y (image y is world -y): no point has y > 0.
    assert np.all(cloud[:, 1] < 0.0 + 0.005)


def test_a_clean_up_field_given_by_name_replaces_the_default_and_keeps_the_rest():
    """`--reconstructor-option seed=1` reaches the cloud's clean-up: another subset beyond the
    cap, the oracle still without outlier removal."""
    obs, depth = _observation()
    oracle = make_reconstructor("gt-depth", seed=1, max_points=300)
    assert (oracle.config.seed, oracle.config.max_points) == (1, 300)
    assert oracle.config.outlier_neighbours == 0
    default = make_reconstructor("gt-depth", max_points=300)
    obs = {**obs, "gt_depth": depth}
    one = oracle.reconstruct(obs).point_cloud(WORKSPACE)
    zero = default.reconstruct(obs).point_cloud(WORKSPACE)
    assert len(one) == len(zero) == 300 and not np.array_equal(one, zero)
    fused = make_reconstructor("rgbd-fused", config=PointCloudConfig(voxel_size_m=0.004), seed=2)
    assert (fused.config.voxel_size_m, fused.config.seed) == (0.004, 2)
    with pytest.raises(ValueError, match="PointCloudConfig has no field 'sed'"):
        make_reconstructor("rgbd-single", sed=1)


def test_gt_oracle_needs_gt_depth_and_is_marked_as_ground_truth():
    obs, depth = _observation()
    oracle = make_reconstructor("gt-depth")
    assert oracle.uses_ground_truth
    assert not make_reconstructor("rgbd-fused").uses_ground_truth
    with pytest.raises(ValueError, match="ground truth"):
        oracle.reconstruct(obs)
    rec = oracle.reconstruct({**obs, "gt_depth": depth})
    assert depth_maps_rmse(rec.depth_maps(), depth, obs["cam2world_cv"], K, WORKSPACE) == 0.0


def test_depth_rmse_of_an_offset_and_of_holes():
    obs, depth = _observation()
    obs["sensor_depth"] = depth + 0.01
    rec = make_reconstructor("rgbd-fused").reconstruct(obs)
    rmse = depth_maps_rmse(rec.depth_maps(2), depth, obs["cam2world_cv"], K, WORKSPACE, stride=2)
    assert rmse == pytest.approx(0.01, abs=1e-6)
    # A pixel with no estimate counts as a 0.1 m error.
    obs["sensor_depth"] = np.zeros_like(depth)
    rec = make_reconstructor("rgbd-fused").reconstruct(obs)
    rmse = depth_maps_rmse(rec.depth_maps(), depth, obs["cam2world_cv"], K, WORKSPACE)
    assert rmse == pytest.approx(0.1)
    assert len(rec.point_cloud(WORKSPACE)) == 0
