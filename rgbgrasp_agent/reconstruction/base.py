"""What a reconstructor is: the `Reconstructor` and `Reconstruction` protocols.

A reconstructor turns one observation of the clutter-removal environment (the wrist camera's
views: `rgb` (V, H, W, 3) uint8, `cam2world_cv` (V, 4, 4) OpenCV camera-to-world poses
`T_world_cam` in metres, `intrinsic_cv` (3, 3) pixels, optionally `sensor_depth` (V, H, W)
float32 z-depth in metres with 0 = invalid) into a `Reconstruction`: depth maps at the
observation's cameras (for depth-based detectors and the depth RMSE metric) and a world-frame
point cloud for cloud-based detectors, cleaned by `rgbgrasp_task.point_cloud.clean_point_cloud`
like every other method's. A reconstruction that could not be made (views without texture, say)
carries a non-empty `failure_reason`, which the agent answers with "no grasp" and that reason
(`rgbgrasp_agent.reconstruction.nerf.NoReconstruction`).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Protocol, runtime_checkable

import numpy as np

from rgbgrasp_task.workspace import WorkspaceLike


@runtime_checkable
class Reconstruction(Protocol):
    """The scene geometry a reconstructor recovered from one observation."""

    cam2world_cv: np.ndarray
    """(V, 4, 4) OpenCV camera-to-world poses of the observation's views, metres."""
    intrinsic_cv: np.ndarray
    """(3, 3) intrinsics of the full-size views, pixels."""
    image_size: tuple[int, int]
    """(H, W) of the full-size views, pixels."""

    def point_cloud(self, workspace: WorkspaceLike) -> np.ndarray:
        """(N, 3) world-frame surface points, metres: cropped to the workspace grown by a
        margin, voxel-thinned, outliers removed, capped; may be empty."""
        ...

    def depth_maps(self, stride: int = 1) -> dict[int, np.ndarray]:
        """{view index: (ceil(H / stride), ceil(W / stride)) float32 z-depth in metres} at the
        pixels (stride * i, stride * j) of the observation's views that this reconstruction
        estimates depth for (0 = no estimate)."""
        ...


@runtime_checkable
class Reconstructor(Protocol):
    """Observation in, `Reconstruction` out.

    A run directory records what each policy is made of (`rgbgrasp_task.config_record`): the
    reconstructor's class and every public attribute, recursively (arrays, tensors and long
    lists of numbers by a SHA-256), and a resume whose record differs is refused. Name the
    attributes that are state, not configuration (caches, counters), in a class attribute
    `record_excludes`, or define `config_record()`; the same holds for a `GraspDetector`.
    """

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
