"""Rendered pairs: synthetic ground truth, shards that resume, camera poses, training items."""

from __future__ import annotations

import numpy as np
import torch

from benchmarks.depth_prior.depth_prior_data import (
    DatasetConfig,
    generate,
    look_at_with_roll,
    random_poses_around,
)
from rgbgrasp_agent.depth_prior.dataset import DepthPairs
from rgbgrasp_task.workspace import Workspace


def test_synthetic_depth_is_metric_and_sees_transparent_objects_solid(scene_320x240) -> None:
    depth, seg = scene_320x240["depth_m"], scene_320x240["segmentation"]
    assert depth.dtype == np.float32 and depth.shape == (2, 240, 320)
    valid = depth > 0
    assert valid.mean() > 0.95
    # The camera is 0.35-0.75 m from a point of the workspace; the table fills the view.
    assert 0.15 < np.median(depth[valid]) < 1.5
    # Objects stand on the table, so they are nearer than the table pixels around them.
    for v in range(2):
        for i in np.unique(seg[v])[1:]:
            obj = seg[v] == i
            if obj.sum() < 50:
                continue
            ys, xs = np.nonzero(obj)
            box = np.zeros_like(obj)
            box[max(ys.min() - 8, 0) : ys.max() + 9, max(xs.min() - 8, 0) : xs.max() + 9] = True
            ring = box & (seg[v] == 0) & valid[v]
            if ring.sum() > 50:
                assert np.median(depth[v][obj]) < np.median(depth[v][ring]) + 0.02


def test_transparent_object_depth_is_not_the_table_behind() -> None:
    from rgbgrasp_agent.depth_prior.synthetic import SyntheticSceneConfig, SyntheticSceneRenderer

    r = SyntheticSceneRenderer(
        Workspace(), (96, 128), SyntheticSceneConfig(materials="transparent")
    )
    rgb, depth, seg = r.render_scene(seed=5, num_views=2)
    assert (seg > 0).sum() > 200
    # Transparent geoms would let the depth buffer through to the table if they were not made
    # solid; with them solid, object pixels sit clearly above the table plane's depth range.
    obj = seg > 0
    assert np.percentile(depth[obj], 50) < np.percentile(depth[~obj & (depth > 0)], 50)


def test_shards_are_reproducible_and_generation_resumes(tmp_path) -> None:
    cfg = DatasetConfig(
        out=str(tmp_path / "a"),
        source="synthetic",
        num_shards=2,
        scenes_per_shard=1,
        synthetic_views_per_scene=2,
        image_height=48,
        image_width=64,
        seed=3,
    )
    paths = generate(cfg, log=False)
    assert [p.name for p in paths] == ["shard_00000.npz", "shard_00001.npz"]
    first = np.load(paths[1])["rgb"]
    paths[1].unlink()
    generate(cfg, log=False)  # re-renders only the missing shard, identically
    np.testing.assert_array_equal(np.load(paths[1])["rgb"], first)
    with np.load(paths[0]) as z:
        assert z["rgb"].shape == (2, 48, 64, 3) and z["depth_m"].dtype == np.float32
        assert z["segmentation"].dtype == np.int16 and z["material"].shape == (2,)
    assert (tmp_path / "a" / "dataset.json").exists()


def test_look_at_is_an_opencv_pose_aimed_at_the_target() -> None:
    eye, target = np.array([0.2, -0.3, 0.5]), np.array([0.45, 0.0, 0.05])
    T = look_at_with_roll(eye, target, roll_rad=0.3)
    R = T[:3, :3]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) > 0.999
    forward = (target - eye) / np.linalg.norm(target - eye)
    np.testing.assert_allclose(R[:, 2], forward, atol=1e-12)
    # Without roll, image "down" (+y) points down in the world.
    assert look_at_with_roll(eye, target)[:3, 1][2] < 0
    poses = random_poses_around(np.random.default_rng(0), 8, Workspace(), T[None])
    aim = Workspace().table_center + np.array([0.0, 0.0, 0.04])
    for P in poses:
        # Every optical axis passes through the lower workspace: within 0.1 m (xy) and 4 cm (z)
        # of the aim point, so no farther than 0.15 m from it.
        to_aim = aim - P[:3, 3]
        miss = to_aim - (to_aim @ P[:3, 2]) * P[:3, 2]
        assert np.linalg.norm(miss) < 0.15 and to_aim @ P[:3, 2] > 0.2


def test_training_items_are_crops_of_the_rendered_pairs(small_shards) -> None:
    ds = DepthPairs(small_shards, crop=(64, 96), augment=True, seed=1)
    assert len(ds) == 12
    rgb, depth, objects = ds[3]
    assert rgb.shape == (64, 96, 3) and depth.shape == (64, 96) and objects.dtype == torch.bool
    again = ds[3]
    assert (again[0] == rgb).all() and (again[1] == depth).all() and (again[2] == objects).all()
    ds.set_epoch(1)
    assert not (ds[3][0] == rgb).all()  # another epoch, another crop / jitter
    full = DepthPairs(small_shards, crop=None, augment=False)
    _, d0, o0 = full[3]
    with np.load(small_shards[0]) as z:
        np.testing.assert_allclose(d0.numpy(), z["depth_m"][3], atol=1e-3)  # float16 storage
        np.testing.assert_array_equal(o0.numpy(), z["segmentation"][3] > 0)
