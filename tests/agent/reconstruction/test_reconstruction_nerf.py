"""The NeRF reconstructor: a NeRF fitted from scratch per observation, read as a cloud and depth
maps; fits kept in a cache; options removed from the library refused by name."""

from __future__ import annotations

import dataclasses
import inspect

import numpy as np
import pytest
import torch

from rgbgrasp_agent.grasping import make_detector
from rgbgrasp_agent.policy import GraspingAgent
from rgbgrasp_agent.reconstruction.nerf import READOUT_OPTIONS, NerfReconstructor
from tests.tiny_nerf import TINY_NERF_WORKSPACE, tiny_nerf_config, tiny_nerf_observation


@pytest.fixture(scope="module")
def obs():
    return tiny_nerf_observation()


def test_from_scratch_every_time_and_removed_options_are_refused_by_name(obs):
    rec = NerfReconstructor(tiny_nerf_config(), TINY_NERF_WORKSPACE, steps=2)
    rec.reconstruct(obs)
    assert len(rec.reconstruct(obs).model.history) == 2
    for option, value in NerfReconstructor.settings_removed.items():
        with pytest.raises(TypeError, match=f"unknown option {option} .*96f0e41"):
            NerfReconstructor(tiny_nerf_config(), TINY_NERF_WORKSPACE, **{option: value})
    with pytest.raises(ValueError, match="change_focus_fraction"):
        NerfReconstructor(
            tiny_nerf_config(), TINY_NERF_WORKSPACE, **{"trainer.change_focus_fraction": 0.5}
        )


def test_cloud_and_depth_maps_use_the_chosen_depth_estimate(obs):
    rec = NerfReconstructor(tiny_nerf_config(), TINY_NERF_WORKSPACE, steps=2).reconstruct(obs)
    assert rec.depth_estimate == "median"
    median = rec.depth_maps(stride=4)[0]
    rec.depth_estimate = "expected"
    expected = rec.depth_maps(stride=4)[0]
    assert median.shape == expected.shape and not np.array_equal(median, expected)
    rec.depth_estimate = "first-opaque"
    first = rec.depth_maps(stride=4)[0]
    both = (first > 0) & (median > 0)
    # A ray is a quarter opaque no later than it is half its weight's way through.
    assert both.any() and (first[both] <= median[both] + 1e-5).all()
    # the cloud reads the same depth, at its stride and opacity floor
    cloud_depth = rec.cloud_depth(rec.cloud_renders()[0], rec.cam2world_cv[0])
    np.testing.assert_array_equal(cloud_depth > 0, rec.cloud_renders()[0]["accumulation"] >= 0.7)
    assert rec.readout("expected").depth_estimate == "expected"
    assert rec.readout("expected")._renders is rec._renders  # rendered once
    for bad in ("mode", "median-or-front"):
        with pytest.raises(ValueError, match="depth_estimate"):
            NerfReconstructor(tiny_nerf_config(), TINY_NERF_WORKSPACE, depth_estimate=bad)


def test_featureless_views_give_no_grasp_with_a_reason_and_no_training():
    from rgbgrasp_agent.policy import make_agent
    from rgbgrasp_agent.reconstruction.nerf import NoReconstruction

    poses = np.stack([np.eye(4)] * 3)
    poses[:, :3, :3] = np.diag([1.0, -1.0, -1.0])
    poses[:, :3, 3] = [0.45, 0.0, 0.5]
    k = np.array([[40.0, 0.0, 15.5], [0.0, 40.0, 11.5], [0.0, 0.0, 1.0]])
    black = {"rgb": np.zeros((3, 24, 32, 3), np.uint8), "cam2world_cv": poses, "intrinsic_cv": k}
    agent = make_agent("rgbgrasp-no-rank", TINY_NERF_WORKSPACE)
    plan = agent.decide(black)
    assert plan.action["no_grasp"] == 1 and plan.no_grasp_reason == "featureless_views"
    assert isinstance(plan.reconstruction, NoReconstruction)
    assert plan.timing["reconstruct_s"] < 1.0  # refused up front, not trained
    assert all(not d.any() for d in plan.depth_maps(2).values())


def test_a_fit_cache_returns_the_same_model_and_marks_the_decision_reused(obs, tmp_path):
    trained = NerfReconstructor(
        tiny_nerf_config(), TINY_NERF_WORKSPACE, steps=3, fit_cache=tmp_path
    )
    first = trained.reconstruct(obs)
    assert not first.reused and len(list(tmp_path.glob("*.pt"))) == 1
    again = NerfReconstructor(tiny_nerf_config(), TINY_NERF_WORKSPACE, steps=3, fit_cache=tmp_path)
    second = again.reconstruct(obs)
    assert second.reused
    np.testing.assert_array_equal(second.surface_points(), first.surface_points())
    # What only reads a fit (READOUT_OPTIONS) loads it too.
    readout = {"cloud_stride": 2, "depth_estimate": "first-opaque"}
    assert set(readout) < set(READOUT_OPTIONS)
    assert set(READOUT_OPTIONS) <= set(inspect.signature(NerfReconstructor).parameters)
    read = NerfReconstructor(
        tiny_nerf_config(), TINY_NERF_WORKSPACE, steps=3, fit_cache=tmp_path, **readout
    )
    loaded = read.reconstruct(obs)
    assert loaded.reused and loaded.depth_estimate == "first-opaque"
    assert {k: v.shape for k, v in loaded.depth_maps(4).items()} == {
        k: v.shape for k, v in second.depth_maps(4).items()
    }
    # Another step count, or other views, is another fit.
    other = NerfReconstructor(tiny_nerf_config(), TINY_NERF_WORKSPACE, steps=2, fit_cache=tmp_path)
    assert not other.reconstruct(obs).reused
    flipped = {**obs, "rgb": obs["rgb"][:, ::-1].copy()}
    assert not again.reconstruct(flipped).reused
    assert len(list(tmp_path.glob("*.pt"))) == 3
    agent = GraspingAgent(again, make_detector("antipodal"), TINY_NERF_WORKSPACE)
    assert agent.decide(obs).timing["reconstruction_reused"] == 1.0
    fresh = GraspingAgent(
        NerfReconstructor(tiny_nerf_config(), TINY_NERF_WORKSPACE, steps=1),
        make_detector("antipodal"),
        TINY_NERF_WORKSPACE,
    )
    assert "reconstruction_reused" not in fresh.decide(obs).timing


def test_a_fits_key_does_not_depend_on_torch_threads():
    """The shipped prior's depth on the first view enters the key; computed with the process's
    own thread count, its last bits (and the key) changed between one and two threads at this
    image size."""

    from rgbgrasp_agent.reconstruction.fit_cache import fit_key
    from rgbgrasp_agent.reconstruction.nerf import load_shipped_prior

    prior = load_shipped_prior()
    rgb = np.random.default_rng(0).integers(0, 255, (1, 240, 320, 3), dtype=np.uint8)
    poses, k = np.eye(4)[None], np.eye(3)
    threads = torch.get_num_threads()
    keys = []
    try:
        for n in (1, 2):
            torch.set_num_threads(n)
            keys.append(fit_key(rgb, poses, k, "config", 300, prior))
    finally:
        torch.set_num_threads(threads)
    assert keys[0] == keys[1]
    assert torch.get_num_threads() == threads
    assert fit_key(rgb, poses, k, "config", 200, prior) != keys[0]


def test_a_fit_made_before_a_setting_existed_keeps_its_key_for_what_it_got():
    """`NerfConfig.mlp_backend` was added with the fused kernel as its default; the fits made
    before it ran PyTorch's layers and were keyed by a repr without it."""
    from rgbgrasp_agent.reconstruction.fit_cache import config_key_text, fit_key

    cfg = tiny_nerf_config()
    torch_layers = dataclasses.replace(cfg, mlp_backend="torch")
    shown = repr(torch_layers)
    before = shown.replace(", mlp_backend='torch'", "")
    assert before != shown and config_key_text(torch_layers) == before
    assert config_key_text(cfg) == repr(cfg)  # other values stay in the key
    assert config_key_text("config") == "'config'"
    rgb, poses, k = np.zeros((1, 4, 4, 3), np.uint8), np.eye(4)[None], np.eye(3)
    assert fit_key(rgb, poses, k, torch_layers, 3, None) != fit_key(rgb, poses, k, cfg, 3, None)
