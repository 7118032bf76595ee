"""Training losses for relative depth: free functions of (prediction, target, mask) batches.

The prediction has no scale or shift, so the squared-error losses first align it to the target
per image by least squares (MiDaS, Ranftl et al. 2020), and the rank term standardises it; each is
therefore unchanged when the prediction is multiplied by a positive number or offset by a
constant. The target is standardised per image
(zero mean, unit standard deviation over valid pixels) so that near and far scenes weigh alike.

Least-squares alignment alone would also accept a prediction that is upside down (a negative
scale fits just as well), so the total loss adds a correlation term, 1 - Pearson r, which is
invariant to positive scale and shift but not to a sign flip: it pins the "larger = farther"
convention.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

_EPS = 1e-6


@dataclass(frozen=True)
class LossWeights:
    """Weights of the terms of `relative_depth_loss`."""

    ssi: float = 1.0
    """Scale-and-shift-invariant mean squared error after least-squares alignment."""
    gradient: float = 0.5
    """Multi-scale gradient matching of the aligned residual (sharpens depth edges)."""
    correlation: float = 0.1
    """1 - Pearson correlation; fixes the sign so that larger predictions mean farther."""
    gradient_scales: int = 4
    """Number of scales (each half the previous resolution) of the gradient term."""
    objects: float = 0.0
    """Scale-and-shift-invariant MSE on object pixels alone (aligned and standardised over
    them): objects cover a few percent of a view, so the whole-image terms barely see their
    shape, which is what the rank loss needs."""
    min_object_pixels: int = 64
    """Images with fewer valid object pixels than this are left out of the object and rank
    terms."""
    rank: float = 0.0
    """Hinge loss on the order of random object-pixel pairs whose true depths differ by more
    than `rank_min_gap_m`: the quantity the NeRF's rank loss consumes and the evaluation scores.
    Squared errors weigh a 1 cm step on an object a hundredth of a 10 cm one; this term weighs
    every wrongly ordered pair alike."""
    rank_pairs: int = 4096
    """Pixel pairs drawn per image for the rank term."""
    rank_min_gap_m: float = 0.01
    """Pairs whose true depth gap is at most this (metres) are not ranked."""
    rank_margin: float = 0.5
    """A pair stops costing once its predicted gap has the true sign and at least this fraction
    of the true gap (both standardised over the image's object pixels)."""


def masked_mean_std(x: torch.Tensor, mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-image mean and standard deviation of (B, H, W) `x` over `mask`, each (B,)."""
    n = mask.sum(dim=(1, 2)).clamp_min(1.0)
    mean = (x * mask).sum(dim=(1, 2)) / n
    var = (((x - mean[:, None, None]) ** 2) * mask).sum(dim=(1, 2)) / n
    return mean, var.clamp_min(0.0).sqrt()


def standardize(x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """`x` (B, H, W) shifted and scaled per image to zero mean, unit std over `mask`."""
    mean, std = masked_mean_std(x, mask)
    return (x - mean[:, None, None]) / (std[:, None, None] + _EPS)


def align_scale_shift(
    pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Least-squares scale s and shift t, each (B,), minimising sum_mask (s * pred + t - target)^2.

    Closed form of the 2x2 normal equations, differentiable. Images whose masked prediction is
    constant get s = 0 and t = mean target.
    """
    m = mask
    n = m.sum(dim=(1, 2)).clamp_min(1.0)
    mp = (pred * m).sum(dim=(1, 2)) / n
    mt = (target * m).sum(dim=(1, 2)) / n
    dp = (pred - mp[:, None, None]) * m
    dt = (target - mt[:, None, None]) * m
    var_p = (dp * dp).sum(dim=(1, 2)) / n
    cov = (dp * dt).sum(dim=(1, 2)) / n
    s = cov / (var_p + _EPS * (var_p.detach().mean() + _EPS))
    t = mt - s * mp
    return s, t


def ssi_mse_per_image(pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """(B,) masked MSE between the least-squares aligned prediction and the target."""
    s, t = align_scale_shift(pred, target, mask)
    residual = (s[:, None, None] * pred + t[:, None, None] - target) * mask
    n = mask.sum(dim=(1, 2)).clamp_min(1.0)
    return (residual**2).sum(dim=(1, 2)) / n


def ssi_mse(pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Mean over images of the masked MSE between the aligned prediction and the target."""
    return ssi_mse_per_image(pred, target, mask).mean()


def object_ssi_mse(
    pred: torch.Tensor, depth_m: torch.Tensor, objects: torch.Tensor, min_pixels: int
) -> torch.Tensor:
    """SSI MSE over object pixels only, target standardised over them; mean over the images with
    at least `min_pixels` such pixels (0 when there is none)."""
    keep = (objects.sum(dim=(1, 2)) >= min_pixels).to(pred.dtype)
    per_image = ssi_mse_per_image(pred, standardize(depth_m, objects), objects)
    return (per_image * keep).sum() / keep.sum().clamp_min(1.0)


def object_rank_loss(
    pred: torch.Tensor,
    depth_m: torch.Tensor,
    objects: torch.Tensor,
    weights: LossWeights,
    generator: torch.Generator | None = None,
) -> torch.Tensor:
    """Hinge loss on the depth order of random pairs of object pixels, mean over pairs.

    Pixels are drawn uniformly from each image's `objects` mask (with replacement). Prediction
    and depth are both standardised over the object pixels, so the term is invariant to the
    prediction's positive scale and shift but not to a sign flip (least-squares alignment would
    turn a reversed order right with a negative scale). A pair (i, j) whose true gap exceeds
    `rank_min_gap_m` in metres costs max(0, margin * |g| - sign(g) * (p_i - p_j)), with g and
    p_i - p_j the standardised true and predicted gaps. Images with fewer than
    `min_object_pixels` object pixels are left out; 0 when no image qualifies.
    """
    w = weights
    keep = objects.sum(dim=(1, 2)) >= w.min_object_pixels
    if not bool(keep.any()):
        return pred.new_zeros(())
    pred, depth_m, objects = pred[keep], depth_m[keep], objects[keep].to(pred.dtype)
    target = standardize(depth_m, objects).flatten(1)
    pred = standardize(pred, objects).flatten(1)
    depth_m = depth_m.flatten(1)
    idx = torch.multinomial(
        objects.flatten(1), 2 * w.rank_pairs, replacement=True, generator=generator
    )
    i, j = idx[:, : w.rank_pairs], idx[:, w.rank_pairs :]
    gap = target.gather(1, i) - target.gather(1, j)
    ranked = (depth_m.gather(1, i) - depth_m.gather(1, j)).abs() > w.rank_min_gap_m
    pred_gap = pred.gather(1, i) - pred.gather(1, j)
    hinge = torch.relu(w.rank_margin * gap.abs() - torch.sign(gap) * pred_gap) * ranked
    return hinge.sum() / ranked.sum().clamp_min(1)


def gradient_matching(
    pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor, scales: int = 4
) -> torch.Tensor:
    """Multi-scale gradient loss of the aligned residual R = s * pred + t - target (MiDaS).

    At each scale (the residual subsampled by 2^k), the mean over valid neighbour pairs of
    |dR/dx| + |dR/dy|; a pair counts only where both pixels are valid. Summed over scales.
    """
    s, t = align_scale_shift(pred, target, mask)
    residual = s[:, None, None] * pred + t[:, None, None] - target
    total = pred.new_zeros(())
    r, m = residual, mask
    for k in range(scales):
        if k > 0:
            r, m = r[:, ::2, ::2], m[:, ::2, ::2]
        mx = m[:, :, 1:] * m[:, :, :-1]
        my = m[:, 1:, :] * m[:, :-1, :]
        gx = (r[:, :, 1:] - r[:, :, :-1]).abs() * mx
        gy = (r[:, 1:, :] - r[:, :-1, :]).abs() * my
        n = (mx.sum(dim=(1, 2)) + my.sum(dim=(1, 2))).clamp_min(1.0)
        total = total + ((gx.sum(dim=(1, 2)) + gy.sum(dim=(1, 2))) / n).mean()
    return total


def correlation_loss(pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Mean over images of 1 - Pearson r between prediction and target over `mask`, in [0, 2]."""
    mp, sp = masked_mean_std(pred, mask)
    mt, st = masked_mean_std(target, mask)
    n = mask.sum(dim=(1, 2)).clamp_min(1.0)
    cov = ((pred - mp[:, None, None]) * (target - mt[:, None, None]) * mask).sum(dim=(1, 2)) / n
    r = cov / (sp * st + _EPS)
    return (1.0 - r).mean()


def relative_depth_loss(
    pred: torch.Tensor,
    depth_m: torch.Tensor,
    mask: torch.Tensor | None = None,
    weights: LossWeights | None = None,
    objects: torch.Tensor | None = None,
    generator: torch.Generator | None = None,
) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """Total training loss and its weighted terms.

    Args:
        pred: (B, H, W) or (B, 1, H, W) relative depth predicted by the network.
        depth_m: (B, H, W) ground-truth z-depth in metres; 0 marks an invalid pixel.
        mask: optional (B, H, W) bool/float of pixels to use, ANDed with depth_m > 0.
        weights: term weights; `LossWeights()` when None.
        objects: optional (B, H, W) bool of object pixels, for the object and rank terms (each
            left out when this is None or its weight is 0).
        generator: draws the rank term's pixel pairs (on the prediction's device); seed it for
            a reproducible loss.

    Returns:
        (loss, terms): the scalar total, and each weighted term (detached) by name.
    """
    w = weights or LossWeights()
    if pred.dim() == 4:
        pred = pred[:, 0]
    valid = (depth_m > 0).to(pred.dtype)
    if mask is not None:
        valid = valid * mask.to(pred.dtype)
    target = standardize(depth_m, valid)
    terms = {
        "ssi": w.ssi * ssi_mse(pred, target, valid),
        "gradient": w.gradient * gradient_matching(pred, target, valid, w.gradient_scales),
        "correlation": w.correlation * correlation_loss(pred, target, valid),
    }
    on_objects = None if objects is None else valid * objects.to(pred.dtype)
    if on_objects is not None and w.objects > 0:
        terms["objects"] = w.objects * object_ssi_mse(
            pred, depth_m, on_objects, w.min_object_pixels
        )
    if on_objects is not None and w.rank > 0:
        terms["rank"] = w.rank * object_rank_loss(pred, depth_m, on_objects, w, generator)
    loss = sum(terms.values())
    return loss, {k: v.detach() for k, v in terms.items()}
