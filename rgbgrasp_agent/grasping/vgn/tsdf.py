"""The TSDF that VGN's network reads, integrated from z-depth maps and OpenCV cameras, numpy only.

VGN builds its input with Open3D's `UniformTSDFVolume` and reads it back as a grid (ethz-asl/vgn,
`src/vgn/perception.py`); this module reproduces that volume without Open3D:

- The volume is a cube of `size` metres (0.30) split into `resolution`^3 voxels (40^3, voxel
  size 7.5 mm), its axes along the world's, its lower corner at `VoxelVolume.origin`. Voxel
  (i, j, k) (array index [i, j, k] = x, y, z) samples the point `origin + (index + 0.5) *
  voxel_size`.
- Each view updates every voxel that lies in front of its camera and projects onto a pixel with
  a valid depth (> 0 and at most `max_depth` m; pixel = the projection rounded to the nearest
  one): the signed distance along the pixel's ray, `(depth - z_cam) * |ray| / z`, positive in
  front of the surface, is divided by the truncation distance (4 voxels, 3 cm) and capped at 1;
  voxels more than one truncation distance behind the surface are left alone. A voxel's value
  is the mean of its updates over the views.
- The grid holds `(tsdf + 1) / 2` in [0.01, 0.99] for updated voxels with |tsdf| < 0.98, and 0
  everywhere else: unobserved voxels, voxels deep behind a surface and free space farther than
  0.98 truncation distances in front of one all read 0. Values > 0.5 lie in front of a surface
  (free side), values < 0.5 behind it; the surface is the 0.5 crossing.

Where the volume sits: VGN's simulator puts the table 5 cm above the volume's floor (the task
frame's z = 0 is `finger_depth` below the table: `ClutterRemovalSim.place_table` in
`src/vgn/simulation.py`; its real-robot task frame is 6 cm below the table tag), and the network
learned from such volumes; so `VoxelVolume.for_workspace` centres the cube over the workspace's
table area and puts its floor `table_offset` (0.05 m) below the table top.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from rgbgrasp_task.workspace import Workspace, WorkspaceLike

VGN_VOLUME_SIZE = 0.30
"""Edge of VGN's volume, metres (6 finger depths of 5 cm); the published weights assume it."""
VGN_RESOLUTION = 40
"""Voxels along each edge of VGN's volume."""
VGN_TABLE_OFFSET = 0.05
"""Height of the table above the floor of VGN's volume in its simulator, metres."""


@dataclass(frozen=True)
class VoxelVolume:
    """Where a TSDF volume sits in the world frame (z up, metres): an axis-aligned cube."""

    origin: tuple[float, float, float]
    """World position of the cube's lower corner (the outer corner of voxel (0, 0, 0))."""
    size: float = VGN_VOLUME_SIZE
    """Edge length of the cube."""
    resolution: int = VGN_RESOLUTION
    """Voxels along each edge."""

    def __post_init__(self) -> None:
        origin = np.asarray(self.origin, dtype=float).reshape(-1)
        if origin.shape != (3,) or not np.all(np.isfinite(origin)):
            raise ValueError(f"volume origin must be 3 finite numbers, got {self.origin}")
        if not (np.isfinite(self.size) and self.size > 0 and int(self.resolution) >= 1):
            raise ValueError(
                f"need size > 0 and resolution >= 1, got {self.size}, {self.resolution}"
            )
        object.__setattr__(self, "origin", tuple(float(v) for v in origin))
        object.__setattr__(self, "size", float(self.size))
        object.__setattr__(self, "resolution", int(self.resolution))

    @classmethod
    def for_workspace(
        cls,
        workspace: WorkspaceLike,
        size: float = VGN_VOLUME_SIZE,
        resolution: int = VGN_RESOLUTION,
        table_offset: float = VGN_TABLE_OFFSET,
    ) -> VoxelVolume:
        """The cube centred in x and y over the workspace's table area, its floor
        `table_offset` metres below the table top (the workspace's lower z), as in VGN."""
        ws = Workspace.coerce(workspace)
        centre = ws.table_center
        origin = (centre[0] - size / 2, centre[1] - size / 2, centre[2] - table_offset)
        return cls(origin, size, resolution)

    @property
    def voxel_size(self) -> float:
        """Edge of one voxel, metres."""
        return self.size / self.resolution

    def voxel_centers(self) -> np.ndarray:
        """(R, R, R, 3) world positions of the voxels' sample points (their centres)."""
        axis = (np.arange(self.resolution) + 0.5) * self.voxel_size
        grid = np.stack(np.meshgrid(axis, axis, axis, indexing="ij"), axis=-1)
        return grid + np.asarray(self.origin)


def _views(
    depth_maps: Mapping[int, np.ndarray] | Sequence[np.ndarray] | np.ndarray,
    cam2world_cv: np.ndarray,
) -> list[tuple[np.ndarray, np.ndarray]]:
    """(depth map, T_world_cam) pairs: a mapping is keyed by view index into `cam2world_cv`, a
    sequence is aligned with it."""
    poses = np.asarray(cam2world_cv, dtype=float).reshape(-1, 4, 4)
    items = depth_maps.items() if isinstance(depth_maps, Mapping) else enumerate(depth_maps)
    pairs = []
    for view, depth in items:
        if not 0 <= int(view) < len(poses):
            raise ValueError(f"depth map of view {view} has no camera: {len(poses)} poses given")
        depth = np.asarray(depth)
        if depth.ndim != 2:
            raise ValueError(f"depth map of view {view} must be (h, w), got {depth.shape}")
        pairs.append((depth, poses[int(view)]))
    return pairs


def integrate_tsdf(
    depth_maps: Mapping[int, np.ndarray] | Sequence[np.ndarray] | np.ndarray,
    cam2world_cv: np.ndarray,
    K: np.ndarray,
    workspace: WorkspaceLike | VoxelVolume,
    resolution: int = VGN_RESOLUTION,
    truncation_voxels: float = 4.0,
    *,
    max_depth: float = 2.0,
) -> np.ndarray:
    """The (R, R, R) float32 TSDF grid, in VGN's convention (module docstring), of depth maps.

    Args:
        depth_maps: `{view index: (h, w) z-depth (m)}` (what `SceneEstimate.depth_maps(stride)`
            gives) or a sequence of (h, w) maps aligned with `cam2world_cv`; 0, NaN and
            infinity mark pixels without depth.
        cam2world_cv: (V, 4, 4) OpenCV camera-to-world poses `T_world_cam`.
        K: (3, 3) intrinsics of the depth maps, pixels (`SceneEstimate.intrinsics(stride)`).
        workspace: the workspace, for `VoxelVolume.for_workspace` (VGN's 0.30 m cube, its floor
            5 cm below the table), or a `VoxelVolume` to place the cube yourself.
        resolution: voxels along each edge, when `workspace` is a workspace.
        truncation_voxels: truncation distance, in voxels (VGN: 4).
        max_depth: depths beyond this (m) are ignored, as VGN's Open3D call does (2 m).
    """
    volume = (
        workspace
        if isinstance(workspace, VoxelVolume)
        else VoxelVolume.for_workspace(workspace, resolution=resolution)
    )
    K = np.asarray(K, dtype=float)
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    truncation = truncation_voxels * volume.voxel_size
    centers = volume.voxel_centers().reshape(-1, 3)  # (R^3, 3) world
    tsdf_sum = np.zeros(len(centers))
    weight = np.zeros(len(centers))
    for depth, T_world_cam in _views(depth_maps, cam2world_cv):
        h, w = depth.shape
        depth = np.nan_to_num(depth.astype(np.float64), nan=0.0, posinf=0.0, neginf=0.0)
        depth[depth > max_depth] = 0.0
        T_cam_world = np.linalg.inv(T_world_cam)
        p = centers @ T_cam_world[:3, :3].T + T_cam_world[:3, 3]  # (R^3, 3) camera frame
        z = p[:, 2]
        front = z > 0
        u_f = np.full_like(z, -1.0)
        v_f = np.full_like(z, -1.0)
        u_f[front] = p[front, 0] * fx / z[front] + cx + 0.5
        v_f[front] = p[front, 1] * fy / z[front] + cy + 0.5
        # Open3D's bounds on the shifted coordinates; truncating them rounds to the nearest pixel.
        inside = front & (u_f >= 1e-4) & (u_f < w - 1e-4) & (v_f >= 1e-4) & (v_f < h - 1e-4)
        idx = np.flatnonzero(inside)
        u = u_f[idx].astype(np.int64)
        v = v_f[idx].astype(np.int64)
        d = depth[v, u]
        ray_length = np.sqrt(1.0 + ((u - cx) / fx) ** 2 + ((v - cy) / fy) ** 2)
        sdf = (d - z[idx]) * ray_length  # metres along the ray, > 0 in front of the surface
        update = (d > 0) & (sdf > -truncation)
        idx = idx[update]
        tsdf_sum[idx] += np.minimum(1.0, sdf[update] / truncation)
        weight[idx] += 1.0
    observed = weight > 0
    tsdf = np.zeros(len(centers))
    tsdf[observed] = tsdf_sum[observed] / weight[observed]
    keep = observed & (tsdf < 0.98) & (tsdf >= -0.98)
    grid = np.zeros(len(centers), dtype=np.float32)
    grid[keep] = (tsdf[keep] + 1.0) / 2.0
    r = volume.resolution
    return grid.reshape(r, r, r)
