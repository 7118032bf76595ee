"""Input views, the NeRF's bounding box and camera rays: the data every other nerf module takes.

A trajectory's views arrive from the environment as RGB images with camera-to-world poses in the
OpenCV convention (x right, y down, z forward) and one pinhole intrinsic matrix in pixels. Rays are
parametrised so that the ray parameter ``t`` *is* the camera z-depth (the camera-frame direction
has z = 1), which makes rendered depth z-depth without any conversion.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from rgbgrasp_task.workspace import Workspace, WorkspaceLike


@dataclass(frozen=True)
class Views:
    """A set of posed RGB views of one scene (what one trajectory of the wrist camera captures)."""

    rgb: np.ndarray
    """(V, H, W, 3) uint8 images."""
    cam2world_cv: np.ndarray
    """(V, 4, 4) camera-to-world poses, OpenCV camera convention, metres."""
    intrinsic_cv: np.ndarray
    """(3, 3) pinhole intrinsics in pixels, shared by all views."""

    def __post_init__(self) -> None:
        rgb = np.asarray(self.rgb)
        pose = np.asarray(self.cam2world_cv, dtype=np.float64)
        k = np.asarray(self.intrinsic_cv, dtype=np.float64)
        if rgb.ndim == 3:
            rgb = rgb[None]
        if pose.ndim == 2:
            pose = pose[None]
        if rgb.ndim != 4 or rgb.shape[-1] != 3:
            raise ValueError(f"Views.rgb must be (V, H, W, 3), got shape {rgb.shape}")
        if rgb.dtype != np.uint8:
            raise ValueError(f"Views.rgb must be uint8, got {rgb.dtype}")
        if rgb.shape[0] == 0 or rgb.shape[1] == 0 or rgb.shape[2] == 0:
            raise ValueError(f"Views.rgb is empty: shape {rgb.shape}")
        if pose.shape != (rgb.shape[0], 4, 4):
            raise ValueError(
                f"Views.cam2world_cv must be ({rgb.shape[0]}, 4, 4) to match rgb, got {pose.shape}"
            )
        if k.shape != (3, 3):
            raise ValueError(f"Views.intrinsic_cv must be (3, 3), got {k.shape}")
        if not np.all(np.isfinite(pose)) or not np.all(np.isfinite(k)):
            raise ValueError("Views.cam2world_cv / intrinsic_cv contain NaN or inf")
        if k[0, 0] <= 0 or k[1, 1] <= 0:
            raise ValueError(
                f"Views.intrinsic_cv has non-positive focal lengths: {k[0, 0]}, {k[1, 1]}"
            )
        rot = pose[:, :3, :3]
        if not np.allclose(rot @ np.swapaxes(rot, 1, 2), np.eye(3), atol=1e-4):
            raise ValueError("Views.cam2world_cv rotations are not orthonormal")
        object.__setattr__(self, "rgb", rgb)
        object.__setattr__(self, "cam2world_cv", pose)
        object.__setattr__(self, "intrinsic_cv", k)

    @property
    def num_views(self) -> int:
        return int(self.rgb.shape[0])

    @property
    def height(self) -> int:
        return int(self.rgb.shape[1])

    @property
    def width(self) -> int:
        return int(self.rgb.shape[2])

    def subset(self, index: Any) -> Views:
        """The views selected by `index` (an int, slice or index array)."""
        idx = np.atleast_1d(np.arange(self.num_views)[index])
        return Views(self.rgb[idx], self.cam2world_cv[idx], self.intrinsic_cv)

    @staticmethod
    def from_obs(obs: dict) -> Views:
        """Views from an observation dict with keys ``rgb``, ``cam2world_cv``, ``intrinsic_cv``."""
        return Views(obs["rgb"], obs["cam2world_cv"], obs["intrinsic_cv"])


@dataclass(frozen=True)
class Box:
    """Axis-aligned bounding box of the NeRF in the world frame, metres."""

    lower: np.ndarray
    """(3,) lower corner."""
    upper: np.ndarray
    """(3,) upper corner."""
    ground_z: float | None = None
    """Height of the table top (m) if the scene stands on one; the background model extends it
    beyond the box as a textured plane (None: plain learned background colour)."""

    def __post_init__(self) -> None:
        lo = np.asarray(self.lower, dtype=np.float64).reshape(3)
        hi = np.asarray(self.upper, dtype=np.float64).reshape(3)
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(hi > lo)):
            raise ValueError(f"Box needs finite lower < upper, got {lo} and {hi}")
        if self.ground_z is not None and not lo[2] <= self.ground_z <= hi[2]:
            raise ValueError(f"Box.ground_z={self.ground_z} lies outside the box's z range")
        object.__setattr__(self, "lower", lo)
        object.__setattr__(self, "upper", hi)

    @property
    def size(self) -> np.ndarray:
        return self.upper - self.lower

    @property
    def scale(self) -> float:
        """Largest edge in metres: one unit of the normalised [0, 1]^3 frame."""
        return float(self.size.max())

    @staticmethod
    def around(workspace: WorkspaceLike, margin: float = 0.03, below: float = 0.02) -> Box:
        """The box for a tabletop workspace (a `Workspace`, or anything `Workspace.coerce` takes).

        It grows the workspace by `margin` metres sideways and on top, and adds `below` metres
        under the table top so the table surface lies inside the box, not on its face.
        """
        ws = Workspace.coerce(workspace)
        lo = np.asarray(ws.lower, dtype=np.float64) - margin
        hi = ws.upper + margin
        table_z = float(ws.lower[2])
        lo[2] = table_z - below
        return Box(lo, hi, table_z)

    def normalize(self, x: torch.Tensor) -> torch.Tensor:
        """World points (..., 3) to the box frame where the box spans [0, 1] on its largest edge."""
        lo = torch.as_tensor(self.lower, dtype=x.dtype, device=x.device)
        return (x - lo) / self.scale


def camera_rays(
    cam2world_cv: torch.Tensor, intrinsic_cv: torch.Tensor, u: torch.Tensor, v: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Rays through pixel coordinates (u, v) (OpenCV: pixel (i, j) has its centre at u=j, v=i).

    cam2world_cv: (N, 4, 4) or (4, 4); intrinsic_cv: (3, 3); u, v: (N,) float pixel coordinates.
    Returns origins (N, 3) and directions (N, 3) whose camera-frame z component is 1, so a point at
    parameter t along the ray lies at camera z-depth t.
    """
    fx, fy = intrinsic_cv[0, 0], intrinsic_cv[1, 1]
    cx, cy = intrinsic_cv[0, 2], intrinsic_cv[1, 2]
    d_cam = torch.stack([(u - cx) / fx, (v - cy) / fy, torch.ones_like(u)], dim=-1)  # (N, 3)
    if cam2world_cv.ndim == 2:
        cam2world_cv = cam2world_cv.expand(u.shape[0], 4, 4)
    rot = cam2world_cv[:, :3, :3]  # (N, 3, 3)
    dirs = torch.einsum("nij,nj->ni", rot, d_cam)
    origins = cam2world_cv[:, :3, 3]
    return origins, dirs


def ends_on_ground(origins: torch.Tensor, dirs: torch.Tensor, box: Box) -> torch.Tensor:
    """Bool (N,): the ray meets the ground plane (``box.ground_z``) inside the box's footprint.

    Such a ray must stop inside the box (the table is opaque), so its rendered depth is the real
    surface's; a ray that leaves through a side sees things beyond the box, which the field cannot
    hold, and its rendered depth is clamped at the exit. All rays count when the box has no ground.
    """
    if box.ground_z is None:
        return torch.ones(origins.shape[0], dtype=torch.bool, device=origins.device)
    dz = dirs[:, 2]
    safe_dz = torch.where(dz.abs() > 1e-9, dz, torch.full_like(dz, -1e-9))
    t = (box.ground_z - origins[:, 2]) / safe_dz
    xy = origins[:, :2] + t[:, None] * dirs[:, :2]
    lo = torch.as_tensor(box.lower[:2], dtype=origins.dtype, device=origins.device)
    hi = torch.as_tensor(box.upper[:2], dtype=origins.dtype, device=origins.device)
    return (dz < 0) & (t > 0) & torch.all((xy >= lo) & (xy <= hi), dim=-1)


def intersect_box(
    origins: torch.Tensor, dirs: torch.Tensor, box: Box, min_near: float = 1e-3
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Slab intersection of rays (N, 3) with the box: near (N,), far (N,), hit mask (N,)."""
    lo = torch.as_tensor(box.lower, dtype=origins.dtype, device=origins.device)
    hi = torch.as_tensor(box.upper, dtype=origins.dtype, device=origins.device)
    safe = torch.where(dirs.abs() < 1e-12, torch.full_like(dirs, 1e-12), dirs)
    inv = 1.0 / safe
    t0 = (lo - origins) * inv
    t1 = (hi - origins) * inv
    near = torch.minimum(t0, t1).amax(dim=-1).clamp_min(min_near)
    far = torch.maximum(t0, t1).amin(dim=-1)
    hit = far > near + 1e-6
    far = torch.where(hit, far, near + 1e-6)
    return near, far, hit
