"""The training loss: scale-and-shift invariance, sign convention, masking, alignment."""

from __future__ import annotations

import numpy as np
import torch

from rgbgrasp_agent.depth_prior.losses import (
    LossWeights,
    align_scale_shift,
    correlation_loss,
    relative_depth_loss,
    ssi_mse,
    standardize,
)


def _depth(b: int = 3, h: int = 24, w: int = 32) -> torch.Tensor:
    g = torch.Generator().manual_seed(0)
    rows = torch.linspace(0.4, 0.7, h)[:, None].expand(h, w)
    return rows + 0.05 * torch.rand(b, h, w, generator=g)


def test_loss_invariant_to_positive_scale_and_shift_of_prediction() -> None:
    depth = _depth()
    pred = torch.randn(depth.shape, generator=torch.Generator().manual_seed(1))
    base, terms = relative_depth_loss(pred, depth)
    for scale, shift in [(3.7, -2.0), (0.01, 5.0), (250.0, 0.3)]:
        other, other_terms = relative_depth_loss(scale * pred + shift, depth)
        torch.testing.assert_close(other, base, rtol=1e-4, atol=1e-5)
        for k in terms:
            torch.testing.assert_close(other_terms[k], terms[k], rtol=1e-4, atol=1e-5)


def test_affine_prediction_has_zero_ssi_and_a_flipped_one_is_penalised() -> None:
    depth = _depth()
    good, good_terms = relative_depth_loss(2.0 * depth + 1.0, depth)
    assert good_terms["ssi"] < 1e-6 and good_terms["gradient"] < 1e-3 and good < 1e-3
    flipped, flipped_terms = relative_depth_loss(-depth, depth)
    # Least squares alone accepts the sign flip; the correlation term is what rejects it.
    assert flipped_terms["ssi"] < 1e-6
    assert flipped_terms["correlation"] > 0.19 and flipped > 0.19


def test_invalid_and_masked_pixels_are_ignored() -> None:
    depth = _depth(b=1)
    pred = 3.0 * depth - 1.0
    depth_holes = depth.clone()
    depth_holes[:, :5] = 0.0
    pred_garbage = pred.clone()
    pred_garbage[:, :5] = 1e3  # only on pixels whose depth is invalid
    loss, _ = relative_depth_loss(pred_garbage, depth_holes)
    assert loss < 1e-3
    mask = torch.ones_like(depth)
    mask[:, -4:] = 0
    pred2 = pred.clone()
    pred2[:, -4:] = -50.0
    loss2, _ = relative_depth_loss(pred2, depth, mask=mask)
    assert loss2 < 1e-3


def test_alignment_matches_numpy_least_squares() -> None:
    g = torch.Generator().manual_seed(2)
    pred = torch.rand(2, 10, 12, generator=g)
    target = torch.rand(2, 10, 12, generator=g)
    mask = (torch.rand(2, 10, 12, generator=g) > 0.3).float()
    s, t = align_scale_shift(pred, target, mask)
    for i in range(2):
        m = mask[i].bool().numpy()
        a = np.stack([pred[i].numpy()[m], np.ones(m.sum())], 1)
        (s_ref, t_ref), *_ = np.linalg.lstsq(a, target[i].numpy()[m], rcond=None)
        np.testing.assert_allclose([float(s[i]), float(t[i])], [s_ref, t_ref], rtol=1e-4)


def test_ssi_equals_one_minus_r_squared_on_standardised_target() -> None:
    depth = _depth(b=2)
    mask = torch.ones_like(depth)
    target = standardize(depth, mask)
    pred = depth + 0.02 * torch.randn(depth.shape, generator=torch.Generator().manual_seed(3))
    r = 1.0 - correlation_loss(pred, target, mask)
    torch.testing.assert_close(ssi_mse(pred, target, mask), (1 - r**2), rtol=1e-3, atol=1e-5)


def test_object_term_sees_object_shape_that_the_image_terms_barely_weigh() -> None:
    depth = _depth(b=2)
    objects = torch.zeros_like(depth, dtype=torch.bool)
    objects[0, 8:16, 10:20] = True  # image 1 has no object: left out of the term
    depth[0][objects[0]] -= torch.linspace(0.02, 0.06, int(objects[0].sum()))
    w = LossWeights(objects=1.0)
    good, terms = relative_depth_loss(3.0 * depth + 2.0, depth, weights=w, objects=objects)
    assert terms["objects"] < 1e-5 and good < 1e-3
    # Flatten the object's internal shape: a small change over the whole image...
    flat = depth.clone()
    flat[0][objects[0]] = depth[0][objects[0]].mean()
    _, flat_terms = relative_depth_loss(flat, depth, weights=w, objects=objects)
    assert flat_terms["ssi"] < 0.01
    # ...but the whole error on the object pixels, where the term standardises the depth.
    assert flat_terms["objects"] > 0.9
    scaled, scaled_terms = relative_depth_loss(7.0 * flat - 1.0, depth, weights=w, objects=objects)
    torch.testing.assert_close(scaled_terms["objects"], flat_terms["objects"], rtol=1e-4, atol=1e-6)
    assert "objects" not in relative_depth_loss(flat, depth, objects=objects)[1]


def test_rank_term_counts_wrongly_ordered_object_pairs_whatever_their_gap() -> None:
    depth = _depth(b=2)
    objects = torch.zeros_like(depth, dtype=torch.bool)
    objects[:, 4:20, 6:26] = True
    # A staircase of 2 cm steps on the object: small gaps that squared errors barely weigh.
    steps = torch.arange(20, dtype=depth.dtype)[None, None, :] // 5
    depth[:, 4:20, 6:26] = 0.5 + 0.02 * steps
    w = LossWeights(rank=1.0, rank_pairs=2048)

    def rank(pred: torch.Tensor, seed: int = 0) -> torch.Tensor:
        g = torch.Generator().manual_seed(seed)
        return relative_depth_loss(pred, depth, weights=w, objects=objects, generator=g)[1]["rank"]

    assert rank(4.0 * depth - 1.0) < 1e-6
    # Scale and shift of the prediction change nothing; the same generator seed, the same pairs.
    reversed_steps = depth.clone()
    reversed_steps[:, 4:20, 6:26] = 0.5 + 0.02 * (3 - steps)
    bad = rank(reversed_steps)
    torch.testing.assert_close(rank(9.0 * reversed_steps + 3.0), bad, rtol=1e-4, atol=1e-6)
    assert bad > 0.5
    # Images with too few object pixels are left out: the term is 0, not NaN.
    few = LossWeights(rank=1.0, min_object_pixels=10_000)
    terms = relative_depth_loss(depth, depth, weights=few, objects=objects)[1]
    assert terms["rank"] == 0.0
    assert "rank" not in relative_depth_loss(depth, depth, objects=objects)[1]
