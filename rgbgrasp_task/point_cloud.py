"""Point-cloud operations, torch-free, used by the agent, the NeRF and the benchmarks alike:
crop to the workspace, voxel thinning, outlier removal, normals, the point cap, and the one
clean-up (`clean_point_cloud`) that turns any reconstruction's raw surface points into a grasp
detector's cloud.

All arrays are world-frame positions in metres. The operations are vectorised over the whole
cloud (scipy's cKDTree for neighbours, batched 3x3 eigen-decompositions for normals).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from rgbgrasp_task.frames import backproject
from rgbgrasp_task.workspace import Workspace, WorkspaceLike


def voxel_downsample(
    points: np.ndarray, voxel_size: float, normals: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray | None]:
    """One point per occupied voxel of edge `voxel_size` metres: the mean of the points in it.

    Normals, when given, are averaged the same way and renormalised (their signs are aligned
    to the voxel's first normal first, so opposite estimates do not cancel).
    """
    if voxel_size <= 0.0 or len(points) == 0:
        return points, normals
    keys = np.floor(points / voxel_size).astype(np.int64)
    keys -= keys.min(axis=0)
    dims = keys.max(axis=0) + 1
    flat = (keys[:, 0] * dims[1] + keys[:, 1]) * dims[2] + keys[:, 2]
    _, first, inverse = np.unique(flat, return_index=True, return_inverse=True)
    counts = np.bincount(inverse).astype(float)
    means = (
        np.stack([np.bincount(inverse, weights=points[:, i]) for i in range(3)], axis=1)
        / counts[:, None]
    )
    if normals is None:
        return means, None
    signs = np.sign(np.einsum("ij,ij->i", normals, normals[first][inverse]))
    signs[signs == 0.0] = 1.0
    aligned = normals * signs[:, None]
    summed = np.stack([np.bincount(inverse, weights=aligned[:, i]) for i in range(3)], axis=1)
    length = np.linalg.norm(summed, axis=1, keepdims=True)
    summed = np.where(length > 1e-12, summed / np.maximum(length, 1e-12), normals[first])
    return means, summed


def radius_inlier_mask(
    points: np.ndarray, radius: float, min_neighbors: int, tree: cKDTree | None = None
) -> np.ndarray:
    """Mask of points with at least `min_neighbors` others within `radius` metres.

    Removes the isolated floaters that NeRF clouds and stereo depth leave in free space.
    """
    tree = cKDTree(points) if tree is None else tree
    if min_neighbors <= 0:
        return np.ones(len(points), dtype=bool)
    # The k-th neighbour's distance decides it; cheaper than counting whole balls.
    dist, _ = tree.query(points, k=min_neighbors + 1, distance_upper_bound=radius)
    return np.isfinite(dist[:, -1])


def estimate_normals(
    points: np.ndarray,
    k: int = 16,
    tree: cKDTree | None = None,
    indices: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Unit normals by PCA over the `k` nearest neighbours, and a planarity in [0, 1] per point.

    With `indices`, only those points' normals are computed (neighbours still come from the
    whole cloud); the results are in the order of `indices`. Normals are oriented into the
    upper hemisphere (n_z >= 0), ties broken towards +x then +y: the cloud comes from cameras
    above the table, and the detector only uses a normal's line (antipodality) or its upward
    sign (approach against the surface). Planarity is 1 - 3 * smallest eigenvalue / trace:
    1 on a plane, 0 for an isotropic blob.
    """
    tree = cKDTree(points) if tree is None else tree
    query = points if indices is None else points[np.asarray(indices, dtype=int)]
    k = int(min(k, len(points)))
    if k < 3:
        normals = np.tile([0.0, 0.0, 1.0], (len(query), 1))
        return normals, np.zeros(len(query))
    _, neighbors = tree.query(query, k=k)
    local = points[neighbors]  # (N, k, 3)
    local = local - local.mean(axis=1, keepdims=True)
    covariance = np.einsum("nki,nkj->nij", local, local) / k
    eigenvalues, eigenvectors = np.linalg.eigh(covariance)
    normals = eigenvectors[:, :, 0]
    trace = eigenvalues.sum(axis=1)
    planarity = 1.0 - 3.0 * eigenvalues[:, 0] / np.maximum(trace, 1e-18)
    flip = (normals[:, 2] < -1e-9) | (
        (np.abs(normals[:, 2]) <= 1e-9)
        & ((normals[:, 0] < 0.0) | ((normals[:, 0] == 0.0) & (normals[:, 1] < 0.0)))
    )
    normals[flip] *= -1.0
    return normals, np.clip(planarity, 0.0, 1.0)


def crop(points: np.ndarray, workspace: WorkspaceLike, margin: float = 0.0) -> np.ndarray:
    """The (N, 3) points inside the workspace grown by `margin` metres."""
    ws = Workspace.coerce(workspace)
    lo = np.asarray(ws.lower, dtype=np.float64) - margin
    hi = ws.upper + margin
    return points[np.all((points >= lo) & (points <= hi), axis=-1)]


def remove_outliers(points: np.ndarray, neighbours: int = 8, std_ratio: float = 2.0) -> np.ndarray:
    """Statistical outlier removal: drop points whose mean k-NN distance exceeds mean + r * std."""
    if len(points) <= neighbours:
        return points
    dist, _ = cKDTree(points).query(points, k=neighbours + 1)
    mean = dist[:, 1:].mean(-1)
    return points[mean <= mean.mean() + std_ratio * mean.std()]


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


def clean_point_cloud(
    points: np.ndarray, workspace: WorkspaceLike, config: PointCloudConfig
) -> np.ndarray:
    """Crop to the workspace, voxel-thin, remove outliers, cap: (N, 3) -> (M, 3) float64, world."""
    bounds = Workspace.coerce(workspace)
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
