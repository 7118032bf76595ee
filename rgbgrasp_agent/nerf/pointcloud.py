"""Point-cloud utilities: back-projection of z-depth, workspace crop, floater removal, and the
reconstruction metrics (depth RMSE over workspace pixels, Chamfer, % within 5 mm). Voxel thinning
is `grasping.point_cloud.voxel_downsample`.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree


def backproject(
    depth: np.ndarray, cam2world_cv: np.ndarray, intrinsic_cv: np.ndarray, stride: int = 1
) -> np.ndarray:
    """World points (N, 3) of the valid (> 0) pixels of a z-depth map (h, w) rendered at pixels
    (stride * i, stride * j) of an OpenCV camera."""
    h, w = depth.shape
    v, u = np.mgrid[0:h, 0:w].astype(np.float64) * stride
    valid = depth > 0
    z = depth[valid].astype(np.float64)
    k = intrinsic_cv
    x_cam = np.stack(
        [(u[valid] - k[0, 2]) / k[0, 0] * z, (v[valid] - k[1, 2]) / k[1, 1] * z, z], -1
    )
    return x_cam @ cam2world_cv[:3, :3].T + cam2world_cv[:3, 3]


def crop(points: np.ndarray, workspace, margin: float = 0.0) -> np.ndarray:
    """The points inside the workspace (anything with ``.lower``/``.upper``), grown by margin."""
    lo = np.asarray(workspace.lower, dtype=np.float64) - margin
    hi = np.asarray(workspace.upper, dtype=np.float64) + margin
    return points[np.all((points >= lo) & (points <= hi), axis=-1)]


def remove_outliers(points: np.ndarray, neighbours: int = 8, std_ratio: float = 2.0) -> np.ndarray:
    """Statistical outlier removal: drop points whose mean k-NN distance exceeds mean + r * std."""
    if len(points) <= neighbours:
        return points
    dist, _ = cKDTree(points).query(points, k=neighbours + 1)
    mean = dist[:, 1:].mean(-1)
    return points[mean <= mean.mean() + std_ratio * mean.std()]


def workspace_pixels(
    gt_depth: np.ndarray,
    cam2world_cv: np.ndarray,
    intrinsic_cv: np.ndarray,
    workspace,
    stride: int = 1,
) -> np.ndarray:
    """Bool (h, w): pixels with valid ground-truth depth whose surface point lies in the workspace
    (table top included: z >= lower z - 1 mm)."""
    pts = np.full(gt_depth.shape + (3,), np.inf)
    valid = gt_depth > 0
    pts[valid] = backproject(gt_depth, cam2world_cv, intrinsic_cv, stride)
    lo = np.asarray(workspace.lower, dtype=np.float64) - np.array([0.0, 0.0, 1e-3])
    hi = np.asarray(workspace.upper, dtype=np.float64)
    return valid & np.all((pts >= lo) & (pts <= hi), axis=-1)


def depth_rmse(pred: np.ndarray, gt: np.ndarray, mask: np.ndarray) -> float:
    """Root mean squared z-depth error (m) over `mask`; a pixel with no prediction (0) counts with
    the error it would have at depth 0 clipped to 0.1 m, so holes are penalised, not hidden."""
    if not mask.any():
        raise ValueError("depth_rmse: the mask selects no pixel")
    err = np.where(pred[mask] > 0, pred[mask] - gt[mask], 0.1)
    return float(np.sqrt(np.mean(err**2)))


def chamfer(pred: np.ndarray, gt: np.ndarray, threshold: float = 0.005) -> dict[str, float]:
    """Symmetric Chamfer distance (mean of both directions' mean NN distances, metres), accuracy
    (pred -> gt mean), completeness (gt -> pred mean) and the share of gt points with a predicted
    point within `threshold` (completeness at 5 mm) and of pred points within it of gt."""
    if len(pred) == 0:
        return {
            "chamfer_m": float("inf"),
            "accuracy_m": float("inf"),
            "completeness_m": float("inf"),
            "within_5mm": 0.0,
            "precision_5mm": 0.0,
        }
    d_pg, _ = cKDTree(gt).query(pred)
    d_gp, _ = cKDTree(pred).query(gt)
    return {
        "chamfer_m": float(0.5 * (d_pg.mean() + d_gp.mean())),
        "accuracy_m": float(d_pg.mean()),
        "completeness_m": float(d_gp.mean()),
        "within_5mm": float(np.mean(d_gp <= threshold)),
        "precision_5mm": float(np.mean(d_pg <= threshold)),
    }
