"""Turn a training run into shipped weights plus the JSON record of how they were made.

    python -m rgbgrasp_agent.depth_prior.export --run-dir runs/depth_prior/v5_rank \
        --out rgbgrasp_agent/depth_prior/weights/depthnet_v1.pt

The record (`<out>.json`) lists every stage that led to the weights: a run started with
`--init-from <other run>/best.pt` pulls in that run's stage too. For each stage: the exact
training command, the data it read (the rendering command, image count and rendering time from
each data directory's `dataset.json`), the epochs and steps done, the training time, and the
last and best validation metrics. A training run that was stopped early says so: its epochs done
are fewer than those planned.
"""

from __future__ import annotations

import hashlib
import json
import platform
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

import torch
import tyro

from rgbgrasp_agent.depth_prior.interface import DEFAULT_WEIGHTS, save_weights, weights_dir
from rgbgrasp_agent.depth_prior.model import DepthNet, count_parameters
from rgbgrasp_agent.depth_prior.train import load_validation_images, run_model_config, validate


@dataclass(frozen=True)
class ExportConfig:
    """What to export and where."""

    run_dir: str = "runs/depth_prior/v0"
    """The training run to export."""
    checkpoint: str = "best"
    """'best' (best validation ordinal accuracy on object pixels) or 'last'."""
    out: str = str(weights_dir() / DEFAULT_WEIGHTS)
    """Weights file to write; the record goes next to it with the suffix .json."""
    note: str = ""
    """Free text stored in the record (e.g. why training stopped where it did)."""


def _cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _stage(run_dir: Path) -> dict:
    run_cfg = json.loads((run_dir / "config.json").read_text())
    log_path = run_dir / "log.jsonl"
    log = [json.loads(x) for x in log_path.read_text().splitlines()] if log_path.exists() else []
    last = torch.load(run_dir / "last.pt", map_location="cpu", weights_only=True)
    best = max(log, key=lambda e: e["val_ordinal_objects"]) if log else None
    data = []
    cfg = run_cfg["config"]
    for d in [*cfg["data"], *([cfg["val_data"]] if cfg.get("val_data") else [])]:
        meta_path = Path(d) / "dataset.json"
        meta = json.loads(meta_path.read_text()) if meta_path.exists() else {}
        data.append(
            {
                "dir": d,
                "command": meta.get("command"),
                "images": meta.get("images"),
                "render_seconds": meta.get("render_seconds"),
                "source": meta.get("config", {}).get("source"),
                "object_set": meta.get("config", {}).get("object_set"),
            }
        )
    return {
        "run_dir": str(run_dir),
        "command": run_cfg["command"],
        "init_from": cfg.get("init_from"),
        "data": data,
        "train_images": run_cfg["train_images"],
        "val_images": run_cfg["val_images"],
        "epochs_planned": cfg["epochs"],
        "epochs_done": log[-1]["epoch"] if log else 0,
        "steps": last["step"],
        "train_minutes": round(last["train_seconds"] / 60, 1),
        "last_epoch": log[-1] if log else None,
        "best_epoch": best,
    }


def export(cfg: ExportConfig) -> dict:
    """Write the weights and their record; returns the record."""
    run = Path(cfg.run_dir)
    stages = [_stage(run)]
    while stages[0]["init_from"]:
        parent = Path(stages[0]["init_from"]).parent
        if not (parent / "config.json").exists():
            break
        stages.insert(0, _stage(parent))
    run_json = json.loads((run / "config.json").read_text())
    model = DepthNet(run_model_config(run))
    ck = torch.load(run / f"{cfg.checkpoint}.pt", map_location="cpu", weights_only=True)
    model.load_state_dict(ck.get("ema") or ck["model"])
    # The exported weights are validated afresh: a 'last' checkpoint may lie between epochs.
    val_paths = [Path(p) for p in run_json["val_shards"]]
    val = validate(
        model,
        load_validation_images(val_paths, run_json["config"]["val_images"]),
        torch.device("cpu"),
    )
    at = ck["entry"] if "entry" in ck else ck
    out = Path(cfg.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    save_weights(model, out)
    record = {
        "weights": out.name,
        "sha256": hashlib.sha256(out.read_bytes()).hexdigest(),
        "file_bytes": out.stat().st_size,
        "parameters": count_parameters(model),
        "architecture": model.config.to_dict(),
        "checkpoint": cfg.checkpoint,
        "exported": datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        "machine": f"{_cpu_name()}, {torch.get_num_threads()} torch threads available",
        "torch": torch.__version__,
        "exported_step": at["step"],
        "exported_train_minutes": round(at["train_seconds"] / 60, 1),
        "total_train_minutes": round(
            sum(s["train_minutes"] for s in stages[:-1]) + at["train_seconds"] / 60, 1
        ),
        "final_metrics": {f"val_{k}": round(v, 4) for k, v in val.items()},
        "final_metrics_data": f"{len(val_paths)} validation shards of the last stage "
        "(train-split objects, scenes not trained on)",
        "stages": stages,
        "note": cfg.note,
    }
    out.with_suffix(".json").write_text(json.dumps(record, indent=2) + "\n")
    return record


def main(argv: Sequence[str] | None = None) -> None:
    record = export(tyro.cli(ExportConfig, args=argv, description=__doc__))
    print(json.dumps({k: record[k] for k in ("weights", "parameters", "final_metrics")}, indent=2))


if __name__ == "__main__":
    main()
