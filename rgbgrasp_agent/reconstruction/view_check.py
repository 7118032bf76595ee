"""Whether a set of views holds anything a photometric fit can place a surface with.

A NeRF fitted to views without usable texture explains nothing: it puts density anywhere, and a
detector then grasps phantom surfaces in mid-air. Usable texture is structure beyond pixel
noise: what a surface projects is coherent over neighbouring pixels (smooth shading, edges, a
fine print alike), whereas noise (a sensor's, a capture of nothing) changes independently from
pixel to pixel. A fixed contrast number cannot tell them apart: dark noise spans more grey
levels than a dim scene does. A whiteness test does: in each channel of a view, less its
least-squares quadratic surface (shading across a blank wall, vignetting: no texture), the
correlation r of horizontally and of vertically neighbouring pixels is, for independent noise,
about normal with standard deviation 1 / sqrt(n) over n pixel pairs. A view holds structure
when |r| sqrt(n) exceeds `STRUCTURE_Z` for a channel and an axis, and the channel's variance
about its surface exceeds `STRUCTURE_FLOOR` (a uniform or black view holds none, and the
rounding of a smooth image to 8 bits leaves correlated steps of at most 1/12 grey level^2).
A fit places a surface by parallax, which needs the structure in at least two views
(`MIN_STRUCTURED_VIEWS`).

It judges single views, not their agreement: views that each hold structure but of different
scenes pass. `view_problem` is the check the NeRF reconstructor runs before it fits.
"""

from __future__ import annotations

import numpy as np

STRUCTURE_Z = 6.0
"""How many standard deviations of independent noise the neighbouring pixels' correlation must
lie from 0 (independent noise reaches it about once in 10^9 channels and axes)."""
STRUCTURE_FLOOR = 0.25
"""Grey levels^2 (0-255 scale) of variance about the shading surface that a view with
structure exceeds: three times the 1/12 that rounding to 8 bits can leave."""
MIN_STRUCTURED_VIEWS = 2
"""Views with structure a fit needs: surfaces are placed by parallax between views."""
FEATURELESS = "featureless_views"
"""The reason `view_problem` gives, and the reconstructors report as their failure."""


def structure_score(rgb: np.ndarray) -> np.ndarray:
    """(V,) per view, the largest over its channels and both image axes of |r| sqrt(n): the
    correlation r of the n pairs of neighbouring pixels along that axis, taken about the
    channel's least-squares quadratic surface over the image, in standard deviations of
    independent noise; 0 for a channel whose variance about that surface is at most
    `STRUCTURE_FLOOR`, and for views under 3 pixels a side. `rgb` (V, H, W, C) or (V, H, W),
    any numeric type, 0-255."""
    views = np.asarray(rgb, dtype=np.float64)
    if views.ndim == 3:
        views = views[..., None]
    v, h, w, c = views.shape
    if h < 3 or w < 3:
        return np.zeros(v)
    rows, cols = (
        a.ravel() for a in np.meshgrid(np.linspace(-1, 1, h), np.linspace(-1, 1, w), indexing="ij")
    )
    design = np.stack([np.ones(h * w), rows, cols, rows**2, rows * cols, cols**2], axis=1)
    flat = views.transpose(1, 2, 0, 3).reshape(h * w, v * c)
    flat = flat - design @ np.linalg.lstsq(design, flat, rcond=None)[0]
    residual = flat.reshape(h, w, v, c).transpose(2, 0, 1, 3)  # (V, H, W, C)
    variance = (residual**2).mean(axis=(1, 2))  # (V, C)
    scores = []
    for a, b in (
        (residual[:, :, :-1], residual[:, :, 1:]),  # horizontal neighbours
        (residual[:, :-1], residual[:, 1:]),  # vertical neighbours
    ):
        norm = np.sqrt((a * a).sum(axis=(1, 2)) * (b * b).sum(axis=(1, 2)))
        r = (a * b).sum(axis=(1, 2)) / np.maximum(norm, 1e-12)
        scores.append(np.abs(r) * np.sqrt(a.shape[1] * a.shape[2]))
    score = np.where(variance > STRUCTURE_FLOOR, np.maximum(*scores), 0.0)
    return score.max(axis=1)


def structured_views(rgb: np.ndarray) -> np.ndarray:
    """(V,) bool: which views of `rgb` (V, H, W, 3) hold structure beyond pixel noise
    (`structure_score` above `STRUCTURE_Z`)."""
    return structure_score(rgb) > STRUCTURE_Z


def view_problem(rgb: np.ndarray) -> str | None:
    """`FEATURELESS` when fewer than `MIN_STRUCTURED_VIEWS` views of `rgb` (V, H, W, 3) uint8
    hold structure a fit can use (black, uniform, shaded blank, noise without a scene); None
    otherwise."""
    return None if structured_views(rgb).sum() >= MIN_STRUCTURED_VIEWS else FEATURELESS
