"""What a grasp detector is: the `GraspDetector` protocol, and the validation of a point cloud
handed to a detector that works on clouds.

A detector takes the `SceneEstimate` of one observation (`grasping.scene`: the cleaned cloud,
built lazily on first access; the depth maps it came from with their cameras; the workspace; the
hand that executes the grasps) and returns grasps ranked best first. The agent never imports the
environment package: everything here is in the world frame (z up, table top at the workspace's
lower z), metres.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from rgbgrasp_agent.grasping.scene import SceneEstimate
from rgbgrasp_task.grasp import Grasp


@runtime_checkable
class GraspDetector(Protocol):
    """Scene estimate in, ranked grasps out."""

    def detect(self, scene: SceneEstimate, *, seed: int | None = None) -> list[Grasp]:
        """Grasps on the scene, best first; an empty list when nothing is graspable.

        Args:
            scene: the observation's reconstruction: `scene.cloud` (built on first access, so
                a detector that reads only `scene.depth_maps(stride)` never pays for it),
                `scene.cam2world_cv`, `scene.intrinsics(stride)`, `scene.workspace`,
                `scene.hand`.
            seed: seeds any sampling; the same inputs and seed give the same grasps.
        """
        ...


def validate_point_cloud(
    points: np.ndarray, normals: np.ndarray | None = None, colors: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    """Check a detector's inputs and return them as float arrays, or raise a clear ValueError.

    An empty cloud or one with a NaN or an infinity is an error rather than "no grasp": either
    means the perception stage upstream failed, and hiding that would score it as a declutter
    decision. Crop or filter the cloud before detection if it may legitimately hold such points.
    """
    p = np.asarray(points)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"points must have shape (N, 3), got {p.shape}")
    if p.shape[0] == 0:
        raise ValueError("points is empty: the point cloud has no points to detect grasps on")
    p = p.astype(float, copy=False)
    finite = np.isfinite(p).all(axis=1)
    if not finite.all():
        raise ValueError(
            f"points holds {int((~finite).sum())} non-finite (NaN or inf) rows out of {len(p)}; "
            "drop invalid points (e.g. zero-depth pixels) before detection"
        )
    n = None
    if normals is not None:
        n = np.asarray(normals, dtype=float)
        if n.shape != p.shape:
            raise ValueError(f"normals must have the shape of points {p.shape}, got {n.shape}")
        if not np.isfinite(n).all():
            raise ValueError("normals holds non-finite values")
        length = np.linalg.norm(n, axis=1, keepdims=True)
        if np.any(length < 1e-9):
            raise ValueError("normals holds zero vectors")
        n = n / length
    c = None
    if colors is not None:
        c = np.asarray(colors)
        if c.shape != p.shape:
            raise ValueError(f"colors must have the shape of points {p.shape}, got {c.shape}")
    return p, n, c
