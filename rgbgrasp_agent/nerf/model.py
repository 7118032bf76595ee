"""The NeRF model: assembles field, proposal fields / occupancy grid, sampler and renderer, and
answers the questions the grasping pipeline asks: depth from any camera and a point cloud.

``render_rays`` returns a dict of outputs; losses are computed by the trainer from it with the free
functions in ``losses``. The model holds no training state besides its parameters and, for the
``occupancy`` sampler, the grid (updated by the trainer at steps it chooses).
"""

from __future__ import annotations

from typing import Literal

import numpy as np
import torch
from torch import nn

from .config import NerfConfig
from .fields import BackgroundModel, NerfField, ProposalField
from .renderers import (
    compute_weights,
    render_accumulation,
    render_crossing_depth,
    render_depth,
    render_median_depth,
    render_rgb,
)
from .samplers import (
    OccupancyGrid,
    ProposalNetworkSampler,
    bin_deltas,
    sample_points,
    uniform_bins,
)
from .views import Box, camera_rays, intersect_box

DEPTH_ESTIMATES = ("expected", "median", "first-opaque")
"""What `NerfModel.render_depth` can report per ray: the expected or the median z-depth of its
weights, or where it first becomes `FIRST_OPAQUE_LEVEL` opaque (`renderers.render_depth`,
`render_median_depth`, `render_crossing_depth`)."""

DEPTH_KEYS = {
    "expected": "depth",
    "median": "median_depth",
    "first-opaque": "first_opaque_depth",
}
"""`NerfModel.render_image`'s key of each of `DEPTH_ESTIMATES`."""

DEPTH_MIN_ACCUMULATION = 0.5
"""Opacity below which `NerfModel.render_depth` gives a pixel no depth."""
FIRST_OPAQUE_LEVEL = 0.25
"""Opacity at which a ray's "first opaque" depth is read: a specular or transparent surface that
stops a quarter of the light is a surface for the hand, although the median may lie behind it
(in a reflection's virtual depth, or on the table under glass)."""


def proposal_anneal(step: int, anneal_steps: int) -> float:
    """Exponent on the proposal weights at `step`: 0.2 -> 1 linearly over anneal_steps."""
    if anneal_steps <= 0:
        return 1.0
    return 0.2 + 0.8 * min(1.0, step / anneal_steps)


class NerfModel(nn.Module):
    """A NeRF of one scene inside `box` (world frame, metres)."""

    def __init__(self, config: NerfConfig, box: Box, generator: torch.Generator | None = None):
        super().__init__()
        self.config = config
        self.box = box
        sc = config.sampler
        self.field = NerfField(config.field, box, generator, config.mlp_backend)
        self.background = BackgroundModel(config.background, box)
        self.proposals = nn.ModuleList(
            [ProposalField(c, box, generator, config.mlp_backend) for c in sc.proposal_fields]
            if sc.kind == "proposal"
            else []
        )
        self.sampler = (
            ProposalNetworkSampler(sc.num_proposal_samples, sc.num_nerf_samples)
            if sc.kind == "proposal"
            else None
        )
        self.occupancy: OccupancyGrid | None = None
        if sc.kind == "occupancy":
            # sigma whose opacity over one uniform step across the box diagonal is the threshold
            step = np.sqrt(3.0) / sc.num_uniform_samples
            thr = -np.log(1.0 - sc.occupancy_alpha_threshold) / step
            self.occupancy = OccupancyGrid(
                box, sc.occupancy_resolution, float(thr), torch.device("cpu")
            )

    def to(self, *args, **kwargs):  # noqa: D401 - keep the grid on the model's device
        out = super().to(*args, **kwargs)
        if self.occupancy is not None:
            dev = self.field.encoding.table.device
            self.occupancy.values = self.occupancy.values.to(dev)
            self.occupancy.mask = self.occupancy.mask.to(dev)
        return out

    def _table_density(self, x: torch.Tensor) -> torch.Tensor:
        """Density (...) of the solid table below ``Box.ground_z`` at points (..., 3); 0 if off."""
        rho = self.config.solid_table_density
        if rho <= 0 or self.box.ground_z is None:
            return x.new_zeros(x.shape[:-1])
        return torch.where(x[..., 2] < self.box.ground_z, rho, 0.0).to(x.dtype)

    def _with_table(self, fn):
        if self.config.solid_table_density <= 0:
            return fn
        return lambda x: fn(x) + self._table_density(x)

    @property
    def device(self) -> torch.device:
        return self.field.encoding.table.device

    def render_rays(
        self,
        origins: torch.Tensor,
        dirs: torch.Tensor,
        near: torch.Tensor,
        far: torch.Tensor,
        *,
        step: int = 10**9,
        training: bool = False,
        generator: torch.Generator | None = None,
        background: torch.Tensor | float | None = None,
    ) -> dict:
        """Render rays (R, 3) over [near, far] (R,): rgb (R, 3), depth (R,) z-depth in metres,
        accumulation (R,), and the weights and bins needed by the losses. `background` defaults
        to the model's learned background."""
        sc = self.config.sampler
        prop = None
        if self.sampler is not None:
            bins, prop = self.sampler(
                origins,
                dirs,
                near,
                far,
                [self._with_table(p.density) for p in self.proposals],
                self.box,
                stratified=training,
                generator=generator,
                anneal=proposal_anneal(step, sc.proposal_anneal_steps),
                track_grad=training,
            )
        else:
            bins = uniform_bins(near, far, sc.num_uniform_samples, training, generator)
        x = sample_points(origins, dirs, bins)  # (R, S, 3)
        r, s = x.shape[:2]
        # all samples of a ray share its direction: encode it once per ray
        sh = self.field.encode_directions(dirs)  # (R, 16)
        sh = sh[:, None, :].expand(r, s, sh.shape[-1]).reshape(r * s, -1)
        if self.occupancy is not None and self.occupancy.updated:
            keep = self.occupancy.occupied(x.reshape(-1, 3))  # (R * S,)
            sigma = x.new_zeros(r * s)
            rgb = x.new_zeros(r * s, 3)
            if bool(keep.any()):
                sig_k, rgb_k = self.field(x.reshape(-1, 3)[keep], None, sh[keep])
                sigma = sigma.index_put((keep.nonzero()[:, 0],), sig_k)
                rgb = rgb.index_put((keep.nonzero()[:, 0],), rgb_k)
            sigma, rgb = sigma.view(r, s), rgb.view(r, s, 3)
        else:
            sigma, rgb = self.field(x.reshape(-1, 3), None, sh)
            sigma, rgb = sigma.view(r, s), rgb.view(r, s, 3)
        sigma = sigma + self._table_density(x)
        weights = compute_weights(sigma, bin_deltas(dirs, bins, self.box))
        if background is None:
            background = self.background(origins, dirs)
        return {
            "rgb": render_rgb(weights, rgb, background),
            "depth": render_depth(weights, bins),
            "median_depth": None if training else render_median_depth(weights, bins),
            "first_opaque_depth": None
            if training
            else render_crossing_depth(weights, bins, FIRST_OPAQUE_LEVEL, normalize=False),
            "accumulation": render_accumulation(weights),
            "weights": weights,
            "bins": bins,
            "proposal": prop,
        }

    @torch.no_grad()
    def render_image(
        self,
        cam2world_cv: np.ndarray,
        intrinsic_cv: np.ndarray,
        height: int,
        width: int,
        stride: int = 1,
        chunk: int = 16384,
    ) -> dict[str, np.ndarray]:
        """Render the pixels (v, u) = (stride * i, stride * j) of an OpenCV camera.

        Returns ``rgb`` (h, w, 3) float32 in [0, 1], ``depth`` (h, w) float32 expected z-depth in
        metres (0 where the ray misses the box), ``median_depth`` (h, w) the same for the median
        (`renderers.render_median_depth`), ``first_opaque_depth`` (h, w) where the ray first
        becomes `FIRST_OPAQUE_LEVEL` opaque, and ``accumulation`` (h, w), with
        h = ceil(H / stride).
        """
        dev = self.device
        vs = torch.arange(0, height, stride, device=dev, dtype=torch.float32)
        us = torch.arange(0, width, stride, device=dev, dtype=torch.float32)
        vv, uu = torch.meshgrid(vs, us, indexing="ij")
        pose = torch.as_tensor(np.asarray(cam2world_cv), dtype=torch.float32, device=dev)
        k = torch.as_tensor(np.asarray(intrinsic_cv), dtype=torch.float32, device=dev)
        o, dirs = camera_rays(pose, k, uu.reshape(-1), vv.reshape(-1))
        near, far, hit = intersect_box(o, dirs, self.box)
        n = o.shape[0]
        keys = ("depth", "median_depth", "first_opaque_depth")
        rgb = torch.zeros(n, 3, device=dev)
        acc = torch.zeros(n, device=dev)
        per_ray = {key: torch.zeros(n, device=dev) for key in keys}
        idx = hit.nonzero()[:, 0]
        for c in idx.split(chunk):
            out = self.render_rays(o[c], dirs[c], near[c], far[c])
            rgb[c], acc[c] = out["rgb"], out["accumulation"]
            for key in keys:
                per_ray[key][c] = out[key]
        shape = vv.shape
        return {
            "rgb": rgb.view(*shape, 3).cpu().numpy(),
            **{key: v.view(shape).cpu().numpy() for key, v in per_ray.items()},
            "accumulation": acc.view(shape).cpu().numpy(),
        }

    def render_depth(
        self,
        cam2world_cv: np.ndarray,
        intrinsic_cv: np.ndarray,
        height: int,
        width: int,
        stride: int = 1,
        min_accumulation: float = DEPTH_MIN_ACCUMULATION,
        estimate: Literal["expected", "median", "first-opaque"] = "expected",
    ) -> np.ndarray:
        """Z-depth (h, w) float32 in metres from an OpenCV camera, the `estimate` of each ray's
        weights; 0 = invalid (the ray misses the box or its opacity is below
        `min_accumulation`)."""
        if estimate not in DEPTH_ESTIMATES:
            raise ValueError(f"depth estimate must be one of {DEPTH_ESTIMATES}, got {estimate!r}")
        out = self.render_image(cam2world_cv, intrinsic_cv, height, width, stride)
        depth = out[DEPTH_KEYS[estimate]]
        return np.where(out["accumulation"] >= min_accumulation, depth, 0.0).astype(np.float32)
