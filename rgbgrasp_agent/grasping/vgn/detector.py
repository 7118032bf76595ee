"""`VGNDetector`: grasps from VGN's network on a TSDF of the scene's depth maps.

It integrates `scene.depth_maps(stride)` into VGN's TSDF (`tsdf.py`; the point cloud is never
built), runs `VGNNetwork`, post-processes the three output volumes as VGN does (ethz-asl/vgn,
`src/vgn/detection.py`: `process` and `select`) and maps each surviving voxel to a `Grasp` in
this project's TCP frame (see the package docstring for the frame mapping). The
post-processing, in voxel units:

1. smooth the quality volume with a Gaussian (sigma 1 voxel, edges extended);
2. keep quality only at voxels near the observed free side of a surface: those in front of one
   (TSDF > 0.5), grown by 2 voxels (face-connected) into voxels that are not behind one;
3. zero it where the predicted width is outside [1.33, 9.33] voxels (1 to 7 cm);
4. zero it below the quality threshold (0.9);
5. non-maximum suppression: keep voxels equal to the maximum of their 4^3 neighbourhood.

VGN's clutter-removal experiment executes a random one of the survivors; this detector ranks
them by quality, best first (`order="random"` gives VGN's choice, seeded by `detect`'s seed).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, fields
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch
from scipy import ndimage
from torch import nn

from rgbgrasp_agent.grasping.vgn.network import load_vgn_network
from rgbgrasp_agent.grasping.vgn.tsdf import (
    VGN_RESOLUTION,
    VGN_TABLE_OFFSET,
    VGN_VOLUME_SIZE,
    VoxelVolume,
    integrate_tsdf,
)
from rgbgrasp_task.grasp import Grasp
from rgbgrasp_task.hand import HandGeometry
from rgbgrasp_task.rotations import matrix_from_quaternion

if TYPE_CHECKING:
    from rgbgrasp_agent.grasping.scene import SceneEstimate


@dataclass(frozen=True)
class VGNConfig:
    """Settings of `VGNDetector`. Defaults are VGN's (ethz-asl/vgn, CoRL 2020 branch)."""

    quality_threshold: float = 0.9
    """Smoothed predicted quality a voxel needs to give a grasp, in [0, 1]."""
    top_k: int | None = 32
    """How many grasps to return at most (None: all local maxima)."""
    stride: int = 2
    """Pixel stride of the depth maps integrated into the TSDF (`scene.depth_maps(stride)`)."""
    order: str = "score"
    """"score": best quality first; "random": shuffled with `detect`'s seed, as VGN's
    clutter-removal experiment picks among the survivors."""
    gaussian_sigma: float = 1.0
    """Standard deviation of the Gaussian that smooths the quality volume, voxels."""
    mask_dilation: int = 2
    """Voxels by which the free side of the surfaces is grown to make the valid-grasp mask."""
    min_width_voxels: float = 1.33
    """Narrowest predicted width kept, voxels (1.33 x 7.5 mm = 1 cm)."""
    max_width_voxels: float = 9.33
    """Widest predicted width kept, voxels (9.33 x 7.5 mm = 7 cm)."""
    open_fully: bool = True
    """VGN's simulator executes every grasp with the gripper fully open and closes it on the
    object (`simulation.py`, `execute_grasp`): its predicted width is a training label, not the
    opening. True returns `hand.max_width` as the grasp's width, as VGN executes it; False the
    predicted width. The prediction is kept in `info["predicted_width"]` either way."""
    nms_size: int = 4
    """Edge of the cubic neighbourhood of the non-maximum suppression, voxels."""
    finger_depth: float = 0.05
    """How far VGN's fingertips reach beyond its grasp frame's origin along the approach,
    metres; the position is shifted so that our fingertips land where VGN's would."""
    volume_size: float = VGN_VOLUME_SIZE
    """Edge of the TSDF cube, metres; the published weights assume 0.30 m."""
    resolution: int = VGN_RESOLUTION
    """Voxels along each edge of the TSDF; the published weights assume 40."""
    table_offset: float = VGN_TABLE_OFFSET
    """Height of the table top above the TSDF cube's floor, metres (VGN's simulator: 0.05)."""
    truncation_voxels: float = 4.0
    """TSDF truncation distance, voxels."""
    max_depth: float = 2.0
    """Depths beyond this are left out of the TSDF, metres."""

    def __post_init__(self) -> None:
        if self.order not in ("score", "random"):
            raise ValueError(f"order must be 'score' or 'random', got {self.order!r}")
        if self.top_k is not None and self.top_k < 1:
            raise ValueError(f"top_k must be >= 1 or None, got {self.top_k}")
        if self.stride < 1:
            raise ValueError(f"stride must be >= 1, got {self.stride}")
        if self.resolution % 8:
            raise ValueError(f"resolution must be a multiple of 8, got {self.resolution}")


def valid_grasp_mask(tsdf: np.ndarray, dilation: int = 2) -> np.ndarray:
    """Boolean (R, R, R) mask of the voxels where VGN accepts a grasp: in front of a surface
    (TSDF > 0.5), grown by `dilation` face-connected voxels into voxels not behind one."""
    free_side = tsdf > 0.5
    behind = (tsdf > 1e-3) & (tsdf < 0.5)
    if dilation < 1:
        return free_side
    return ndimage.binary_dilation(free_side, iterations=dilation, mask=~behind)


def postprocess_quality(
    tsdf: np.ndarray, quality: np.ndarray, width: np.ndarray, config: VGNConfig
) -> np.ndarray:
    """Steps 1-3 of the module docstring: the smoothed quality, zero where no grasp may be."""
    smoothed = ndimage.gaussian_filter(quality, sigma=config.gaussian_sigma, mode="nearest")
    smoothed[~valid_grasp_mask(tsdf, config.mask_dilation)] = 0.0
    too_narrow = (width < config.min_width_voxels) | (width <= 0.0)
    smoothed[too_narrow | (width > config.max_width_voxels)] = 0.0
    return smoothed


def local_maxima(quality: np.ndarray, threshold: float, nms_size: int) -> np.ndarray:
    """(M, 3) voxel indices, in C order, of the voxels >= `threshold` (and > 0) that equal the
    maximum over their `nms_size`^3 neighbourhood."""
    q = np.where(quality >= threshold, quality, 0.0)
    peak = ndimage.maximum_filter(q, size=nms_size)
    return np.argwhere((q == peak) & (q > 0.0))


def grasp_from_voxel(
    index: np.ndarray,
    quaternion_xyzw: np.ndarray,
    width_voxels: float,
    score: float,
    volume: VoxelVolume,
    hand: HandGeometry,
    finger_depth: float = 0.05,
    open_fully: bool = False,
) -> Grasp:
    """The `Grasp` (TCP frame, world, metres) of VGN's grasp at voxel `index`.

    VGN's grasp sits at `origin + index * voxel_size` (no half-voxel shift: its training labels
    were rounded to that lattice), with rotation `quaternion_xyzw` (scalar last) whose z is the
    approach and y the closing axis, and fingertips `finger_depth` ahead along z. Our TCP takes
    the same axes and sits `hand.tip_z` behind the same fingertips. The width is
    `width_voxels * voxel_size`, capped at `hand.max_width`, or the hand's whole opening with
    `open_fully` (as VGN executes its grasps).
    """
    x, y, z, w = np.asarray(quaternion_xyzw, dtype=float)
    rotation = matrix_from_quaternion(np.array([w, x, y, z]))
    position = np.asarray(volume.origin) + np.asarray(index, dtype=float) * volume.voxel_size
    position = position + (finger_depth - hand.tip_z) * rotation[:, 2]
    pose = np.eye(4)
    pose[:3, :3] = rotation
    pose[:3, 3] = position
    predicted = min(float(width_voxels) * volume.voxel_size, hand.max_width)
    width = hand.max_width if open_fully else predicted
    info = {
        "voxel": tuple(int(i) for i in index),
        "width_voxels": float(width_voxels),
        "predicted_width": predicted,
    }
    return Grasp(pose, width, float(score), info=info)


class VGNDetector:
    """VGN's volumetric grasp detector on a scene's depth maps; see the module docstring.

    Args:
        checkpoint: path of a state dict of VGN's ConvNet (e.g. VGN's `vgn_conv.pth`), loaded
            strictly; FileNotFoundError if it is missing, ValueError naming what is wrong when
            it is no state dict or one with other keys or shapes.
        network: a ready module with VGNNetwork's call signature instead (e.g. a randomly
            initialised `VGNNetwork` for tests); exactly one of `checkpoint` and `network`.
        device: where the network runs ("cpu", "cuda", ...).
        config: all settings at once; keyword `overrides` replace its fields
            (`VGNDetector(path, quality_threshold=0.8, top_k=8)`).
    """

    record_excludes = ("last_counts", "last_seconds")
    """What the last detection counted and took, not what the detector is
    (`rgbgrasp_task.config_record`)."""

    def __init__(
        self,
        checkpoint: str | Path | None = None,
        *,
        network: nn.Module | None = None,
        device: str | torch.device = "cpu",
        config: VGNConfig | None = None,
        **overrides: object,
    ) -> None:
        if (checkpoint is None) == (network is None):
            raise ValueError("VGNDetector needs exactly one of `checkpoint` (a path) and `network`")
        base = config if config is not None else VGNConfig()
        if overrides:
            known = {f.name for f in fields(VGNConfig)}
            unknown = sorted(set(overrides) - known)
            if unknown:
                raise TypeError(f"unknown VGNDetector settings {unknown}; known: {sorted(known)}")
            base = VGNConfig(**{**base.__dict__, **overrides})
        self.config = base
        self.device = torch.device(device)
        if checkpoint is not None:
            self.network = load_vgn_network(checkpoint, self.device)
        else:
            self.network = network.to(self.device).eval()
        self.last_counts: dict[str, int] = {}
        """What the last `detect` call saw (diagnostics): views integrated, tsdf_voxels (with a
        TSDF value, i.e. near a surface), candidate_voxels (quality left after the mask and the
        width filter), above_threshold, maxima (after the suppression), kept (returned)."""
        self.last_seconds: dict[str, float] = {}
        """Seconds of each stage of the last `detect` call: tsdf, network, postprocess."""

    def volume(self, scene: SceneEstimate) -> VoxelVolume:
        """Where the TSDF cube sits for `scene`'s workspace."""
        cfg = self.config
        return VoxelVolume.for_workspace(
            scene.workspace, cfg.volume_size, cfg.resolution, cfg.table_offset
        )

    def tsdf(self, scene: SceneEstimate) -> np.ndarray:
        """(R, R, R) float32 TSDF grid of `scene`'s depth maps at the configured stride."""
        cfg = self.config
        return integrate_tsdf(
            scene.depth_maps(cfg.stride),
            scene.cam2world_cv,
            scene.intrinsics(cfg.stride),
            self.volume(scene),
            truncation_voxels=cfg.truncation_voxels,
            max_depth=cfg.max_depth,
        )

    def predict(self, tsdf: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The network's (quality (R, R, R), rotation (4, R, R, R) as (x, y, z, w), width
        (R, R, R) in voxels) for a TSDF grid, as float32 numpy arrays."""
        x = torch.from_numpy(np.ascontiguousarray(tsdf, dtype=np.float32))[None, None]
        with torch.no_grad():
            quality, rotation, width = self.network(x.to(self.device))
        return tuple(t[0].detach().cpu().numpy() for t in (quality[:, 0], rotation, width[:, 0]))

    def detect(self, scene: SceneEstimate, *, seed: int | None = None) -> list[Grasp]:
        """Grasps in `scene`, best first (or shuffled with `seed` for `order="random"`); an
        empty list when no voxel passes. Uses only the depth maps, never `scene.cloud`."""
        cfg = self.config
        t0 = time.perf_counter()
        volume = self.volume(scene)
        tsdf = self.tsdf(scene)
        t1 = time.perf_counter()
        quality, rotation, width = self.predict(tsdf)
        t2 = time.perf_counter()
        smoothed = postprocess_quality(tsdf, quality, width, cfg)
        peaks = local_maxima(smoothed, cfg.quality_threshold, cfg.nms_size)
        scores = smoothed[tuple(peaks.T)]
        if cfg.order == "score":
            order = np.argsort(-scores, kind="stable")  # ties keep the voxel order
        else:
            order = np.random.default_rng(seed).permutation(len(peaks))
        if cfg.top_k is not None:
            order = order[: cfg.top_k]
        grasps = [
            grasp_from_voxel(
                peaks[n],
                rotation[(slice(None), *peaks[n])],
                width[tuple(peaks[n])],
                scores[n],
                volume,
                scene.hand,
                cfg.finger_depth,
                cfg.open_fully,
            )
            for n in order
        ]
        t3 = time.perf_counter()
        self.last_counts = {
            "views": len(scene.depth_maps(cfg.stride)),
            "tsdf_voxels": int(np.count_nonzero(tsdf)),
            "candidate_voxels": int(np.count_nonzero(smoothed)),
            "above_threshold": int(np.count_nonzero(smoothed >= cfg.quality_threshold)),
            "maxima": len(peaks),
            "kept": len(grasps),
        }
        self.last_seconds = {"tsdf": t1 - t0, "network": t2 - t1, "postprocess": t3 - t2}
        return grasps
