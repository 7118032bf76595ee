"""Training: a tiny run lowers the loss, resuming follows the same path, NaN raises."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
import torch

from rgbgrasp_agent.depth_prior.dataset import write_shard
from rgbgrasp_agent.depth_prior.losses import relative_depth_loss
from rgbgrasp_agent.depth_prior.model import normalize_rgb
from rgbgrasp_agent.depth_prior.train import (
    NonFiniteLossError,
    TrainConfig,
    learning_rate,
    run_model_config,
    train,
)

TINY = dict(
    widths=(8, 12, 16, 24, 32),
    blocks_per_level=(1, 1, 1, 1),
    expansion=2,
    decoder_width=8,
    batch_size=4,
    crop_height=64,
    crop_width=96,
    lr=5e-3,
    warmup_steps=2,
    val_shards=1,
    val_images=4,
    log_every=1000,
    threads=1,
)


def _loss_on(run_dir, shards, checkpoint: str) -> float:
    from rgbgrasp_agent.depth_prior.model import DepthNet

    model = DepthNet(run_model_config(run_dir))
    model.load_state_dict(torch.load(run_dir / checkpoint, weights_only=True)["model"])
    model.eval()
    with np.load(shards[0]) as z:
        rgb, depth = torch.from_numpy(z["rgb"]), torch.from_numpy(z["depth_m"])
    with torch.no_grad():
        return float(relative_depth_loss(model(normalize_rgb(rgb)), depth)[0])


def test_tiny_training_lowers_the_loss(tmp_path, small_shards) -> None:
    torch.manual_seed(0)
    cfg = TrainConfig(
        data=tuple(map(str, small_shards)),
        run_dir=str(tmp_path / "r0"),
        **{**TINY, "batch_size": 2, "lr": 1e-2, "val_images": 2},
    )
    # Zero epochs writes the untrained initialisation as last.pt, for the baseline loss.
    train(replace(cfg, epochs=0, run_dir=str(tmp_path / "init")))
    train(replace(cfg, epochs=20))
    log = [json.loads(x) for x in (tmp_path / "r0" / "log.jsonl").read_text().splitlines()]
    assert len(log) == 20
    assert log[-1]["train_loss"] < 0.8 * log[0]["train_loss"]
    before = _loss_on(tmp_path / "init", small_shards, "last.pt")
    after = _loss_on(tmp_path / "r0", small_shards, "last.pt")
    assert after < 0.8 * before


def test_resume_mid_epoch_matches(tmp_path, small_shards) -> None:
    cfg = TrainConfig(data=tuple(map(str, small_shards)), epochs=2, **TINY)
    train(replace(cfg, run_dir=str(tmp_path / "a")))
    # max_minutes=0 stops (and checkpoints) right after the first step; rerunning resumes.
    train(replace(cfg, run_dir=str(tmp_path / "b"), max_minutes=0.0))
    mid = torch.load(tmp_path / "b" / "last.pt", weights_only=True)
    assert mid["step"] == 1 and mid["batch_in_epoch"] == 1
    train(replace(cfg, run_dir=str(tmp_path / "b")))
    a = torch.load(tmp_path / "a" / "last.pt", weights_only=True)["model"]
    b = torch.load(tmp_path / "b" / "last.pt", weights_only=True)["model"]
    for k in a:
        torch.testing.assert_close(b[k], a[k])


def test_nan_in_the_data_raises_a_clear_error(tmp_path, small_shards) -> None:
    with np.load(small_shards[0]) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["depth_m"][:, 10:20, 10:20] = np.nan
    bad = tmp_path / "bad"
    bad.mkdir()
    write_shard(bad / "shard_00000.npz", arrays)
    cfg = TrainConfig(
        data=(str(bad),),
        val_data=str(small_shards[1]),
        run_dir=str(tmp_path / "r"),
        epochs=1,
        **{**TINY, "crop_height": 96, "crop_width": 128},
    )
    with pytest.raises(NonFiniteLossError, match="non-finite training loss .* epoch 0, step 0"):
        train(cfg)


def test_learning_rate_schedule() -> None:
    cfg = TrainConfig(lr=1e-3, warmup_steps=10, min_lr_fraction=0.1)
    assert learning_rate(cfg, 0, 100) == pytest.approx(1e-4)
    assert learning_rate(cfg, 9, 100) == pytest.approx(1e-3)
    assert learning_rate(cfg, 100, 100) == pytest.approx(1e-4)
    mid = learning_rate(cfg, 55, 100)
    assert mid == pytest.approx(1e-4 + 0.9e-3 * 0.5)


def test_a_grown_network_starts_as_its_parent_and_trains_with_the_rank_term(
    tmp_path, small_shards
) -> None:
    from rgbgrasp_agent.depth_prior.model import DepthNet, DepthNetConfig, load_grown

    cfg = TrainConfig(data=tuple(map(str, small_shards)), **TINY)
    parent_dir = tmp_path / "parent"
    train(replace(cfg, run_dir=str(parent_dir), epochs=1))
    parent_weights = torch.load(parent_dir / "last.pt", weights_only=True)["model"]
    arch = dict(
        widths=TINY["widths"],
        blocks_per_level=TINY["blocks_per_level"],
        expansion=TINY["expansion"],
        decoder_width=TINY["decoder_width"],
    )
    parent, grown = (
        DepthNet(DepthNetConfig(**arch)),
        DepthNet(DepthNetConfig(**arch, refine_blocks=2)),
    )
    parent.load_state_dict(parent_weights)
    assert len(load_grown(grown, parent_weights)) > 0
    x = normalize_rgb(torch.from_numpy(np.load(small_shards[0])["rgb"][:2]))
    with torch.no_grad():
        torch.testing.assert_close(grown.eval()(x), parent.eval()(x))
    with pytest.raises(ValueError, match="do not fit"):
        load_grown(DepthNet(DepthNetConfig(**{**arch, "decoder_width": 12})), parent_weights)

    child = replace(
        cfg,
        run_dir=str(tmp_path / "child"),
        epochs=3,
        init_from=str(parent_dir / "last.pt"),
        refine_blocks=2,
        rank_weight=1.0,
        object_weight=1.0,
    )
    train(child)
    log = [json.loads(x) for x in (tmp_path / "child" / "log.jsonl").read_text().splitlines()]
    assert all(np.isfinite(e["train_rank"]) and e["train_rank"] > 0 for e in log)
    # The refine blocks trained: their scales moved off zero.
    trained = torch.load(tmp_path / "child" / "last.pt", weights_only=True)["model"]
    assert float(trained["refine.0.body.3.weight"].abs().sum()) > 0


def test_export_ships_loadable_weights_with_the_record_of_every_stage(
    tmp_path, small_shards
) -> None:
    from rgbgrasp_agent.depth_prior import load_depth_prior
    from rgbgrasp_agent.depth_prior.export import ExportConfig, export

    cfg = TrainConfig(data=tuple(map(str, small_shards)), epochs=1, **TINY)
    train(replace(cfg, run_dir=str(tmp_path / "s1")))
    stage2 = replace(cfg, run_dir=str(tmp_path / "s2"), init_from=str(tmp_path / "s1" / "best.pt"))
    train(replace(stage2, refine_blocks=1))
    out = tmp_path / "weights" / "tiny.pt"
    record = export(ExportConfig(run_dir=str(tmp_path / "s2"), out=str(out), note="test"))
    assert [s["run_dir"] for s in record["stages"]] == [str(tmp_path / "s1"), str(tmp_path / "s2")]
    assert record["architecture"]["refine_blocks"] == 1
    assert json.loads(out.with_suffix(".json").read_text())["sha256"] == record["sha256"]
    rgb = np.load(small_shards[0])["rgb"][:2]
    depth = load_depth_prior(out)(rgb)
    assert np.asarray(depth).shape == rgb.shape[:3] and np.isfinite(depth).all()


def test_stop_after_epochs_cuts_the_run_but_keeps_the_full_schedule(tmp_path, small_shards) -> None:
    cfg = TrainConfig(
        data=tuple(map(str, small_shards)),
        epochs=4,
        stop_after_epochs=1,
        run_dir=str(tmp_path),
        **TINY,
    )
    train(cfg)
    log = (tmp_path / "log.jsonl").read_text().splitlines()
    last = torch.load(tmp_path / "last.pt", weights_only=True)
    assert len(log) == 1 and last["epoch"] == 1
    steps_per_epoch = last["step"]
    lr = last["optimizer"]["param_groups"][0]["lr"]
    assert lr == pytest.approx(learning_rate(cfg, steps_per_epoch - 1, 4 * steps_per_epoch))
