"""A tiny NeRF setting the reconstructor tests and the warm-start plug-in's tests share: four
24 x 32 views around the synthetic scene, and a small hash grid, so a fit takes seconds."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import torch

from rgbgrasp_agent.nerf import NerfConfig, preset, synthetic
from rgbgrasp_agent.nerf.encodings import HashGridConfig

TINY_NERF_WORKSPACE = ((0.30, -0.15, 0.0), (0.60, 0.15, 0.30))
"""(lower corner, upper corner) of the synthetic scene's workspace, metres."""


def tiny_nerf_observation() -> dict[str, Any]:
    """`rgb`, `cam2world_cv` and `intrinsic_cv` of four 24 x 32 views of `synthetic.Scene()`
    on a 0.2 m circle 0.6 m up; caps torch at two threads."""
    torch.set_num_threads(min(2, torch.get_num_threads()))
    h, w = 24, 32
    k = synthetic.intrinsics(w, h, fov_y_deg=52)
    poses = synthetic.circle(np.array([0.45, 0.0, 0.0]), 4, 360, radius=0.2, height=0.6)
    views, _ = synthetic.render_views(synthetic.Scene(), poses, k, h, w)
    return {"rgb": views.rgb, "cam2world_cv": views.cam2world_cv, "intrinsic_cv": k}


def tiny_nerf_config() -> NerfConfig:
    """The `rgbgrasp-no-rank` preset with a 4-level grid of 2^12 entries and 64 rays a step."""
    cfg = preset("rgbgrasp-no-rank")
    grid = HashGridConfig(num_levels=4, log2_hashmap_size=12, base_resolution=8, max_resolution=32)
    return dataclasses.replace(
        cfg,
        field=dataclasses.replace(cfg.field, grid=grid),
        trainer=dataclasses.replace(cfg.trainer, rays_per_batch=64),
    )
