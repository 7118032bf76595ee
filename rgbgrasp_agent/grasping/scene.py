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
        obstacles: `() -> PointCloud` of material the reconstruction is unsure of and that may
            lie in front of the cloud's surfaces (`NerfReconstruction.obstacle_points`), called
            on first access to `obstacle_cloud`; None where the reconstruction gives none.
        alternatives: `{name: () -> PointCloud}`, other readings of the same reconstruction
            (another depth per ray of the same NeRF: `NerfReconstructor(agreement_readouts=
            ...)`), each built on first access to `alternative(name).cloud`; a detector that
            wants the grasps the readings agree on asks for them (`grasping.agreement`).
        density: `(N, 3) world points -> (N,)` optical density of the reconstruction there,
            per metre (a ray through a length L of density d loses 1 - exp(-d L) of its light:
            `NerfReconstruction.density_per_m`), or None where the reconstruction is no field
            (a depth sensor, a point cloud). A detector reads it through `density` to check
            the volume a hand sweeps against the field itself (`grasping.field_check`).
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
        obstacles: Callable[[], PointCloud] | None = None,
        alternatives: Mapping[str, Callable[[], PointCloud]] | None = None,
        density: Callable[[np.ndarray], np.ndarray] | None = None,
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
        self._obstacles_factory = obstacles
        self._obstacles: PointCloud | None = None
        self._alternative_factories = dict(alternatives or {})
        self._alternatives: dict[str, PointCloud] = {}
        self._density = density
        self.true_surfaces = bool(true_surfaces)
        """Whether the cloud is the scene's true surfaces (ground truth), not an estimate."""
        self.cloud_seconds = 0.0
        """Seconds spent building the cloud and the obstacle cloud (0 while nobody asked)."""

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

    @property
    def obstacle_cloud(self) -> PointCloud | None:
        """Points the hand should keep clear of but never grasp (world frame, metres), or None
        where the reconstruction gives none; built on first access."""
        if self._obstacles is None and self._obstacles_factory is not None:
            start = time.perf_counter()
            self._obstacles = self._obstacles_factory()
            self.cloud_seconds += time.perf_counter() - start
        return self._obstacles

    @property
    def has_density(self) -> bool:
        """Whether the reconstruction gives its optical density at any point (`density`)."""
        return self._density is not None

    def density(self, points: np.ndarray) -> np.ndarray:
        """(N,) optical density per metre of the reconstruction at (N, 3) world points
        (metres); ValueError where the reconstruction gives none (`has_density`)."""
        if self._density is None:
            raise ValueError(
                "this scene's reconstruction gives no density (a depth sensor or a point "
                "cloud): only a field, such as the NeRF, does"
            )
        points = np.asarray(points, dtype=float).reshape(-1, 3)
        return np.asarray(self._density(points), dtype=float).reshape(len(points))

    @property
    def alternative_names(self) -> tuple[str, ...]:
        """The names of the other readings of this reconstruction (`alternative`), in order."""
        return tuple(self._alternative_factories)

    def alternative(self, name: str) -> SceneEstimate:
        """This scene with the cloud of the reading `name` (one of `alternative_names`) in place
        of its own: the same cameras, depth maps, workspace, hand, obstacle points and density.
        The seconds its cloud takes to build count in this scene's `cloud_seconds`."""
        if name not in self._alternative_factories:
            known = ", ".join(self.alternative_names) or "none"
            raise KeyError(f"this scene has no reading {name!r} (it has: {known})")

        def cloud() -> PointCloud:
            if name not in self._alternatives:
                start = time.perf_counter()
                self._alternatives[name] = self._alternative_factories[name]()
                self.cloud_seconds += time.perf_counter() - start
            return self._alternatives[name]

        def obstacles() -> PointCloud:
            obstacle_cloud = self.obstacle_cloud
            assert obstacle_cloud is not None
            return obstacle_cloud

        return SceneEstimate(
            cam2world_cv=self.cam2world_cv,
            intrinsic_cv=self.intrinsic_cv,
            image_size=self.image_size,
            depth_maps=self.depth_maps,
            cloud=cloud,
            workspace=self.workspace,
            hand=self.hand,
            rgb=self.rgb,
            obstacles=None if self._obstacles_factory is None else obstacles,
            density=self._density,
            true_surfaces=self.true_surfaces,
        )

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
