"""Whether a set of views holds anything a photometric fit can place a surface with.

A NeRF fitted to views without usable texture explains nothing: it puts density anywhere, and a
detector then grasps phantom surfaces in mid-air. Usable texture is structure beyond pixel
noise: image content that is coherent over neighbouring pixels (what a surface projects), not
grey levels that change independently from pixel to pixel (sensor noise, a capture of
nothing). A fixed contrast number cannot tell them apart: dark noise spans more grey levels
than a dim scene does. What tells them apart is how variance behaves under averaging: the
k x k block means of independent noise of variance s^2 have variance s^2 / k^2, and the
residual about them s^2 (1 - 1 / k^2); a surface's texture survives the averaging. So each
channel of a view is split into its block means (coarse, less their best quadratic surface:
shading across a blank wall is no texture) and the residual (fine), and the view carries
structure when the coarse variance exceeds what the residual's noise explains by
`STRUCTURE_MARGIN` times, and by more than `STRUCTURE_FLOOR` (a uniform or black view holds
none). A fit places a surface by parallax, which needs the structure in at least two views
(`MIN_STRUCTURED_VIEWS`).

It judges single views, not their agreement: views that each hold structure but of different
scenes pass. `view_problem` is the check the NeRF reconstructor runs before it fits.
"""

from __future__ import annotations

import numpy as np

STRUCTURE_MARGIN = 4.0
"""How many times the block means' variance must exceed what independent pixel noise of the
view's residual variance would give them."""
STRUCTURE_FLOOR = 0.25
"""Grey levels^2 (0-255 scale) by which the block means' variance must exceed that margin:
three times the 1/12 that rounding to 8 bits can leave in a smooth image."""
MIN_STRUCTURED_VIEWS = 2
"""Views with structure a fit needs: surfaces are placed by parallax between views."""
FEATURELESS = "featureless_views"
"""The reason `view_problem` gives, and the reconstructors report as their failure."""


def block_size(height: int, width: int) -> int:
    """Side of the averaging blocks, pixels: 4, or less for views under 16 pixels a side, so
    that a view keeps 4 blocks a side where it can (`structure_excess` needs 3)."""
    return int(max(2, min(4, min(height, width) // 4)))


def structure_excess(rgb: np.ndarray) -> np.ndarray:
    """(V,) per view, the largest over its channels of: the variance of the k x k block means
    (`block_size`) about their least-squares quadratic surface, less `STRUCTURE_MARGIN` times
    what independent noise with the channel's residual variance would give them, grey
    levels^2 (0-255); -inf for a view under 6 pixels a side. Positive where a view holds
    structure beyond pixel noise. `rgb` (V, H, W, C) or (V, H, W), any numeric type, 0-255."""
    views = np.asarray(rgb, dtype=np.float64)
    if views.ndim == 3:
        views = views[..., None]
    v, h, w, c = views.shape
    k = block_size(h, w)
    hb, wb = h // k, w // k
    if hb < 3 or wb < 3:  # under 6 pixels a side: too few blocks to tell texture from shading
        return np.full(v, -np.inf)
    cropped = views[:, : hb * k, : wb * k]
    blocks = cropped.reshape(v, hb, k, wb, k, c)
    means = blocks.mean(axis=(2, 4))  # (V, hb, wb, C)
    # Shading across the view (a lit blank wall, vignetting) is no texture: the block means'
    # least-squares quadratic surface is taken out before their variance.
    rows, cols = (
        a.ravel()
        for a in np.meshgrid(np.linspace(-1, 1, hb), np.linspace(-1, 1, wb), indexing="ij")
    )
    design = np.stack([np.ones(hb * wb), rows, cols, rows**2, rows * cols, cols**2], axis=1)
    flat = means.transpose(1, 2, 0, 3).reshape(hb * wb, v * c)
    shading = design @ np.linalg.lstsq(design, flat, rcond=None)[0]
    coarse = ((flat - shading) ** 2).mean(axis=0).reshape(v, c)  # (V, C)
    residual = ((blocks - means[:, :, None, :, None]) ** 2).mean(axis=(1, 2, 3, 4))  # (V, C)
    noise_in_means = residual / (k * k - 1)  # independent noise: s^2 / k^2 of s^2 (1 - 1/k^2)
    return (coarse - STRUCTURE_MARGIN * noise_in_means).max(axis=1)


def structured_views(rgb: np.ndarray) -> np.ndarray:
    """(V,) bool: which views of `rgb` (V, H, W, 3) hold structure beyond pixel noise
    (`structure_excess` above `STRUCTURE_FLOOR`)."""
    return structure_excess(rgb) > STRUCTURE_FLOOR


def view_problem(rgb: np.ndarray) -> str | None:
    """`FEATURELESS` when fewer than `MIN_STRUCTURED_VIEWS` views of `rgb` (V, H, W, 3) uint8
    hold structure a fit can use (black, uniform, noise without a scene); None otherwise."""
    return None if structured_views(rgb).sum() >= MIN_STRUCTURED_VIEWS else FEATURELESS
