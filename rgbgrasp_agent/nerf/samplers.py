"""Where along each ray to evaluate the field: uniform bins, PDF resampling, proposal network
sampler (Mip-NeRF 360 / nerfacto) and an occupancy grid (Instant-NGP) that skips empty space.

Samples are described by bin edges ``bins`` (R, S + 1) of the ray parameter t (camera z-depth,
see ``views.camera_rays``); a sample sits at the middle of its bin. Samplers take density
callables ``x (N, 3) world -> sigma (N,)``, never fields, and keep no counters: anything that
changes with the training step is passed in.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import torch

from .renderers import compute_weights
from .views import Box

DensityFn = Callable[[torch.Tensor], torch.Tensor]


def bin_midpoints(bins: torch.Tensor) -> torch.Tensor:
    """(R, S + 1) edges -> (R, S) midpoints."""
    return 0.5 * (bins[..., 1:] + bins[..., :-1])


def sample_points(origins: torch.Tensor, dirs: torch.Tensor, bins: torch.Tensor) -> torch.Tensor:
    """World positions (R, S, 3) of the bin midpoints."""
    return origins[:, None, :] + dirs[:, None, :] * bin_midpoints(bins)[..., None]


def bin_deltas(dirs: torch.Tensor, bins: torch.Tensor, box: Box) -> torch.Tensor:
    """Bin lengths (R, S) along the ray in normalised box units (densities are per that unit)."""
    return (bins[..., 1:] - bins[..., :-1]) * dirs.norm(dim=-1, keepdim=True) / box.scale


def uniform_bins(
    near: torch.Tensor,
    far: torch.Tensor,
    num_samples: int,
    stratified: bool,
    generator: torch.Generator | None = None,
) -> torch.Tensor:
    """Edges (R, num_samples + 1) evenly between near (R,) and far (R,), jittered if stratified."""
    s = torch.linspace(0.0, 1.0, num_samples + 1, device=near.device)
    s = s.expand(near.shape[0], -1)
    if stratified:
        jitter = torch.rand(near.shape[0], 1, generator=generator, device=near.device)
        s = (s + (jitter - 0.5) / num_samples).clamp(0.0, 1.0)
        s = torch.cat([s[:, :1] * 0, s[:, 1:-1], s[:, -1:] * 0 + 1], dim=-1)
    return near[:, None] + (far - near)[:, None] * s


def pdf_bins(
    bins: torch.Tensor,
    weights: torch.Tensor,
    num_samples: int,
    stratified: bool,
    generator: torch.Generator | None = None,
    histogram_padding: float = 0.01,
) -> torch.Tensor:
    """Resample edges (R, num_samples + 1) from the piecewise-constant PDF of `weights` (R, S).

    Inverse-CDF sampling at evenly spaced (optionally jittered, one jitter per ray) quantiles; the
    new edges keep the ray's first and last edge so the whole interval stays covered.
    """
    weights = weights.detach() + histogram_padding
    pdf = weights / weights.sum(-1, keepdim=True)
    cdf = torch.cat([torch.zeros_like(pdf[:, :1]), torch.cumsum(pdf, -1)], -1).clamp(max=1.0)
    cdf[:, -1] = 1.0
    u = torch.linspace(0.0, 1.0, num_samples + 1, device=bins.device).expand(bins.shape[0], -1)
    if stratified:
        jitter = torch.rand(bins.shape[0], 1, generator=generator, device=bins.device)
        inner = u[:, 1:-1] + (jitter - 0.5) / num_samples
        u = torch.cat([u[:, :1], inner.clamp(0.0, 1.0), u[:, -1:]], -1)
    u = u.contiguous()
    idx = torch.searchsorted(cdf, u, right=True).clamp(1, cdf.shape[-1] - 1)
    c0, c1 = cdf.gather(-1, idx - 1), cdf.gather(-1, idx)
    b0, b1 = bins.gather(-1, idx - 1), bins.gather(-1, idx)
    frac = ((u - c0) / (c1 - c0).clamp_min(1e-8)).clamp(0.0, 1.0)
    new = b0 + frac * (b1 - b0)
    new, _ = torch.sort(new, dim=-1)
    new[:, 0], new[:, -1] = bins[:, 0], bins[:, -1]
    return new.detach()


@dataclass
class ProposalOutputs:
    """What the proposal stages produced: their bins and weights, for the interlevel loss."""

    bins: list[torch.Tensor]
    """Per stage (R, S_i + 1) edges."""
    weights: list[torch.Tensor]
    """Per stage (R, S_i) weights (with gradients into the proposal fields when training)."""


class ProposalNetworkSampler:
    """Uniform bins -> proposal density -> PDF resample, once per proposal field, then fine bins.

    Holds only its sample counts; the annealing exponent for the proposal weights (nerfacto's
    schedule) is an argument of the call.
    """

    def __init__(self, num_proposal_samples: Sequence[int], num_nerf_samples: int):
        if len(num_proposal_samples) == 0:
            raise ValueError("the proposal sampler needs at least one proposal stage")
        self.num_proposal_samples = tuple(num_proposal_samples)
        self.num_nerf_samples = num_nerf_samples

    def __call__(
        self,
        origins: torch.Tensor,
        dirs: torch.Tensor,
        near: torch.Tensor,
        far: torch.Tensor,
        density_fns: Sequence[DensityFn],
        box: Box,
        stratified: bool,
        generator: torch.Generator | None = None,
        anneal: float = 1.0,
        track_grad: bool = True,
    ) -> tuple[torch.Tensor, ProposalOutputs]:
        """Fine bins (R, num_nerf_samples + 1) and the proposal stages' bins and weights."""
        if len(density_fns) != len(self.num_proposal_samples):
            raise ValueError(
                f"{len(self.num_proposal_samples)} proposal stages, {len(density_fns)} density fns"
            )
        bins = uniform_bins(near, far, self.num_proposal_samples[0], stratified, generator)
        outs = ProposalOutputs([], [])
        r = origins.shape[0]
        for stage, fn in enumerate(density_fns):
            if stage > 0:
                bins = pdf_bins(
                    bins,
                    outs.weights[-1] ** anneal,
                    self.num_proposal_samples[stage],
                    stratified,
                    generator,
                )
            x = sample_points(origins, dirs, bins)  # (R, S, 3)
            with torch.set_grad_enabled(track_grad and torch.is_grad_enabled()):
                sigma = fn(x.reshape(-1, 3)).view(r, -1)
                w = compute_weights(sigma, bin_deltas(dirs, bins, box))
            outs.bins.append(bins)
            outs.weights.append(w)
        fine = pdf_bins(
            bins, outs.weights[-1] ** anneal, self.num_nerf_samples, stratified, generator
        )
        return fine, outs


class OccupancyGrid:
    """A coarse grid over the box of which cells may hold density (Instant-NGP style).

    ``values`` keeps a decaying maximum of the density seen in each cell; a sample whose cell is
    below ``threshold`` is skipped (zero density, field not evaluated). The caller decides when to
    update (a plain function of the step in the trainer).
    """

    def __init__(self, box: Box, resolution: int, threshold: float, device: torch.device):
        self.box = box
        self.resolution = resolution
        self.threshold = threshold
        self.values = torch.zeros((resolution,) * 3, device=device)
        self.mask = torch.ones((resolution,) * 3, dtype=torch.bool, device=device)  # until updated
        self.updated = False

    def reset(self) -> None:
        """Forget what the grid has seen: every cell counts as occupied until the next update.

        A warm start needs this: where the scene changed (an object lifted, its neighbours
        slid), surfaces appear in cells the old grid marked empty, and a sample in an empty cell
        is never evaluated, so the field could never learn them."""
        self.values.zero_()
        self.mask.fill_(True)
        self.updated = False

    def _cell_index(self, x: torch.Tensor) -> torch.Tensor:
        u = (
            self.box.normalize(x)
            * self.box.scale
            / torch.as_tensor(self.box.size, dtype=x.dtype, device=x.device)
        )  # (N, 3) in [0, 1] per axis
        return (u * self.resolution).long().clamp(0, self.resolution - 1)

    def occupied(self, x: torch.Tensor) -> torch.Tensor:
        """Bool (N,) for world points (N, 3)."""
        i = self._cell_index(x)
        return self.mask[i[:, 0], i[:, 1], i[:, 2]]

    @torch.no_grad()
    def update(
        self, density_fn: DensityFn, generator: torch.Generator | None = None, decay: float = 0.95
    ) -> None:
        """Evaluate the density at one random point per cell and refresh the mask."""
        r = self.resolution
        device = self.values.device
        grid = torch.stack(
            torch.meshgrid(*(torch.arange(r, device=device),) * 3, indexing="ij"), -1
        ).reshape(-1, 3)
        u = (
            grid + torch.rand(grid.shape, generator=generator, device=device)
        ) / r  # per-axis [0,1]
        lo = torch.as_tensor(self.box.lower, dtype=u.dtype, device=device)
        size = torch.as_tensor(self.box.size, dtype=u.dtype, device=device)
        sigma = torch.cat([density_fn(c) for c in (lo + u * size).split(65536)]).view(r, r, r)
        self.values = torch.maximum(self.values * decay, sigma) if self.updated else sigma
        self.updated = True
        self.mask = self.values > self.threshold
