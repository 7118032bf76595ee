"""Stateless volume rendering: weights from densities, then colour, z-depth and accumulation.

All functions take per-sample tensors (R, S, ...) and return per-ray ones; nothing is stored.
Because rays are parametrised by camera z-depth (``views.camera_rays``), the expected value of the
sample parameter is the z-depth, not the distance along the ray.
"""

from __future__ import annotations

import torch


def compute_weights(sigma: torch.Tensor, deltas: torch.Tensor) -> torch.Tensor:
    """Volume-rendering weights (R, S) = alpha_i * T_i from densities and bin lengths (R, S).

    T_i = exp(-sum_{j<i} sigma_j delta_j) is the transmittance before sample i, so the weights of a
    ray sum to 1 - exp(-sum_i sigma_i delta_i) <= 1.
    """
    tau = sigma * deltas  # (R, S)
    alpha = 1.0 - torch.exp(-tau)
    before = torch.cumsum(tau, dim=-1) - tau  # exclusive cumulative sum
    return alpha * torch.exp(-before)


def render_accumulation(weights: torch.Tensor) -> torch.Tensor:
    """Opacity (R,) of each ray."""
    return weights.sum(dim=-1)


def render_rgb(
    weights: torch.Tensor, rgb: torch.Tensor, background: torch.Tensor | float = 0.0
) -> torch.Tensor:
    """Colour (R, 3) composited over `background` ((R, 3), (3,) or a scalar)."""
    acc = render_accumulation(weights)[..., None]
    return (weights[..., None] * rgb).sum(dim=-2) + (1.0 - acc) * background


def render_depth(weights: torch.Tensor, bins: torch.Tensor, normalize: bool = True) -> torch.Tensor:
    """Expected z-depth (R,) of the samples (bin midpoints of `bins` (R, S + 1)).

    With `normalize` the expectation is taken over the ray's own weights (divided by the
    accumulation, clamped to the ray's interval), so a half-transparent surface still reports
    where it is; rays with no weight at all report the far end.
    """
    t = 0.5 * (bins[..., 1:] + bins[..., :-1])  # (R, S)
    depth = (weights * t).sum(dim=-1)
    if not normalize:
        return depth
    acc = render_accumulation(weights)
    depth = depth / acc.clamp_min(1e-6)
    depth = torch.where(acc > 1e-6, depth, bins[..., -1])
    return torch.minimum(torch.maximum(depth, bins[..., 0]), bins[..., -1])


def render_crossing_depth(
    weights: torch.Tensor, bins: torch.Tensor, level: float, normalize: bool = True
) -> torch.Tensor:
    """Z-depth (R,) where a ray's cumulative weight crosses `level`, interpolated linearly
    inside the bin that crosses it. With `normalize` the weights are the ray's own (divided by
    its accumulation): `level` 0.5 is the median; without, the cumulative weight is the ray's
    opacity itself, and the depth is where the ray first becomes `level` opaque (the "first
    opaque" surface Dex-NeRF reads transparent objects off). Rays that never cross it (no
    weight at all, or less opacity than `level`) report the far end."""
    acc = render_accumulation(weights)
    scale = acc.clamp_min(1e-6)[..., None] if normalize else 1.0
    cdf = torch.cumsum(weights, dim=-1) / scale  # (R, S)
    last = weights.shape[-1] - 1
    i = torch.searchsorted(cdf.contiguous(), torch.full_like(acc, level)[..., None]).clamp(max=last)
    before = torch.where(i > 0, cdf.gather(-1, (i - 1).clamp_min(0)), 0.0)  # cdf below bin i
    w = weights.gather(-1, i) / scale
    frac = ((level - before) / w.clamp_min(1e-9)).clamp(0.0, 1.0)
    lo, hi = bins.gather(-1, i), bins.gather(-1, i + 1)
    depth = (lo + frac * (hi - lo)).squeeze(-1)
    crossed = acc > 1e-6 if normalize else acc >= level
    return torch.where(crossed, depth, bins[..., -1])


def render_median_depth(weights: torch.Tensor, bins: torch.Tensor) -> torch.Tensor:
    """Median z-depth (R,): where a ray's normalised cumulative weight crosses 1/2
    (`render_crossing_depth`); rays with no weight report the far end.

    Unlike the expected depth it never lands between two surfaces: at an object's silhouette a
    ray that splits its weight between the object and the table behind reports one of them, not
    a point in the air between (expected depths there form a skirt around every object)."""
    return render_crossing_depth(weights, bins, 0.5)
