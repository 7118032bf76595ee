"""Evaluate a depth prior on environment renders of the test object split, per material.

    python -m benchmarks.depth_prior.depth_prior_eval --data runs/depth_prior/data/env_test

For each material setting of the scenes (diffuse, specular, transparent, mixed) and each region
(object pixels, all pixels): ordinal accuracy over random pixel pairs whose true depth differs
by more than 1 cm (the ordering the depth rank loss relies on), AbsRel after least-squares
scale-and-shift alignment of the prediction to the true depth over the region, and inference
time per 320x240 image (median of single-image calls). Pairs on object pixels take both pixels
on objects. Writes `benchmarks/results/depth_prior.{json,md}` in the shared results shape. The
test shards come from

    python -m benchmarks.depth_prior.depth_prior_data --source env --object-set test --robot panda \
        --out runs/depth_prior/data/env_test --num-shards 64 --scenes-per-shard 2 \
        --trajectory-views-per-scene 6 --random-views-per-scene 6 --seed 1000

(the published numbers used `--robot panda`, since the flying hand did not build at the time;
views hide the robot either way).
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
import tyro

from benchmarks.results_file import RESULTS_DIR, write_results
from rgbgrasp_agent.depth_prior import load_depth_prior
from rgbgrasp_agent.depth_prior.dataset import iter_shards
from rgbgrasp_agent.depth_prior.interface import DEFAULT_WEIGHTS
from rgbgrasp_agent.depth_prior.metrics import MetricAccumulator, evaluate_image


@dataclass(frozen=True)
class EvalConfig:
    """What to evaluate and where the rows go."""

    data: str = "runs/depth_prior/data/env_test"
    """Directory of test-split shards (render them with the command in this module's docstring)."""
    weights: str | None = None
    """Weights file of the built-in prior; the shipped weights when None."""
    out: str = str(RESULTS_DIR / "depth_prior.json")
    """Results JSON; the Markdown table goes next to it with the suffix .md."""
    pairs_per_image: int = 20000
    """Random pixel pairs drawn per image and region (those under the gap are then dropped)."""
    min_gap_m: float = 0.01
    """Pairs count only when their true depths differ by more than this, metres."""
    timing_images: int = 20
    """Images timed one at a time (after 3 warm-up calls) for the inference time."""
    threads: int = 1
    """torch CPU threads during the evaluation and the timing (1: on a shared machine a second
    thread waits for a busy core and makes the timing several times worse)."""
    seed: int = 0
    """Seeds the pixel-pair sampling."""


def time_inference(prior, rgb: np.ndarray, n: int) -> float:
    """Median wall time of one single-image call, milliseconds."""
    for i in range(3):
        prior(rgb[i % len(rgb)])
    times = []
    for i in range(n):
        t = time.perf_counter()
        prior(rgb[i % len(rgb)])
        times.append(time.perf_counter() - t)
    return 1000.0 * float(np.median(times))


def evaluate(cfg: EvalConfig) -> list[dict]:
    """One row per (material, region), plus the pooled 'all materials' rows."""
    torch.set_num_threads(cfg.threads)
    prior = load_depth_prior(cfg.weights)
    rng = np.random.default_rng(cfg.seed)
    acc: dict[tuple[str, str], MetricAccumulator] = {}
    counts: dict[str, int] = {}
    timing_rgb = None
    for shard in iter_shards([cfg.data]):
        if timing_rgb is None:
            timing_rgb = shard["rgb"][: cfg.timing_images]
        pred = prior(shard["rgb"])
        for p, d, s, mat in zip(
            pred, shard["depth_m"], shard["segmentation"], shard["material"], strict=True
        ):
            counts[str(mat)] = counts.get(str(mat), 0) + 1
            regions = {"objects": s > 0, "all": np.ones_like(s, dtype=bool)}
            for region, mask in regions.items():
                m = evaluate_image(p, d, mask, rng, cfg.pairs_per_image, cfg.min_gap_m)
                for key in ((str(mat), region), ("all materials", region)):
                    acc.setdefault(key, MetricAccumulator()).add(m)
    if timing_rgb is None:
        raise FileNotFoundError(f"no shards in {cfg.data}")
    if timing_rgb.shape[1:3] != (240, 320):
        raise ValueError(f"timing needs 240x320 images, got {timing_rgb.shape[1:3]}")
    infer_ms = round(time_inference(prior, timing_rgb, cfg.timing_images), 1)
    counts["all materials"] = sum(counts.values())
    order = ["diffuse", "specular", "transparent", "mixed", "all materials"]
    rows = []
    for mat in sorted(counts, key=lambda m: order.index(m) if m in order else len(order)):
        for region in ("objects", "all"):
            a = acc[(mat, region)]
            rows.append(
                {
                    "materials": mat,
                    "region": region,
                    "images": counts[mat],
                    "ordinal_accuracy": round(a.ordinal_accuracy, 4),
                    "abs_rel": round(a.abs_rel, 4),
                    "infer_ms": infer_ms,
                }
            )
    return rows


def main(argv: Sequence[str] | None = None) -> None:
    cfg = tyro.cli(EvalConfig, args=argv, description=__doc__)
    rows = evaluate(cfg)
    weights = cfg.weights or f"rgbgrasp_agent/depth_prior/weights/{DEFAULT_WEIGHTS}"
    notes = (
        f"Weights `{weights}`, test shards `{cfg.data}`, {cfg.threads} torch threads on the CPU. "
        "Ordinal accuracy: random pixel pairs with a true depth gap over "
        f"{100 * cfg.min_gap_m:g} cm ordered correctly (region 'objects': both pixels on "
        "objects). AbsRel: after least-squares scale and shift over the region, mean over "
        "images. infer_ms: median single-image call at 320x240. 'materials' is the scene's "
        f"material setting. Load average during the run: {os.getloadavg()[0]:.1f} "
        f"on {os.cpu_count()} cores."
    )
    out = Path(cfg.out)
    path = write_results(
        out.stem, rows, "Depth prior on test-split objects", out_dir=out.parent, notes=notes
    )
    print(path.with_suffix(".md").read_text())


if __name__ == "__main__":
    main()
