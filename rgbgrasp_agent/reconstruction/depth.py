"""Depth-map reconstructions: the RGB-D baselines (simulated sensor depth of one view, or of all
the trajectory's views fused) and the ground-truth-depth oracle that bounds every method.

Each keeps the depth maps it used; its point cloud is their back-projection into the world frame
(OpenCV cameras, z-depth in metres, 0 = invalid) after the shared clean-up.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from rgbgrasp_agent.reconstruction.base import check_views
from rgbgrasp_task.options import replace_nested
from rgbgrasp_task.point_cloud import PointCloudConfig, clean_point_cloud, fuse_depth_maps
from rgbgrasp_task.workspace import WorkspaceLike


@dataclass
class DepthMapReconstruction:
    """A reconstruction made of z-depth maps at some of the observation's views."""

    depth: dict[int, np.ndarray]
    """{view index: (H, W) float32 z-depth in metres, 0 = invalid}."""
    cam2world_cv: np.ndarray
    """(V, 4, 4) OpenCV camera-to-world poses of all the observation's views."""
    intrinsic_cv: np.ndarray
    """(3, 3) pinhole intrinsics, pixels."""
    config: PointCloudConfig = field(default_factory=PointCloudConfig)
    """Clean-up of the back-projected cloud."""

    @property
    def image_size(self) -> tuple[int, int]:
        """(H, W) of the views, pixels."""
        if not self.depth:
            raise ValueError("this DepthMapReconstruction holds no depth map")
        first = next(iter(self.depth.values()))
        return int(first.shape[0]), int(first.shape[1])

    def point_cloud(self, workspace: WorkspaceLike) -> np.ndarray:
        points = fuse_depth_maps(self.depth, self.cam2world_cv, self.intrinsic_cv)
        return clean_point_cloud(points, workspace, self.config)

    def depth_maps(self, stride: int = 1) -> dict[int, np.ndarray]:
        return {i: d[::stride, ::stride] for i, d in self.depth.items()}


def _view_index(poses: np.ndarray, view: int | Literal["last", "top-down"]) -> int:
    """Index of the chosen view: the last captured, the one looking most straight down, or given."""
    if view == "last":
        return len(poses) - 1
    if view == "top-down":
        # The OpenCV optical axis is the camera's z column; straight down is world -z.
        return int(np.argmin(poses[:, 2, 2]))
    index = int(view)
    if not -len(poses) <= index < len(poses):
        raise ValueError(f"view {index} does not exist: the observation has {len(poses)} views")
    return index % len(poses)


class SensorDepthReconstructor:
    """Simulated RGB-D sensor depth (`obs["sensor_depth"]`, the D415 of the environment).

    Args:
        mode: "single" uses one view's depth (`view`); "fused" fuses every view's depth in the
            world frame (the `rgbd-single` and `rgbd-fused` baselines).
        view: for "single", "last" (the end of the trajectory), "top-down" (the view whose
            optical axis is closest to straight down) or an index.
        config: clean-up of the cloud.
        **config_fields: fields of `config` replaced (`max_points=80000`, `seed=1`; the
            command line's `--reconstructor-option seed=1`).
    """

    uses_ground_truth = False

    def __init__(
        self,
        mode: Literal["single", "fused"] = "fused",
        view: int | Literal["last", "top-down"] = "last",
        config: PointCloudConfig | None = None,
        **config_fields: Any,
    ) -> None:
        if mode not in ("single", "fused"):
            raise ValueError(f"mode must be 'single' or 'fused', got {mode!r}")
        self.mode, self.view = mode, view
        self.config = replace_nested(config or PointCloudConfig(), config_fields)

    def reconstruct(self, obs: Mapping[str, np.ndarray]) -> DepthMapReconstruction:
        poses, k, depth = _views_and_depth(
            obs,
            "sensor_depth",
            "the observation has no 'sensor_depth': make the environment with "
            "sensor_depth=True for the RGB-D baselines",
        )
        indices = range(len(poses)) if self.mode == "fused" else [_view_index(poses, self.view)]
        return DepthMapReconstruction(
            {i: depth[i].copy() for i in indices}, poses.copy(), k.copy(), self.config
        )


class GroundTruthDepthReconstructor:
    """ORACLE: the scene's true depth of every view (the `gt-depth` ceiling of the benchmark).

    It reads `obs["gt_depth"]` (V, H, W) float32 metres, which the environment never puts in the
    observation: it is ground truth from `info["gt_depth"]`, and
    `rgbgrasp_agent.policy.GraspingAgent` copies it into the observation for this reconstructor
    only (`uses_ground_truth = True`). No real robot has it; its results bound what perception
    can give, they are not a method.

    The default clean-up keeps every point (no outlier removal), as the grasping ceiling
    benchmark (`benchmarks/studies/grasp_ceiling.py`) does; `**config_fields` replace fields of
    it (`seed=1`: another subset of the points beyond `max_points`).
    """

    uses_ground_truth = True

    def __init__(self, config: PointCloudConfig | None = None, **config_fields: Any) -> None:
        default = PointCloudConfig(outlier_neighbours=0)
        self.config = replace_nested(config or default, config_fields)

    def reconstruct(self, obs: Mapping[str, np.ndarray]) -> DepthMapReconstruction:
        poses, k, depth = _views_and_depth(
            obs,
            "gt_depth",
            "the gt-depth oracle needs ground truth: pass the environment's info to "
            "GraspingAgent.act(obs, info) so it can add info['gt_depth']",
        )
        return DepthMapReconstruction(
            {i: depth[i].copy() for i in range(len(poses))}, poses.copy(), k.copy(), self.config
        )


def _views_and_depth(
    obs: Mapping[str, np.ndarray], key: str, missing: str
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Checked poses (V, 4, 4), K (3, 3) and the (V, H, W) float32 depth maps under `key`;
    `missing` is the error message when the observation lacks them."""
    poses, k, h, w = check_views(obs)
    if key not in obs:
        raise ValueError(missing)
    depth = np.asarray(obs[key], dtype=np.float32)
    if depth.shape != (len(poses), h, w):
        raise ValueError(f"{key} must be {(len(poses), h, w)}, got {depth.shape}")
    return poses, k, depth


def single_view_sensor_depth(
    workspace: WorkspaceLike = None, **kwargs: Any
) -> SensorDepthReconstructor:
    """The `rgbd-single` reconstructor (the workspace is not needed for depth maps)."""
    return SensorDepthReconstructor(mode="single", **kwargs)


def fused_sensor_depth(workspace: WorkspaceLike = None, **kwargs: Any) -> SensorDepthReconstructor:
    """The `rgbd-fused` reconstructor (the workspace is not needed for depth maps)."""
    return SensorDepthReconstructor(mode="fused", **kwargs)


def ground_truth_depth(
    workspace: WorkspaceLike = None, **kwargs: Any
) -> GroundTruthDepthReconstructor:
    """The `gt-depth` ORACLE reconstructor (the workspace is not needed for depth maps)."""
    return GroundTruthDepthReconstructor(**kwargs)
