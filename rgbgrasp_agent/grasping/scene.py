"""What a grasp detector sees: the `SceneEstimate` of one observation.

A reconstructor recovers the scene's geometry as depth maps at the observation's cameras (and,
on demand, a cleaned point cloud); a detector takes whichever it needs. The cloud is built once,
on first access only, so a detector that works on the depth maps (a TSDF, as VGN) never pays
for it. Frames and units: world frame (z up, table top at the workspace's lower z), metres;
cameras are OpenCV camera-to-world poses `T_world_cam`; depth maps are z-depth in metres,
0 = no estimate.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from rgbgrasp_task.frames import strided_intrinsics
from rgbgrasp_task.hand import HandGeometry
from rgbgrasp_task.workspace import Workspace


@dataclass(frozen=True)
class PointCloud:
    """A world-frame point cloud, metres."""

    points: np.ndarray
    """(N, 3) positions, float64."""
    normals: np.ndarray | None = None
    """(N, 3) unit normals, or None where the reconstruction gives none."""
    colors: np.ndarray | None = None
    """(N, 3) colours (uint8 0-255 or float 0-1), or None."""

    def __len__(self) -> int:
        return len(self.points)


class SceneEstimate:
    """One observation's reconstructed scene, as a grasp detector receives it.

    Args:
        cam2world_cv: (V, 4, 4) OpenCV camera-to-world poses of the observation's views.
        intrinsic_cv: (3, 3) intrinsics of the full-size views, pixels, one K that every view
            shares; pixel (0, 0) is the centre of the top-left pixel (OpenCV's convention, not
            nerfstudio's 0.5).
        image_size: (H, W) of the full-size views, pixels.
        depth_maps: `stride -> {view index: (ceil(H / stride), ceil(W / stride)) float32 z-depth}`
            at the pixels (stride * i, stride * j); the views the reconstruction estimates,
            which may be some of them only (`rgbd-single`: the last). 0 = no estimate; NaN,
            infinite and negative values become 0 too (`depth_maps`).
        cloud: `() -> PointCloud`, the cleaned cloud in the workspace; called once, on the first
            access to `cloud`.
        workspace: where the clutter is and grasps may be.
        hand: the hand that executes the grasps.
        rgb: (V, H, W, 3) uint8 views, or None.
        true_surfaces: the cloud and depth maps are the scene's true surfaces (the ground-truth
            oracle, `gt-depth`), not an estimate of them; a detector may then trust
            millimetres an estimate does not have (the antipodal detector's thin walls:
            `AntipodalDetectorConfig.min_chord_estimated`).
    """

    def __init__(
        self,
        *,
        cam2world_cv: np.ndarray,
        intrinsic_cv: np.ndarray,
        image_size: tuple[int, int],
        depth_maps: Callable[[int], Mapping[int, np.ndarray]],
        cloud: Callable[[], PointCloud],
        workspace: Workspace,
        hand: HandGeometry,
        rgb: np.ndarray | None = None,
        true_surfaces: bool = False,
    ) -> None:
        self.cam2world_cv = np.asarray(cam2world_cv, dtype=float)
        self.intrinsic_cv = np.asarray(intrinsic_cv, dtype=float)
        self.image_size = (int(image_size[0]), int(image_size[1]))
        self.workspace = Workspace.coerce(workspace)
        self.hand = hand
        self.rgb = rgb
        self._depth_maps = depth_maps
        self._depth_cache: dict[int, dict[int, np.ndarray]] = {}
        self._cloud_factory = cloud
        self._cloud: PointCloud | None = None
        self.true_surfaces = bool(true_surfaces)
        """Whether the cloud is the scene's true surfaces (ground truth), not an estimate."""
        self.cloud_seconds = 0.0
        """Seconds spent building the cloud (0 while nobody asked)."""

    @property
    def cloud_built(self) -> bool:
        """Whether `cloud` has been built (a detector asked for it)."""
        return self._cloud is not None

    @property
    def cloud(self) -> PointCloud:
        """The cleaned world-frame cloud (cropped to the workspace grown by a margin, voxel-thinned,
        outliers removed, capped); built on first access."""
        if self._cloud is None:
            start = time.perf_counter()
            self._cloud = self._cloud_factory()
            self.cloud_seconds += time.perf_counter() - start
        return self._cloud

    def depth_maps(self, stride: int = 1) -> dict[int, np.ndarray]:
        """{view index: z-depth map (m)} at pixels (stride * i, stride * j) of the views the
        reconstruction estimates; cached per stride. 0 is "no estimate"; a NaN, infinite or
        negative value that a reconstruction gives is 0 here as well (the map copied, never
        changed in place), so a detector meets one marker of a missing pixel only."""
        if stride not in self._depth_cache:
            self._depth_cache[stride] = {
                view: _no_estimate_as_zero(depth)
                for view, depth in self._depth_maps(stride).items()
            }
        return self._depth_cache[stride]

    def intrinsics(self, stride: int = 1) -> np.ndarray:
        """(3, 3) intrinsics of the depth maps at `stride` (`depth_maps(stride)`)."""
        return strided_intrinsics(self.intrinsic_cv, stride)


def _no_estimate_as_zero(depth: np.ndarray) -> np.ndarray:
    """`depth` with its NaN, infinite and negative values set to 0 (a copy), or `depth` itself
    when it holds none."""
    depth = np.asarray(depth)
    if depth.dtype.kind != "f":
        return depth
    invalid = ~np.isfinite(depth) | (depth < 0)
    if not invalid.any():
        return depth
    return np.where(invalid, 0, depth).astype(depth.dtype)
