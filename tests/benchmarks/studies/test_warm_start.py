"""The warm-start plug-in (`benchmarks.studies.warm_start`): a round's first observation from
scratch, each later one continued from the previous NeRF, from scratch again after a reset; it
wraps the built-in NeRF reconstructor as a `--reconstructor` factory with `inner`."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from benchmarks.studies.warm_start import WarmStartReconstructor
from rgbgrasp_agent.grasping import make_detector
from rgbgrasp_agent.nerf import preset, synthetic
from rgbgrasp_agent.nerf.encodings import HashGridConfig
from rgbgrasp_agent.policy import GraspingAgent, make_agent
from rgbgrasp_agent.reconstruction.nerf import NerfReconstructor

WORKSPACE = ((0.30, -0.15, 0.0), (0.60, 0.15, 0.30))


@pytest.fixture(scope="module")
def obs():
    torch.set_num_threads(min(2, torch.get_num_threads()))
    h, w = 24, 32
    k = synthetic.intrinsics(w, h, fov_y_deg=52)
    poses = synthetic.circle(np.array([0.45, 0.0, 0.0]), 4, 360, radius=0.2, height=0.6)
    views, _ = synthetic.render_views(synthetic.Scene(), poses, k, h, w)
    return {"rgb": views.rgb, "cam2world_cv": views.cam2world_cv, "intrinsic_cv": k}


def _tiny_config():
    cfg = preset("rgbgrasp-no-rank")
    grid = HashGridConfig(num_levels=4, log2_hashmap_size=12, base_resolution=8, max_resolution=32)
    return dataclasses.replace(
        cfg,
        field=dataclasses.replace(cfg.field, grid=grid),
        trainer=dataclasses.replace(cfg.trainer, rays_per_batch=64),
    )


def test_warm_start_continues_the_rounds_previous_nerf_until_reset(obs):
    inner = NerfReconstructor(_tiny_config(), WORKSPACE, steps=3, cloud_stride=2)
    rec = WarmStartReconstructor(inner, warm_start_steps=1)
    first = rec.reconstruct(obs)
    second = rec.reconstruct(obs)
    assert len(first.model.history) == 3 and len(second.model.history) == 1
    assert second.cloud_stride == 2 and second.image_size == first.image_size  # inner's readout
    # the second started from the first: one step away from it, not from a fresh init
    fresh = NerfReconstructor(_tiny_config(), WORKSPACE, steps=1).reconstruct(obs).model
    table = first.model.field.encoding.table
    assert (second.model.field.encoding.table - table).abs().mean() < (
        fresh.field.encoding.table - table
    ).abs().mean()
    agent = GraspingAgent(rec, make_detector("antipodal"), WORKSPACE)
    agent.reset()  # a new round: from scratch again
    assert len(rec.reconstruct(obs).model.history) == 3
    with pytest.raises(ValueError, match="warm_start_steps"):
        WarmStartReconstructor(inner, warm_start_steps=0)


def test_the_factory_wraps_a_methods_own_nerf_reconstructor():
    agent = make_agent(
        "rgbgrasp-no-rank",
        WORKSPACE,
        reconstructor="benchmarks.studies.warm_start:warm_start",
        reconstructor_options={"steps": 7},
    )
    assert isinstance(agent.reconstructor, WarmStartReconstructor)
    assert agent.reconstructor.warm_start_steps == 100
    assert agent.reconstructor.inner.steps == 7  # the method's options go to its own
    assert agent.reconstructor.inner.nerf_config.name == "rgbgrasp-no-rank"
