"""Training: a short fit lowers the photometric loss and the depth error, is deterministic under
a seed, works online (views added during training), warm-starts, and fails clearly on bad input."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from rgbgrasp_agent.nerf import NerfTrainer, Views, fit, preset
from rgbgrasp_agent.nerf.config import PRESETS
from rgbgrasp_agent.nerf.encodings import HashGridConfig
from rgbgrasp_agent.nerf.views import Box, ends_on_ground
from rgbgrasp_agent.reconstruction.nerf import NerfReconstruction
from rgbgrasp_task.depth_metrics import workspace_pixels
from rgbgrasp_task.point_cloud import PointCloudConfig


def _small(name: str, rays: int = 512, **trainer) -> object:
    cfg = preset(name)
    grid = HashGridConfig(
        num_levels=8, log2_hashmap_size=15, base_resolution=16, max_resolution=128
    )
    return dataclasses.replace(
        cfg,
        field=dataclasses.replace(cfg.field, grid=grid),
        trainer=dataclasses.replace(cfg.trainer, rays_per_batch=rays, **trainer),
    )


def _depth_error(model, views, depth, workspace, idx=0) -> float:
    pose, k = views.cam2world_cv[idx], views.intrinsic_cv
    out = model.render_image(pose, k, views.height, views.width, stride=2)
    gt = depth[idx][::2, ::2]
    m = workspace_pixels(gt, pose, k, workspace, 2)
    return float(np.median(np.abs(out["depth"] - gt)[m]))


def test_presets_exist_and_differ():
    assert set(PRESETS) == {"rgbgrasp", "rgbgrasp-no-rank", "instant-ngp"}
    assert PRESETS["rgbgrasp"].loss.rank_weight > 0
    assert PRESETS["rgbgrasp-no-rank"].loss.rank_weight == 0
    assert PRESETS["instant-ngp"].sampler.kind == "occupancy"
    with pytest.raises(KeyError, match="unknown NeRF preset"):
        preset("nerfacto-huge")


def test_short_fit_lowers_photometric_loss_and_depth_error(plane_scene_views, workspace):
    views, depth = plane_scene_views
    box = Box.around(workspace)
    # without the solid-table backstop the field itself must learn the plane (with it, the
    # untrained model already renders the table top right)
    cfg = dataclasses.replace(_small("rgbgrasp-no-rank", rays=256), solid_table_density=0.0)
    tr = NerfTrainer(cfg, box)
    tr.add_views(views)
    before = _depth_error(tr.model, views, depth, workspace)
    logs = tr.train(60)
    after = _depth_error(tr.model, views, depth, workspace)
    first = np.mean([l.photometric for l in logs[:10]])
    last = np.mean([l.photometric for l in logs[-10:]])
    print(
        f"photometric {first:.4f} -> {last:.4f}, median depth error {before:.3f} -> {after:.3f} m"
    )
    assert last < 0.7 * first
    assert after < 0.8 * before


def test_fit_is_deterministic_under_a_seed(plane_scene_views, workspace):
    views, _ = plane_scene_views
    runs = [
        fit(views, None, _small("rgbgrasp-no-rank", rays=128), workspace=workspace, steps=4)
        for _ in range(2)
    ]
    assert [l.loss for l in runs[0].history] == [l.loss for l in runs[1].history]
    other = fit(
        views, None, _small("rgbgrasp-no-rank", rays=128, seed=1), workspace=workspace, steps=4
    )
    assert [l.loss for l in other.history] != [l.loss for l in runs[0].history]


def test_instant_ngp_preset_trains_with_occupancy_grid(plane_scene_views, workspace):
    views, _ = plane_scene_views
    cfg = _small("instant-ngp", rays=256)
    cfg = dataclasses.replace(
        cfg,
        sampler=dataclasses.replace(
            cfg.sampler, occupancy_warmup_steps=2, occupancy_update_every=2, occupancy_resolution=16
        ),
    )
    model = fit(views, None, cfg, workspace=workspace, steps=6)
    assert model.occupancy is not None and model.occupancy.updated
    assert np.isfinite([l.loss for l in model.history]).all()


def test_rank_loss_runs_with_a_prior_and_needs_one(plane_scene_views, workspace):
    views, depth = plane_scene_views
    box = Box.around(workspace)
    with pytest.raises(ValueError, match="needs a prior"):
        NerfTrainer(_small("rgbgrasp"), box, prior=None)
    lut = {views.rgb[i].tobytes(): depth[i] for i in range(views.num_views)}

    def prior(rgb):  # stand-in: a monotone distortion of the ground-truth depth
        return np.sqrt(np.where(lut[rgb.tobytes()] > 0, lut[rgb.tobytes()], 2.0)).astype(np.float32)

    cfg = _small("rgbgrasp", rays=512)
    tr = NerfTrainer(
        dataclasses.replace(cfg, loss=dataclasses.replace(cfg.loss, rank_warmup_steps=1)),
        box,
        prior,
    )
    tr.add_views(views)
    logs = tr.train(3)
    assert all(l.extra["rank"] >= 0 for l in logs) and any(l.rank > 0 for l in logs)
    with pytest.raises(ValueError, match="prior returned shape"):
        bad = NerfTrainer(cfg, box, prior=lambda rgb: np.zeros((2, 2), np.float32))
        bad.add_views(views)


def test_rank_pairs_only_use_rays_that_end_on_the_table(plane_scene_views, workspace):
    """Rays leaving the box through a side cannot render the depth beyond it; pairing them made
    the rank hinge drag the whole scene towards the cameras, so the patches avoid them."""
    views, depth = plane_scene_views
    box = Box.around(workspace)
    tr = NerfTrainer(_small("rgbgrasp"), box, prior=lambda rgb: np.ones(rgb.shape[:2], np.float32))
    tr.add_views(views)
    assert 0 < len(tr._ground_pixels) < len(tr._box_pixels)
    batch = tr._sample_batch()
    n = int(batch["n_rand"])
    on_ground = ends_on_ground(batch["origins"][n:], batch["dirs"][n:], box)
    # patches are centred on ground pixels; only their rims may spill over the box's edge
    assert on_ground.float().mean() > 0.8


def test_online_training_and_warm_start(plane_scene_views, workspace):
    views, _ = plane_scene_views
    box = Box.around(workspace)
    tr = NerfTrainer(_small("rgbgrasp-no-rank", rays=128), box)
    with pytest.raises(RuntimeError, match="no views yet"):
        tr.train_step()
    for i in range(3):
        tr.add_views(views.subset(i))
        tr.train(2)
    assert [l.views for l in tr.history] == [1, 1, 2, 2, 3, 3]
    warm = NerfTrainer(_small("rgbgrasp-no-rank", rays=128), box, init=tr.model)
    warm.add_views(views)
    torch.testing.assert_close(warm.model.field.encoding.table, tr.model.field.encoding.table)
    warm.train(1)
    assert not torch.equal(warm.model.field.encoding.table, tr.model.field.encoding.table)


def test_warm_start_forgets_the_occupancy_grid(plane_scene_views, workspace):
    """Where the scene changed, the old grid may call a new surface's cells empty; a warm start
    starts with every cell occupied so the field can learn them."""
    views, _ = plane_scene_views
    box = Box.around(workspace)
    cfg = _small("instant-ngp", rays=128)
    cfg = dataclasses.replace(
        cfg,
        sampler=dataclasses.replace(
            cfg.sampler, occupancy_warmup_steps=1, occupancy_update_every=1, occupancy_resolution=8
        ),
    )
    tr = NerfTrainer(cfg, box)
    tr.add_views(views)
    tr.train(3)
    assert tr.model.occupancy.updated and not tr.model.occupancy.mask.all()
    warm = NerfTrainer(cfg, box, init=tr.model)
    assert not warm.model.occupancy.updated and warm.model.occupancy.mask.all()
    assert not tr.model.occupancy.mask.all()  # the previous model is left as it was


def test_nan_in_training_is_a_clear_error(plane_scene_views, workspace):
    views, _ = plane_scene_views
    tr = NerfTrainer(_small("rgbgrasp-no-rank", rays=64), Box.around(workspace))
    tr.add_views(views)
    with torch.no_grad():
        tr.model.field.encoding.table.fill_(float("nan"))
    with pytest.raises(FloatingPointError, match="diverged at step 0"):
        tr.train_step()


def test_views_of_another_size_are_rejected(plane_scene_views, workspace):
    views, _ = plane_scene_views
    tr = NerfTrainer(_small("rgbgrasp-no-rank"), Box.around(workspace))
    tr.add_views(views)
    small = Views(views.rgb[:, :10, :10], views.cam2world_cv, views.intrinsic_cv)
    with pytest.raises(ValueError, match="views of size"):
        tr.add_views(small)


def test_point_cloud_is_cropped_to_the_workspace(plane_scene_views, workspace):
    views, _ = plane_scene_views
    model = fit(views, None, _small("rgbgrasp-no-rank", rays=256), workspace=workspace, steps=20)
    pts = NerfReconstruction(
        model,
        views.cam2world_cv[:4],
        views.intrinsic_cv,
        views.height,
        views.width,
        cloud_stride=2,
        min_accumulation=0.05,
        config=PointCloudConfig(crop_margin_m=0.0),
        depth_estimate="expected",
    ).point_cloud(workspace)
    assert pts.ndim == 2 and pts.shape[1] == 3 and len(pts) > 20
    assert np.all(pts >= workspace.lower - 1e-6) and np.all(pts <= workspace.upper + 1e-6)
