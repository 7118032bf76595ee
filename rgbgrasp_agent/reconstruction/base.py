"""What a reconstructor is: the `Reconstructor` and `Reconstruction` protocols, and the one
point-cloud clean-up (crop, voxel thinning, outlier removal, point cap) every method shares.

A reconstructor turns one observation of the clutter-removal environment (the wrist camera's
views: `rgb` (V, H, W, 3) uint8, `cam2world_cv` (V, 4, 4) OpenCV camera-to-world poses `T_world_cam`
in metres, `intrinsic_cv` (3, 3) pixels, optionally `sensor_depth` (V, H, W) float32 z-depth in
metres with 0 = invalid) into a `Reconstruction`: a world-frame point cloud for the grasp
detector, and depth maps at the observation's views for the depth RMSE metric.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from rgbgrasp_agent.grasping import workspace_bounds
from rgbgrasp_agent.grasping.point_cloud import voxel_downsample
from rgbgrasp_agent.nerf.pointcloud import backproject, crop, remove_outliers


@dataclass(frozen=True)
class Bounds:
    """An axis-aligned box in the world frame, metres (what `nerf.pointcloud.crop` expects)."""

    lower: np.ndarray
    """(3,) lower corner; its z is the table top."""
    upper: np.ndarray
    """(3,) upper corner."""

    @staticmethod
    def of(workspace: Any) -> Bounds:
        """Bounds of anything with `.lower`/`.upper` or of a `(lower, upper)` pair."""
        lower, upper = workspace_bounds(workspace)
        return Bounds(lower, upper)


@dataclass(frozen=True)
class PointCloudConfig:
    """How a reconstruction's raw surface points become the detector's cloud."""

    crop_margin_m: float = 0.05
    """Keep points inside the workspace grown by this much (the table top at z = 0 stays in:
    the detector needs it to reject grasps that collide with the table). Objects of a pile
    overhang the workspace's edges by up to ~5 cm; the detector takes those points as
    obstacles only."""
    voxel_size_m: float = 0.002
    """Edge of the thinning voxels; fused views stack points where they overlap."""
    outlier_neighbours: int = 8
    """Statistical outlier removal over this many nearest neighbours; 0 turns it off."""
    outlier_std: float = 3.0
    """Drop points whose mean neighbour distance exceeds the cloud's mean + this many stds."""
    max_points: int = 50_000
    """Cap on the cloud's size (a seeded random subset beyond it); the detector's cost grows
    with it."""
    seed: int = 0
    """Seed of the subset drawn when the cloud exceeds `max_points`."""


def clean_point_cloud(points: np.ndarray, workspace: Any, config: PointCloudConfig) -> np.ndarray:
    """Crop to the workspace, voxel-thin, remove outliers, cap: (N, 3) -> (M, 3) float64, world."""
    bounds = Bounds.of(workspace)
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    pts = pts[np.isfinite(pts).all(axis=1)]
    pts = crop(pts, bounds, margin=config.crop_margin_m)
    if len(pts) == 0:
        return pts
    pts, _ = voxel_downsample(pts, config.voxel_size_m)
    if config.outlier_neighbours > 0:
        pts = remove_outliers(pts, config.outlier_neighbours, config.outlier_std)
    return cap_points(pts, config)


def cap_points(points: np.ndarray, config: PointCloudConfig) -> np.ndarray:
    """At most `config.max_points` of `points`: a seeded random subset, in the original order."""
    if len(points) <= config.max_points:
        return points
    rng = np.random.default_rng(config.seed)
    return points[np.sort(rng.choice(len(points), config.max_points, replace=False))]


def fuse_depth_maps(
    depth: Mapping[int, np.ndarray], cam2world_cv: np.ndarray, intrinsic_cv: np.ndarray
) -> np.ndarray:
    """World points (N, 3) of the valid pixels of z-depth maps {view index: (H, W) metres}."""
    clouds = [backproject(d, cam2world_cv[i], intrinsic_cv) for i, d in depth.items()]
    return np.concatenate(clouds) if clouds else np.zeros((0, 3))


@runtime_checkable
class Reconstruction(Protocol):
    """The scene geometry a reconstructor recovered from one observation."""

    def point_cloud(self, workspace: Any) -> np.ndarray:
        """(N, 3) world-frame surface points, metres: cropped to `workspace` (anything with
        `.lower`/`.upper`, or a pair), outliers removed, voxel-thinned; may be empty."""
        ...

    def depth_maps(self, stride: int = 1) -> dict[int, np.ndarray]:
        """{view index: (ceil(H / stride), ceil(W / stride)) float32 z-depth in metres} at the
        pixels (stride * i, stride * j) of the observation's views that this reconstruction
        estimates depth for (0 = no estimate). The depth RMSE is computed over these views."""
        ...


@runtime_checkable
class Reconstructor(Protocol):
    """Observation in, `Reconstruction` out."""

    uses_ground_truth: bool
    """True only for oracles that read ground truth (`gt_depth`) from the observation dict;
    a policy must add ground truth to the observation for these and for no other."""

    def reconstruct(self, obs: Mapping[str, np.ndarray]) -> Reconstruction:
        """Reconstruct the scene seen by `obs` (the environment's observation dict)."""
        ...


def check_views(obs: Mapping[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray, int, int]:
    """`(cam2world_cv (V, 4, 4), intrinsic_cv (3, 3), H, W)` of an observation, or ValueError."""
    for key in ("rgb", "cam2world_cv", "intrinsic_cv"):
        if key not in obs:
            raise ValueError(f"the observation has no {key!r}; keys: {sorted(obs)}")
    rgb = np.asarray(obs["rgb"])
    poses = np.asarray(obs["cam2world_cv"], dtype=np.float64)
    k = np.asarray(obs["intrinsic_cv"], dtype=np.float64)
    if rgb.ndim != 4 or poses.shape != (rgb.shape[0], 4, 4) or k.shape != (3, 3):
        raise ValueError(
            f"expected rgb (V, H, W, 3), cam2world_cv (V, 4, 4), intrinsic_cv (3, 3); got "
            f"{rgb.shape}, {poses.shape}, {k.shape}"
        )
    return poses, k, int(rgb.shape[1]), int(rgb.shape[2])
