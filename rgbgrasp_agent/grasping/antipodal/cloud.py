"""The object cloud the detector grasps: the input cropped to the workspace, split from the
table, thinned to voxels and cleared of floaters, with normals estimated only where asked.

World frame, metres. The table is the workspace's lower z; the points in a layer above it as
thick as the table points' noise (`table_layer`) are table, never object, and the lowest any
part of the hand may go (`floor_z`) is above that layer.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from rgbgrasp_agent.grasping.antipodal.config import AntipodalDetectorConfig
from rgbgrasp_task.point_cloud import estimate_normals, radius_inlier_mask, voxel_downsample


def table_layer(heights: np.ndarray, thinnest: float, thickest: float) -> float:
    """Thickness (m) of the layer above the table top that counts as table.

    `heights` are the cloud's heights above the table top (m). The table points' noise is
    estimated from those within `thickest` of the top (median absolute height, scaled to a
    standard deviation); the layer is 4 of those above `thinnest`, at most `thickest`. A cloud
    with too few points near the table gets the thickest layer."""
    near = np.abs(heights[np.abs(heights) < thickest])
    if len(near) < 50:
        return thickest
    sigma = 1.4826 * float(np.median(near))
    return float(np.clip(thinnest + 4.0 * sigma, thinnest, thickest))


class LazyNormals:
    """Normals of a cloud computed on first request, point by point, then cached.

    Only contacts and the neighbours of surviving finger contacts need normals, a fraction of
    a dense cloud.
    """

    def __init__(self, points: np.ndarray, tree: cKDTree, k: int, given: np.ndarray | None):
        self._points, self._tree, self._k = points, tree, k
        if given is not None:
            # Same orientation rule as the estimates: upper hemisphere (only the line matters).
            given = np.where(given[:, 2:3] < 0.0, -given, given)
        self._normals = given if given is not None else np.full(points.shape, np.nan)
        self._known = np.full(len(points), given is not None)

    def __call__(self, indices: np.ndarray) -> np.ndarray:
        """Normals (..., 3) of the points at `indices` (any shape)."""
        indices = np.asarray(indices)
        missing = np.unique(indices[~self._known[indices]])
        if len(missing):
            self._normals[missing], _ = estimate_normals(
                self._points, self._k, self._tree, indices=missing
            )
            self._known[missing] = True
        return self._normals[indices]


@dataclass(frozen=True)
class ObjectCloud:
    """The cleaned object points and what the cloud says about the table."""

    points: np.ndarray
    """(M, 3) object points (above the table layer, within the workspace grown by the crop
    margin), voxel-thinned, floaters dropped."""
    tree: cKDTree
    """Neighbour search over `points`."""
    normals: LazyNormals
    """Normals of `points` by index: the given ones, or PCA estimates on first request."""
    contact_pool: np.ndarray
    """Indices of the `points` inside the workspace itself: the only ones a contact may be."""
    table_points: np.ndarray
    """(T, 3) voxel-thinned table points; they only mark columns as seen."""
    floor_z: float
    """Lowest world z any corner of the hand may reach (table top + clearance or layer)."""


def object_cloud(
    points: np.ndarray,
    normals: np.ndarray | None,
    lower: np.ndarray,
    upper: np.ndarray,
    config: AntipodalDetectorConfig,
) -> ObjectCloud | None:
    """The object cloud of validated (N, 3) `points` in the workspace box `lower`..`upper`, or
    None when too few object points (or none inside the workspace) are left."""
    cfg = config
    table_z = lower[2]
    near = _within_crop(points, lower, upper, cfg.crop_margin)
    layer = table_layer(points[near, 2] - table_z, cfg.table_margin_min, cfg.table_margin)
    above = points[:, 2] > table_z + layer
    floor_z = table_z + max(cfg.table_clearance, layer)
    keep = near & above
    obj = points[keep]
    obj_normals = normals[keep] if normals is not None else None
    if len(obj) < cfg.outlier_min_neighbors + 1:
        return None
    obj, obj_normals = voxel_downsample(obj, cfg.voxel_size, obj_normals)
    tree = cKDTree(obj)
    inliers = radius_inlier_mask(obj, cfg.outlier_radius, cfg.outlier_min_neighbors, tree)
    obj = obj[inliers]
    if len(obj) < cfg.outlier_min_neighbors + 1:
        return None
    tree = cKDTree(obj)
    lazy_normals = LazyNormals(
        obj, tree, cfg.normal_neighbors, None if obj_normals is None else obj_normals[inliers]
    )
    contact_pool = np.flatnonzero(np.all((obj >= lower) & (obj <= upper), axis=1))
    if len(contact_pool) == 0:
        return None
    table_points, _ = voxel_downsample(points[near & ~above], cfg.voxel_size)
    return ObjectCloud(obj, tree, lazy_normals, contact_pool, table_points, floor_z)


def _within_crop(points: np.ndarray, lower: np.ndarray, upper: np.ndarray, margin: float):
    """Mask of (N, 3) `points` inside the box `lower`..`upper` grown by `margin` (m)."""
    return np.all((points >= lower - margin) & (points <= upper + margin), axis=1)
