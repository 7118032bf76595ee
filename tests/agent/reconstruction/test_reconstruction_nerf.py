"""The NeRF reconstructor: from scratch per observation, or warm-started within a round."""

from __future__ import annotations

import dataclasses
import inspect

import numpy as np
import pytest
import torch

from rgbgrasp_agent.grasping import make_detector
from rgbgrasp_agent.nerf import preset, synthetic
from rgbgrasp_agent.nerf.encodings import HashGridConfig
from rgbgrasp_agent.policy import GraspingAgent
from rgbgrasp_agent.reconstruction.nerf import READOUT_OPTIONS, NerfReconstructor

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
    rec = NerfReconstructor(_tiny_config(), WORKSPACE, steps=3, warm_start_steps=1)
    first = rec.reconstruct(obs).model
    second = rec.reconstruct(obs).model
    assert len(first.history) == 3 and len(second.history) == 1
    # the second started from the first: one step away from it, not from a fresh init
    fresh = NerfReconstructor(_tiny_config(), WORKSPACE, steps=1).reconstruct(obs).model
    table = first.field.encoding.table
    assert (second.field.encoding.table - table).abs().mean() < (
        fresh.field.encoding.table - table
    ).abs().mean()
    agent = GraspingAgent(rec, make_detector("antipodal"), WORKSPACE)
    agent.reset()  # a new round: from scratch again
    assert len(rec.reconstruct(obs).model.history) == 3


def test_from_scratch_by_default_and_bad_warm_steps_are_rejected(obs):
    rec = NerfReconstructor(_tiny_config(), WORKSPACE, steps=2)
    rec.reconstruct(obs)
    assert len(rec.reconstruct(obs).model.history) == 2
    with pytest.raises(ValueError, match="warm_start_steps"):
        NerfReconstructor(_tiny_config(), WORKSPACE, warm_start_steps=0)


def test_cloud_and_depth_maps_use_the_chosen_depth_estimate(obs):
    rec = NerfReconstructor(_tiny_config(), WORKSPACE, steps=2).reconstruct(obs)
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
    rec.depth_estimate = "median-or-front"
    front = rec.depth_maps(stride=4)[0]
    # each ray reports one of the two, never anything between
    valid = (front > 0) & both
    assert valid.any()
    assert np.all(np.isclose(front[valid], median[valid]) | np.isclose(front[valid], first[valid]))
    with pytest.raises(ValueError, match="depth_estimate"):
        NerfReconstructor(_tiny_config(), WORKSPACE, depth_estimate="mode")


def test_featureless_views_give_no_grasp_with_a_reason_and_no_training():
    from rgbgrasp_agent.policy import make_agent
    from rgbgrasp_agent.reconstruction.nerf import NoReconstruction, featureless_views

    poses = np.stack([np.eye(4)] * 3)
    poses[:, :3, :3] = np.diag([1.0, -1.0, -1.0])
    poses[:, :3, 3] = [0.45, 0.0, 0.5]
    k = np.array([[40.0, 0.0, 15.5], [0.0, 40.0, 11.5], [0.0, 0.0, 1.0]])
    black = {"rgb": np.zeros((3, 24, 32, 3), np.uint8), "cam2world_cv": poses, "intrinsic_cv": k}
    agent = make_agent("rgbgrasp-no-rank", WORKSPACE)
    plan = agent.decide(black)
    assert plan.action["no_grasp"] == 1 and plan.no_grasp_reason == "featureless_views"
    assert isinstance(plan.reconstruction, NoReconstruction)
    assert plan.timing["reconstruct_s"] < 1.0  # refused up front, not trained
    assert all(not d.any() for d in plan.depth_maps(2).values())
    textured = np.random.default_rng(0).integers(0, 255, (3, 24, 32, 3), dtype=np.uint8)
    assert not featureless_views(textured)


def test_obstacle_points_mark_fronts_before_the_cloud_and_reach_the_detector(obs):
    from rgbgrasp_task.frames import backproject

    plain = NerfReconstructor(_tiny_config(), WORKSPACE, steps=3).reconstruct(obs)
    assert plain.obstacle_points(WORKSPACE).shape == (0, 3)
    # The cloud is the depth render_depth gives, rendered once for cloud and obstacles.
    expected = np.concatenate(
        [
            backproject(
                plain.model.render_depth(pose, plain.intrinsic_cv, 24, 32, 4, 0.7, "median"),
                pose,
                plain.intrinsic_cv,
                4,
            )
            for pose in plain.cam2world_cv
        ]
    )
    np.testing.assert_array_equal(plain.surface_points(), expected)

    rec = NerfReconstructor(_tiny_config(), WORKSPACE, steps=3, obstacle_gap_m=0.0)
    fronts = rec.reconstruct(obs)
    np.testing.assert_array_equal(fronts.surface_points(), expected)  # the same seed's NeRF
    obstacles = fronts.obstacle_points(WORKSPACE)
    assert len(obstacles) > 0 and np.isfinite(obstacles).all()
    fronts.obstacle_gap_m = 1.0  # only rays that gave the cloud nothing are left
    assert len(fronts.obstacle_points(WORKSPACE)) < len(obstacles)

    agent = GraspingAgent(rec, make_detector("antipodal"), WORKSPACE)
    fronts.obstacle_gap_m = 0.0
    scene = agent.scene_estimate(fronts, obs)
    np.testing.assert_array_equal(scene.obstacle_cloud.points, obstacles)
    with pytest.raises(ValueError, match="obstacle_gap_m"):
        NerfReconstructor(_tiny_config(), WORKSPACE, obstacle_gap_m=-0.01)


def test_depth_reconstructions_give_the_detector_no_obstacle_cloud(obs):
    from rgbgrasp_agent.policy import make_agent

    agent = make_agent("gt-depth", WORKSPACE)
    depth = {**obs, "gt_depth": np.full((4, 24, 32), 0.5, np.float32)}
    scene = agent.scene_estimate(agent.reconstructor.reconstruct(depth), obs)
    assert scene.obstacle_cloud is None


def test_the_nerfs_density_per_metre_reaches_the_scene_and_depth_gives_none(obs):
    rec = NerfReconstructor(_tiny_config(), WORKSPACE, steps=3).reconstruct(obs)
    model = rec.model
    inside = np.array([[0.45, 0.0, 0.05], [0.35, 0.1, 0.2]])
    below_table = np.array([[0.45, 0.0, -0.01]])
    outside = np.array([[0.45, 0.0, 1.0], [2.0, 0.0, 0.05]])
    with torch.no_grad():
        field = model.field.density(torch.as_tensor(inside, dtype=torch.float32)).numpy()
    np.testing.assert_allclose(rec.density_per_m(inside), field / model.box.scale, rtol=1e-6)
    assert rec.density_per_m(below_table)[0] >= model.config.solid_table_density / model.box.scale
    np.testing.assert_array_equal(rec.density_per_m(outside), 0.0)

    agent = GraspingAgent(NerfReconstructor(_tiny_config(), WORKSPACE, steps=3), None, WORKSPACE)
    scene = agent.scene_estimate(rec, obs)
    assert scene.has_density
    np.testing.assert_array_equal(scene.density(inside), rec.density_per_m(inside))
    assert scene.alternative_names == () and not scene.cloud_built

    from rgbgrasp_agent.policy import make_agent

    depth_agent = make_agent("gt-depth", WORKSPACE)
    depth = {**obs, "gt_depth": np.full((4, 24, 32), 0.5, np.float32)}
    assert not depth_agent.scene_estimate(
        depth_agent.reconstructor.reconstruct(depth), obs
    ).has_density


def test_a_fit_cache_returns_the_same_model_and_marks_the_decision_reused(obs, tmp_path):
    trained = NerfReconstructor(_tiny_config(), WORKSPACE, steps=3, fit_cache=tmp_path)
    first = trained.reconstruct(obs)
    assert not first.reused and len(list(tmp_path.glob("*.pt"))) == 1
    again = NerfReconstructor(_tiny_config(), WORKSPACE, steps=3, fit_cache=tmp_path)
    second = again.reconstruct(obs)
    assert second.reused
    np.testing.assert_array_equal(second.surface_points(), first.surface_points())
    # What only reads a fit (READOUT_OPTIONS) loads it too.
    readout = {"cloud_stride": 2, "depth_estimate": "first-opaque", "obstacle_gap_m": 0.01}
    readout["front_over_table_m"] = 0.005
    assert set(readout) < set(READOUT_OPTIONS)
    assert set(READOUT_OPTIONS) <= set(inspect.signature(NerfReconstructor).parameters)
    read = NerfReconstructor(_tiny_config(), WORKSPACE, steps=3, fit_cache=tmp_path, **readout)
    loaded = read.reconstruct(obs)
    assert loaded.reused and loaded.front_over_table_m == 0.005
    assert {k: v.shape for k, v in loaded.depth_maps(4).items()} == {
        k: v.shape for k, v in second.depth_maps(4).items()
    }
    # Another step count, or other views, is another fit.
    other = NerfReconstructor(_tiny_config(), WORKSPACE, steps=2, fit_cache=tmp_path)
    assert not other.reconstruct(obs).reused
    flipped = {**obs, "rgb": obs["rgb"][:, ::-1].copy()}
    assert not again.reconstruct(flipped).reused
    assert len(list(tmp_path.glob("*.pt"))) == 3
    agent = GraspingAgent(again, make_detector("antipodal"), WORKSPACE)
    assert agent.decide(obs).timing["reconstruction_reused"] == 1.0
    fresh = GraspingAgent(
        NerfReconstructor(_tiny_config(), WORKSPACE, steps=1), make_detector("antipodal"), WORKSPACE
    )
    assert "reconstruction_reused" not in fresh.decide(obs).timing
    with pytest.raises(ValueError, match="warm_start_steps"):
        NerfReconstructor(_tiny_config(), WORKSPACE, fit_cache=tmp_path, warm_start_steps=5)


def test_consensus_seeds_make_the_other_fits_clouds_obstacle_points(obs, tmp_path):
    """Each consensus seed is one more fit of the same views, trained with that seed (cached
    like the first); the obstacle points are their clouds, and the cloud stays the first's."""
    alone = NerfReconstructor(_tiny_config(), WORKSPACE, steps=3).reconstruct(obs)
    assert len(alone.obstacle_points(WORKSPACE)) == 0
    rec = NerfReconstructor(
        _tiny_config(), WORKSPACE, steps=3, consensus_seeds=[1], fit_cache=tmp_path
    )
    both = rec.reconstruct(obs)
    assert not both.reused and len(list(tmp_path.glob("*.pt"))) == 2
    np.testing.assert_array_equal(both.point_cloud(WORKSPACE), alone.point_cloud(WORKSPACE))
    seed_1 = NerfReconstructor(
        dataclasses.replace(
            _tiny_config(), trainer=dataclasses.replace(_tiny_config().trainer, seed=1)
        ),
        WORKSPACE,
        steps=3,
    ).reconstruct(obs)
    other = seed_1.point_cloud(WORKSPACE)
    assert len(other) > 0
    assert not np.array_equal(other, alone.point_cloud(WORKSPACE))
    np.testing.assert_array_equal(both.obstacle_points(WORKSPACE), other)
    assert rec.reconstruct(obs).reused  # both fits from the cache now
    for bad in ([0], [1, 1]):
        with pytest.raises(ValueError, match="consensus_seeds"):
            NerfReconstructor(_tiny_config(), WORKSPACE, consensus_seeds=bad)


def test_front_over_table_reads_the_front_only_where_the_depth_ends_on_the_table():
    """A camera 0.5 m above the table looking straight down: the centre pixel's median on the
    table with a front 5 cm above it reads the front; a median on an object, a front within
    `FRONT_MIN_GAP_M` of the median, or a ray that never became opaque keep the median."""
    from rgbgrasp_agent.reconstruction.nerf import front_over_table

    pose = np.diag([1.0, -1.0, -1.0, 1.0])
    pose[2, 3] = 0.5
    k = np.array([[100.0, 0.0, 0.0], [0.0, 100.0, 0.0], [0.0, 0.0, 1.0]])  # pixel (0, 0) central
    cases = [  # median, front, accumulation -> read
        (0.5, 0.45, 1.0, 0.45),  # glass over the table
        (0.45, 0.40, 1.0, 0.45),  # the median on an object 5 cm up
        (0.5, 0.495, 1.0, 0.5),  # front and median together: bare table
        (0.5, 0.45, 0.2, 0.5),  # never opaque enough
    ]
    for median, front, acc, read in cases:
        out = front_over_table(
            np.full((1, 1), median), np.full((1, 1), front), np.full((1, 1), acc), pose, k, 1, 0.005
        )
        assert out[0, 0] == pytest.approx(read), (median, front, acc)
    with pytest.raises(ValueError, match="front_over_table_m"):
        NerfReconstructor(_tiny_config(), WORKSPACE, front_over_table_m=-0.01)


def test_front_over_table_regions_smaller_than_asked_keep_the_median():
    """A lone ray's front over the table is read with the default 1 and left out with 4; a 2 x 2
    patch of them (glass) is read either way."""
    from rgbgrasp_agent.reconstruction.nerf import front_over_table

    pose = np.diag([1.0, -1.0, -1.0, 1.0])
    pose[2, 3] = 0.5
    k = np.array([[1e6, 0.0, 0.0], [0.0, 1e6, 0.0], [0.0, 0.0, 1.0]])  # every ray straight down
    median = np.full((4, 6), 0.5)
    front = median.copy()
    front[0, 0] = 0.45  # a lone front
    front[2:4, 3:5] = 0.45  # a patch
    acc = np.ones_like(median)
    every = front_over_table(median, front, acc, pose, k, 1, 0.005)
    np.testing.assert_array_equal(every, front.astype(np.float32))
    patches = front_over_table(median, front, acc, pose, k, 1, 0.005, min_region_px=4)
    assert patches[0, 0] == 0.5 and np.all(patches[2:4, 3:5] == np.float32(0.45))
    with pytest.raises(ValueError, match="front_min_region_px"):
        NerfReconstructor(_tiny_config(), WORKSPACE, front_min_region_px=0)


def test_a_fits_key_does_not_depend_on_torch_threads():
    """The shipped prior's depth on the first view enters the key; computed with the process's
    own thread count, its last bits (and the key) changed between one and two threads at this
    image size."""
    import torch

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
    before it ran PyTorch's layers and were keyed by a repr without it. Settings of the configs
    it holds are left out alike (`TrainerConfig`'s off-table focus, added off)."""
    from rgbgrasp_agent.reconstruction.fit_cache import config_key_text, fit_key

    cfg = _tiny_config()
    torch_layers = dataclasses.replace(cfg, mlp_backend="torch")
    shown = repr(torch_layers)
    before = shown.replace(", mlp_backend='torch'", "")
    # the trainer's off-table focus came later still, off by default: left out of the key too
    added = ", off_table_focus_fraction=0.0, off_table_color_threshold=0.02"
    assert added in shown
    assert before != shown and config_key_text(torch_layers) == before.replace(added, "")
    assert config_key_text(cfg) == repr(cfg).replace(added, "")  # other values stay in the key
    focused = dataclasses.replace(
        cfg, trainer=dataclasses.replace(cfg.trainer, off_table_focus_fraction=0.5)
    )
    assert "off_table_focus_fraction=0.5" in config_key_text(focused)
    assert config_key_text("config") == "'config'"
    rgb, poses, k = np.zeros((1, 4, 4, 3), np.uint8), np.eye(4)[None], np.eye(3)
    assert fit_key(rgb, poses, k, torch_layers, 3, None) != fit_key(rgb, poses, k, cfg, 3, None)
    assert fit_key(rgb, poses, k, focused, 3, None) != fit_key(rgb, poses, k, cfg, 3, None)


def test_agreement_readouts_reach_the_agreeing_detector_as_other_readings(obs, tmp_path):
    """Each agreement readout is the same fit read with another depth, rendered once; the
    agent hands them to the detector as the scene's other readings, and they do not change
    which fit a cache finds."""
    plain = NerfReconstructor(_tiny_config(), WORKSPACE, steps=3, fit_cache=tmp_path)
    alone = plain.reconstruct(obs)
    assert alone.alternative_clouds(WORKSPACE) == {}
    rec = NerfReconstructor(
        _tiny_config(),
        WORKSPACE,
        steps=3,
        fit_cache=tmp_path,
        agreement_readouts=["first-opaque", "expected"],
    )
    both = rec.reconstruct(obs)
    assert both.reused  # a readout option: the same fit
    clouds = both.alternative_clouds(WORKSPACE)
    assert list(clouds) == ["first-opaque", "expected"]
    first_opaque = NerfReconstructor(
        _tiny_config(), WORKSPACE, steps=3, fit_cache=tmp_path, depth_estimate="first-opaque"
    ).reconstruct(obs)
    np.testing.assert_array_equal(clouds["first-opaque"](), first_opaque.point_cloud(WORKSPACE))
    np.testing.assert_array_equal(both.point_cloud(WORKSPACE), alone.point_cloud(WORKSPACE))
    assert both.readout("expected")._renders is both._renders  # rendered once

    agent = GraspingAgent(rec, make_detector("agreeing"), WORKSPACE)
    plan = agent.decide(obs)
    scene = plan.scene
    assert scene.alternative_names == ("first-opaque", "expected")
    counts = agent.detector.last_counts
    assert plan.num_grasps == (counts["agreed"] or counts["grasps"])
    np.testing.assert_array_equal(
        scene.alternative("first-opaque").cloud.points, clouds["first-opaque"]()
    )
    with pytest.raises(ValueError, match="agreement_readouts"):
        GraspingAgent(plain, make_detector("agreeing"), WORKSPACE).decide(obs)
    for bad in (["median"], ["depth"], ["expected", "expected"]):
        with pytest.raises(ValueError, match="agreement_readouts"):
            NerfReconstructor(_tiny_config(), WORKSPACE, agreement_readouts=bad)
