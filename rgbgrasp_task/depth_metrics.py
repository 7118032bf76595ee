"""Depth and surface metrics against ground truth: the depth RMSE over the pixels that see the
workspace, and Chamfer distances. Evaluation code holds the ground truth and calls these; a
policy never does.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from scipy.spatial import cKDTree

from rgbgrasp_task.frames import backproject
from rgbgrasp_task.workspace import Workspace, WorkspaceLike


def workspace_pixels(
    gt_depth: np.ndarray,
    cam2world_cv: np.ndarray,
    intrinsic_cv: np.ndarray,
    workspace: WorkspaceLike,
    stride: int = 1,
) -> np.ndarray:
    """Bool (h, w): pixels with valid ground-truth depth whose surface point lies in the workspace
    (table top included: z >= lower z - 1 mm)."""
    pts = np.full(gt_depth.shape + (3,), np.inf)
    valid = gt_depth > 0
    pts[valid] = backproject(gt_depth, cam2world_cv, intrinsic_cv, stride)
    ws = Workspace.coerce(workspace)
    lo = np.asarray(ws.lower, dtype=np.float64) - np.array([0.0, 0.0, 1e-3])
    hi = ws.upper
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


def depth_maps_rmse(
    depth_maps: Mapping[int, np.ndarray],
    gt_depth: np.ndarray,
    cam2world_cv: np.ndarray,
    intrinsic_cv: np.ndarray,
    workspace: WorkspaceLike,
    stride: int = 1,
) -> float | None:
    """RMSE in metres of estimated `depth_maps` {view index: z-depth at pixels (stride * i,
    stride * j)} against `gt_depth` (V, H, W) float32
    z-depth, pooled over the workspace pixels (true surface point inside `workspace`) of the views
    the reconstruction estimates; None if those views show no workspace pixel."""
    bounds = Workspace.coerce(workspace)
    predicted, truth, masks = [], [], []
    for i, depth in depth_maps.items():
        gt = np.asarray(gt_depth[i], dtype=np.float32)[::stride, ::stride]
        predicted.append(np.asarray(depth, dtype=np.float32))
        truth.append(gt)
        masks.append(workspace_pixels(gt, cam2world_cv[i], intrinsic_cv, bounds, stride))
    if not masks or not any(m.any() for m in masks):
        return None
    return depth_rmse(np.stack(predicted), np.stack(truth), np.stack(masks))
