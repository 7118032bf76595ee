"""Stateless rendering: weights sum to at most 1, expected z-depth of a known plane, median depth
of a ray split between two surfaces."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from rgbgrasp_agent.nerf import synthetic
from rgbgrasp_agent.nerf.fields import trunc_exp
from rgbgrasp_agent.nerf.renderers import (
    compute_weights,
    render_accumulation,
    render_crossing_depth,
    render_depth,
    render_median_depth,
    render_rgb,
)
from rgbgrasp_agent.nerf.samplers import bin_deltas, sample_points, uniform_bins
from rgbgrasp_agent.nerf.views import Box, camera_rays, intersect_box
from rgbgrasp_task.depth_metrics import workspace_pixels


def test_weights_sum_to_at_most_one_and_match_closed_form():
    g = torch.Generator().manual_seed(0)
    sigma = torch.rand(64, 32, generator=g) * 50
    deltas = torch.rand(64, 32, generator=g) * 0.05
    w = compute_weights(sigma, deltas)
    acc = render_accumulation(w)
    assert torch.all(w >= 0) and torch.all(acc <= 1 + 1e-6)
    torch.testing.assert_close(acc, 1 - torch.exp(-(sigma * deltas).sum(-1)))


def test_rgb_composites_over_background():
    w = torch.tensor([[0.25, 0.25]])
    rgb = torch.tensor([[[1.0, 0.0, 0.0], [1.0, 0.0, 0.0]]])
    out = render_rgb(w, rgb, torch.tensor([0.0, 0.0, 1.0]))
    torch.testing.assert_close(out, torch.tensor([[0.5, 0.0, 0.5]]))


def test_depth_of_a_synthetic_plane_is_its_z_depth(workspace):
    """An opaque table at z = 0 rendered through the sampler and renderer gives the analytic
    z-depth (not the ray distance) to within one bin."""
    h, w = 24, 32
    k = synthetic.intrinsics(w, h, 52)
    pose = synthetic.approach_arc(np.array([0.45, 0, 0]), 3)[1]
    _, gt = synthetic.render(synthetic.Scene(), pose, k, h, w)
    box = Box.around(workspace)
    vv, uu = torch.meshgrid(torch.arange(h).float(), torch.arange(w).float(), indexing="ij")
    o, d = camera_rays(
        torch.tensor(pose).float(), torch.tensor(k).float(), uu.reshape(-1), vv.reshape(-1)
    )
    near, far, hit = intersect_box(o, d, box)
    bins = uniform_bins(near, far, 512, stratified=False)
    x = sample_points(o, d, bins)
    sigma = torch.where(x[..., 2] < 0, 1e5, 0.0)
    weights = compute_weights(sigma, bin_deltas(d, bins, box))
    depth = render_depth(weights, bins).view(h, w).numpy()
    mask = workspace_pixels(gt, pose, k, workspace)
    assert mask.sum() > 50
    bin_len = float(((far - near) / 512).max())
    assert np.abs(depth - gt)[mask].max() <= bin_len + 1e-5


def test_depth_of_an_empty_ray_is_its_far_end():
    bins = torch.linspace(0.2, 0.8, 9).view(1, -1)
    assert render_depth(torch.zeros(1, 8), bins).item() == pytest.approx(0.8)


def test_huge_raw_densities_stay_finite_through_rendering():
    """exp of a raw density past 88 overflows float32; the capped activation keeps the
    weights (and so the loss) finite, and the gradient still flows."""
    raw = torch.tensor([[0.0, 50.0, 100.0, 200.0]], requires_grad=True)
    sigma = trunc_exp(raw)
    assert torch.isfinite(sigma).all()
    weights = compute_weights(sigma, torch.full_like(sigma, 0.01))
    assert torch.isfinite(weights).all() and float(weights.sum()) == pytest.approx(1.0, abs=1e-3)
    weights.sum().backward()
    assert torch.isfinite(raw.grad).all()


def test_median_depth_picks_a_surface_where_the_expected_depth_floats_between():
    bins = torch.linspace(0.0, 3.0, 31).expand(3, 31)  # bins of 0.1
    w = torch.zeros(3, 30)
    w[0, 10], w[0, 20] = 0.4, 0.6  # a silhouette ray: some weight on the object, more behind
    w[1, 10] = 0.9  # one surface: its bin's midpoint, whatever the opacity
    median = render_median_depth(w, bins)
    expected = render_depth(w, bins)
    assert 1.1 < expected[0] < 2.0  # in the air between the two surfaces
    assert 2.0 <= median[0] <= 2.1  # inside the farther surface's bin, where the cdf passes 1/2
    torch.testing.assert_close(median[0], torch.tensor(2.0 + 0.1 * (0.1 / 0.6)))
    torch.testing.assert_close(median[1], torch.tensor(1.05))
    assert median[2] == 3.0  # no weight: the far end, as the expected depth


def test_first_opaque_depth_stops_at_a_faint_surface_in_front():
    # A reflection or a pane of glass: 0.3 of the light stops at 1 m, the rest at 2 m behind.
    bins = torch.linspace(0.0, 3.0, 31).expand(3, 31)
    w = torch.zeros(3, 30)
    w[0, 10], w[0, 20] = 0.3, 0.7
    w[1, 10] = 0.2  # too faint to be opaque: no crossing
    first = render_crossing_depth(w, bins, 0.25, normalize=False)
    assert render_median_depth(w, bins)[0] > 2.0  # the median is behind the faint surface
    torch.testing.assert_close(first[0], torch.tensor(1.0 + 0.1 * (0.25 / 0.3)))
    assert first[1] == 3.0 and first[2] == 3.0  # never 0.25 opaque: the far end
    torch.testing.assert_close(render_crossing_depth(w, bins, 0.5), render_median_depth(w, bins))
