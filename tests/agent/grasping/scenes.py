"""Scene estimates for the grasping tests: a cloud alone, without cameras or depth maps."""

from __future__ import annotations

import numpy as np

from rgbgrasp_agent.grasping.scene import PointCloud, SceneEstimate
from rgbgrasp_task.hand import PANDA_HAND


def scene_of(points: np.ndarray, workspace) -> SceneEstimate:
    """A scene estimate holding only the cloud `points` (no depth maps)."""
    return SceneEstimate(
        cam2world_cv=np.eye(4)[None],
        intrinsic_cv=np.eye(3),
        image_size=(1, 1),
        depth_maps=lambda stride: {},
        cloud=lambda: PointCloud(points),
        workspace=workspace,
        hand=PANDA_HAND,
    )
