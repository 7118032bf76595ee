"""Train the built-in depth prior on cached RGB / depth shards; resumable and deterministic.

    python -m rgbgrasp_agent.depth_prior.train --data runs/depth_prior/data/train \
        --run-dir runs/depth_prior/v0 --epochs 30

The run directory gets `config.json` (the config and the exact command), `log.jsonl` (one line
per epoch: train loss terms, validation metrics, elapsed time), `last.pt` (model, weight
average, optimiser, position in the epoch; written every `checkpoint_minutes` and at each epoch
end) and `best.pt` (the weight average with the best validation ordinal accuracy on object
pixels). Running the same command again resumes from `last.pt`: the shuffle order and the
augmentation of every step derive from (seed, epoch, index), so a resumed run follows the same
sequence of batches as an uninterrupted one. `python -m rgbgrasp_agent.depth_prior.export`
turns a run into shipped weights.
"""

from __future__ import annotations

import copy
import json
import math
import os
import shlex
import sys
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import numpy as np
import torch
import tyro

from rgbgrasp_agent.depth_prior.dataset import DepthPairs, shard_paths
from rgbgrasp_agent.depth_prior.interface import TorchDepthPrior
from rgbgrasp_agent.depth_prior.losses import LossWeights, relative_depth_loss
from rgbgrasp_agent.depth_prior.metrics import MetricAccumulator, evaluate_image
from rgbgrasp_agent.depth_prior.model import (
    DepthNet,
    DepthNetConfig,
    count_parameters,
    load_grown,
    normalize_rgb,
)


@dataclass(frozen=True)
class TrainConfig:
    """Everything a training run depends on; saved to `<run_dir>/config.json`."""

    data: tuple[str, ...] = ("runs/depth_prior/data/train",)
    """Directories of training shards (shard_*.npz)."""
    val_data: str | None = None
    """Directory of validation shards; when None the last `val_shards` shards of `data` are held
    out instead."""
    val_shards: int = 2
    """Shards of `data` held out for validation when `val_data` is None."""
    val_images: int = 64
    """At most this many validation images are evaluated per epoch (full resolution)."""
    run_dir: str = "runs/depth_prior/v0"
    """Where checkpoints and logs go; an existing run there is resumed."""
    epochs: int = 30
    """Passes over the training images."""
    batch_size: int = 8
    """Images per optimisation step."""
    crop_height: int = 192
    """Height of the random training crops in pixels."""
    crop_width: int = 256
    """Width of the random training crops in pixels."""
    lr: float = 2e-3
    """Peak learning rate of AdamW."""
    weight_decay: float = 1e-4
    """AdamW weight decay."""
    warmup_steps: int = 200
    """Steps of linear warm-up before the cosine decay."""
    min_lr_fraction: float = 0.05
    """The cosine decays to this fraction of `lr` at the last step."""
    ema_decay: float = 0.998
    """Decay of the exponential moving average of the weights that is validated, kept as
    best.pt and exported (0 turns it off: the raw weights are used). The average is good at any
    step, so a run stopped before its schedule ends still yields usable weights."""
    ssi_weight: float = 1.0
    """Weight of the scale-and-shift-invariant MSE."""
    gradient_weight: float = 0.5
    """Weight of the multi-scale gradient matching term."""
    correlation_weight: float = 0.1
    """Weight of 1 - Pearson r (fixes the sign convention)."""
    object_weight: float = 0.0
    """Weight of the SSI MSE on object pixels alone (see `LossWeights.objects`)."""
    rank_weight: float = 0.0
    """Weight of the hinge loss on the order of object-pixel pairs (see `LossWeights.rank`)."""
    widths: tuple[int, ...] = DepthNetConfig.widths
    """Encoder channels per level (see `DepthNetConfig`)."""
    blocks_per_level: tuple[int, ...] = DepthNetConfig.blocks_per_level
    """Inverted-residual blocks per encoder level after the stem."""
    expansion: int = DepthNetConfig.expansion
    """Channel expansion inside the blocks."""
    decoder_width: int = DepthNetConfig.decoder_width
    """Channels of the decoder's last stage."""
    refine_blocks: int = DepthNetConfig.refine_blocks
    """Identity-initialised residual blocks in the decoder (see `DepthNetConfig`); more than
    `init_from` has grows that network."""
    seed: int = 0
    """Seeds initialisation, shuffling and augmentation."""
    threads: int = 1
    """torch CPU threads (1 leaves the other cores to other work)."""
    device: str = "cpu"
    """'cpu' or 'cuda'."""
    log_every: int = 20
    """Print progress every this many steps."""
    checkpoint_minutes: float = 5.0
    """Write `last.pt` at least this often, besides every epoch end."""
    max_minutes: float | None = None
    """Stop (after checkpointing) once this run's session has trained this long; resume later."""
    stop_after_epochs: int | None = None
    """End the run after this many epochs although the learning-rate schedule spans `epochs`
    (how the first stage of the shipped weights was cut short)."""
    init_from: str | None = None
    """Start from the weights of this file (a run's best.pt / last.pt or shipped weights) instead
    of a random initialisation: a fine-tuning stage. Ignored when the run resumes."""
    max_train_images: int | None = None
    """Use only the first this many training images (for smoke tests)."""

    def model_config(self) -> DepthNetConfig:
        return DepthNetConfig(
            widths=self.widths,
            expansion=self.expansion,
            blocks_per_level=self.blocks_per_level,
            decoder_width=self.decoder_width,
            refine_blocks=self.refine_blocks,
        )

    def loss_weights(self) -> LossWeights:
        return LossWeights(
            ssi=self.ssi_weight,
            gradient=self.gradient_weight,
            correlation=self.correlation_weight,
            objects=self.object_weight,
            rank=self.rank_weight,
        )


def learning_rate(cfg: TrainConfig, step: int, total_steps: int) -> float:
    """Linear warm-up then cosine decay to `min_lr_fraction * lr`, as a function of the step."""
    if step < cfg.warmup_steps:
        return cfg.lr * (step + 1) / cfg.warmup_steps
    progress = min(1.0, (step - cfg.warmup_steps) / max(1, total_steps - cfg.warmup_steps))
    floor = cfg.min_lr_fraction
    return cfg.lr * (floor + (1 - floor) * 0.5 * (1 + math.cos(math.pi * progress)))


class NonFiniteLossError(FloatingPointError):
    """The training loss became NaN or infinite."""


def check_finite(loss: torch.Tensor, terms: dict[str, torch.Tensor], epoch: int, step: int) -> None:
    """Raise `NonFiniteLossError`, naming the step and the loss terms, if `loss` is not finite."""
    if not torch.isfinite(loss):
        bad = {k: float(v) for k, v in terms.items()}
        raise NonFiniteLossError(
            f"non-finite training loss {float(loss.detach())} at epoch {epoch}, step {step}; "
            f"terms {bad}. "
            "Check the data for NaN/inf depth, or lower --lr; resume restarts from last.pt."
        )


def _split_data(cfg: TrainConfig) -> tuple[list[Path], list[Path]]:
    paths = shard_paths(cfg.data)
    if not paths:
        raise FileNotFoundError(
            f"no shards in {cfg.data}; render them with benchmarks.depth_prior.depth_prior_data"
        )
    if cfg.val_data is not None:
        return paths, shard_paths([cfg.val_data])
    if len(paths) <= cfg.val_shards:
        raise ValueError(f"{len(paths)} shards cannot spare {cfg.val_shards} for validation")
    return paths[: -cfg.val_shards], paths[-cfg.val_shards :]


def _load_pairs(paths: Sequence[Path], cfg: TrainConfig) -> DepthPairs:
    return DepthPairs(
        paths,
        crop=(cfg.crop_height, cfg.crop_width),
        augment=True,
        seed=cfg.seed,
        max_images=cfg.max_train_images,
    )


def load_validation_images(paths: Sequence[Path], limit: int) -> dict[str, np.ndarray]:
    """rgb, depth_m and segmentation of at most `limit` images spread evenly over the shards."""
    parts: dict[str, list[np.ndarray]] = {"rgb": [], "depth_m": [], "segmentation": []}
    for p in paths:
        with np.load(p) as z:
            for k in parts:
                parts[k].append(z[k])
    val = {k: np.concatenate(v) for k, v in parts.items()}
    # Spread the evaluated images over all shards rather than taking the first ones.
    keep = np.linspace(0, len(val["rgb"]) - 1, min(limit, len(val["rgb"]))).round().astype(int)
    return {k: v[keep] for k, v in val.items()}


def validate(model: DepthNet, val: dict[str, np.ndarray], device: torch.device) -> dict[str, float]:
    """Ordinal accuracy (pairs with > 1 cm gap) and aligned AbsRel on object and all pixels."""
    was_training = model.training
    prior = TorchDepthPrior(model, device=device)
    pred = prior(val["rgb"])
    model.train(was_training)
    rng = np.random.default_rng(0)
    acc = {"objects": MetricAccumulator(), "all": MetricAccumulator()}
    for p, d, s in zip(pred, val["depth_m"], val["segmentation"], strict=True):
        acc["objects"].add(evaluate_image(p, d, s > 0, rng))
        acc["all"].add(evaluate_image(p, d, np.ones_like(s, dtype=bool), rng))
    out = {}
    for region, a in acc.items():
        out[f"ordinal_{region}"] = a.ordinal_accuracy
        out[f"abs_rel_{region}"] = a.abs_rel
    return out


@torch.no_grad()
def update_ema(ema: DepthNet, model: DepthNet, decay: float, step: int) -> None:
    """ema <- d * ema + (1 - d) * model for every float tensor (batch-norm statistics too), with
    d = min(decay, (1 + step) / (10 + step)) so that early averages are not dominated by the
    random initialisation; decay 0 copies the model."""
    d = min(decay, (1 + step) / (10 + step))
    for e, m in zip(ema.state_dict().values(), model.state_dict().values(), strict=True):
        if e.dtype.is_floating_point:
            e.mul_(d).add_(m.detach(), alpha=1 - d)
        else:
            e.copy_(m)


def run_model_config(run_dir: str | Path) -> DepthNetConfig:
    """The architecture a training run's `config.json` trained (fields a run predates take
    their defaults)."""
    cfg = json.loads((Path(run_dir) / "config.json").read_text())["config"]
    names = {f.name for f in fields(DepthNetConfig)}
    return DepthNetConfig.from_dict({k: v for k, v in cfg.items() if k in names})


def _load_state_dict(path: str | Path) -> dict[str, torch.Tensor]:
    """Model weights from a run checkpoint (`model`) or a shipped weights file (`state_dict`)."""
    blob = torch.load(path, map_location="cpu", weights_only=True)
    return blob.get("ema") or blob.get("model") or blob["state_dict"]


def _save(path: Path, payload: dict) -> None:
    tmp = path.with_suffix(".tmp")
    torch.save(payload, tmp)
    os.replace(tmp, path)


def train(cfg: TrainConfig, argv: Sequence[str] | None = None) -> dict:
    """Run (or resume) training; returns the last epoch's log entry."""
    torch.set_num_threads(cfg.threads)
    device = torch.device(cfg.device)
    run = Path(cfg.run_dir)
    run.mkdir(parents=True, exist_ok=True)
    train_paths, val_paths = _split_data(cfg)
    data = _load_pairs(train_paths, cfg)
    val = load_validation_images(val_paths, cfg.val_images)
    steps_per_epoch = len(data) // cfg.batch_size
    if steps_per_epoch == 0:
        raise ValueError(f"{len(data)} training images are fewer than one batch")
    total_steps = steps_per_epoch * cfg.epochs

    torch.manual_seed(cfg.seed)
    model = DepthNet(cfg.model_config()).to(device)
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    epoch, batch_in_epoch, step, train_seconds, best = 0, 0, 0, 0.0, -1.0
    last = run / "last.pt"
    resumed = last.exists()
    if resumed:
        ck = torch.load(last, map_location=device, weights_only=True)
        model.load_state_dict(ck["model"])
        opt.load_state_dict(ck["optimizer"])
        epoch, batch_in_epoch, step = ck["epoch"], ck["batch_in_epoch"], ck["step"]
        train_seconds, best = ck["train_seconds"], ck["best"]
        print(f"[train] resumed {last}: epoch {epoch}, step {step}, {train_seconds / 60:.1f} min")
    elif cfg.init_from is not None:
        grown = load_grown(model, _load_state_dict(cfg.init_from))
        print(f"[train] initialised from {cfg.init_from} ({len(grown)} new refine tensors)")
    ema = copy.deepcopy(model).eval()
    if resumed and "ema" in ck:
        ema.load_state_dict(ck["ema"])
    command = " ".join(
        ["python -m rgbgrasp_agent.depth_prior.train", *map(shlex.quote, argv or [])]
    )
    (run / "config.json").write_text(
        json.dumps(
            {
                "config": asdict(cfg),
                "command": command,
                "train_images": len(data),
                "val_images": len(val["rgb"]),
                "train_shards": [str(p) for p in train_paths],
                "val_shards": [str(p) for p in val_paths],
                "parameters": count_parameters(model),
            },
            indent=2,
        )
    )
    print(
        f"[train] {len(data)} train / {len(val['rgb'])} val images, {count_parameters(model)} "
        f"params, {steps_per_epoch} steps/epoch, {cfg.epochs} epochs",
        flush=True,
    )

    def checkpoint() -> None:
        _save(
            last,
            {
                "model": model.state_dict(),
                "ema": ema.state_dict(),
                "optimizer": opt.state_dict(),
                "epoch": epoch,
                "batch_in_epoch": batch_in_epoch,
                "step": step,
                "train_seconds": train_seconds,
                "best": best,
            },
        )

    if not last.exists():
        checkpoint()  # step 0: the initialisation itself is a resumable, comparable state
    weights = cfg.loss_weights()
    session_start = time.time()
    last_ckpt = time.time()
    entry: dict = {}
    model.train()
    last_epoch = (
        cfg.epochs if cfg.stop_after_epochs is None else min(cfg.epochs, cfg.stop_after_epochs)
    )
    while epoch < last_epoch:
        data.set_epoch(epoch)
        order = np.random.default_rng([cfg.seed, epoch]).permutation(len(data))
        sums: dict[str, float] = {}
        seen = 0
        t_log = time.time()
        while batch_in_epoch < steps_per_epoch:
            t_step = time.time()
            idx = order[batch_in_epoch * cfg.batch_size : (batch_in_epoch + 1) * cfg.batch_size]
            rgb, depth, objects = zip(*(data[int(i)] for i in idx), strict=True)
            x = normalize_rgb(torch.stack(rgb).to(device)).contiguous(
                memory_format=torch.channels_last
            )
            depth_m = torch.stack(depth).to(device)
            for group in opt.param_groups:
                group["lr"] = learning_rate(cfg, step, total_steps)
            # Pairs of the rank term drawn from (seed, step): a resumed run draws the same ones.
            pairs = torch.Generator(device=device).manual_seed(cfg.seed * 1_000_003 + step)
            loss, terms = relative_depth_loss(
                model(x),
                depth_m,
                weights=weights,
                objects=torch.stack(objects).to(device),
                generator=pairs,
            )
            check_finite(loss, terms, epoch, step)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            update_ema(ema, model, cfg.ema_decay, step)
            step += 1
            batch_in_epoch += 1
            seen += 1
            for k, v in {"loss": loss.detach(), **terms}.items():
                sums[k] = sums.get(k, 0.0) + float(v)
            train_seconds += time.time() - t_step
            if step % cfg.log_every == 0:
                rate = cfg.log_every * cfg.batch_size / (time.time() - t_log)
                t_log = time.time()
                eta = (total_steps - step) * cfg.batch_size / rate / 60
                avg = " ".join(f"{k} {v / seen:.4f}" for k, v in sums.items())
                print(
                    f"[train] epoch {epoch + 1}/{cfg.epochs} step {step}/{total_steps} {avg} "
                    f"lr {opt.param_groups[0]['lr']:.2e} {rate:.1f} img/s eta {eta:.0f} min",
                    flush=True,
                )
            out_of_time = (
                cfg.max_minutes is not None and time.time() - session_start > 60 * cfg.max_minutes
            )
            if time.time() - last_ckpt > 60 * cfg.checkpoint_minutes or out_of_time:
                checkpoint()
                last_ckpt = time.time()
            if out_of_time:
                print(f"[train] stopping after {cfg.max_minutes} min; rerun to resume", flush=True)
                return entry
        metrics = validate(ema, val, device)
        entry = {
            "epoch": epoch + 1,
            "step": step,
            "train_seconds": round(train_seconds, 1),
            **{f"train_{k}": v / max(1, seen) for k, v in sums.items()},
            **{f"val_{k}": v for k, v in metrics.items()},
        }
        print("[train] " + json.dumps(entry), flush=True)
        with open(run / "log.jsonl", "a") as f:
            f.write(json.dumps(entry) + "\n")
        if metrics["ordinal_objects"] > best:
            best = metrics["ordinal_objects"]
            _save(run / "best.pt", {"model": ema.state_dict(), "entry": entry})
        epoch += 1
        batch_in_epoch = 0
        checkpoint()
        last_ckpt = time.time()
    return entry


def main(argv: Sequence[str] | None = None) -> None:
    argv = list(sys.argv[1:] if argv is None else argv)
    train(tyro.cli(TrainConfig, args=argv, description=__doc__), argv)


if __name__ == "__main__":
    main()
