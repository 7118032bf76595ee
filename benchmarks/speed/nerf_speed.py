"""Speed of the NeRF parts on this machine: hash-grid kernel vs PyTorch, MLP precision, step time.

    python -m benchmarks.speed.nerf_speed --threads 2

Writes ``benchmarks/results/nerf_speed.{json,md}``, one row per comparison: a variant against
its baseline measured in the same run (``ratio`` = variant / baseline; rates in million points
per second forward + backward, step times in seconds). Numbers on a shared CPU vary by +-25% or
more; compare rows from one run only.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np
import torch

from benchmarks.results_file import write_results
from rgbgrasp_agent.nerf import NerfTrainer, synthetic
from rgbgrasp_agent.nerf.config import NerfConfig, preset
from rgbgrasp_agent.nerf.encodings import HashEncoding, HashGridConfig, load_kernel
from rgbgrasp_agent.nerf.fields import FieldConfig, NerfField
from rgbgrasp_agent.nerf.fused_mlp import load_mlp_kernel
from rgbgrasp_agent.nerf.views import Box
from rgbgrasp_task.workspace import Workspace


def best_of(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def encoding_rate(cfg: HashGridConfig, backend: str, n: int, repeats: int) -> float:
    """Points per second through the encoding, forward and backward."""
    enc = HashEncoding(dataclasses.replace(cfg, backend=backend))
    x = torch.rand(n, 3)

    def run():
        enc.table.grad = None
        enc(x).square().sum().backward()

    run()
    return n / best_of(run, repeats)


def mlp_rate(dtype: str, backend: str, n: int, repeats: int) -> float:
    """Points per second through the field's MLPs (tiny grid), forward and backward."""
    cfg = FieldConfig(
        grid=HashGridConfig(num_levels=12, log2_hashmap_size=10, max_resolution=16), mlp_dtype=dtype
    )
    field = NerfField(cfg, Box.around(Workspace()), mlp_backend=backend)
    x = torch.rand(n, 3) * 0.3 + torch.tensor([0.3, -0.15, 0.0])
    d = torch.nn.functional.normalize(torch.randn(n, 3), dim=-1)

    def run():
        field.zero_grad()
        s, c = field(x, d)
        (s.mean() + c.mean()).backward()

    run()
    return n / best_of(run, repeats)


def training_views():
    """12 synthetic 240x320 approach views and a prior from their true depth (for the rank
    loss's cost, not its accuracy)."""
    h, w = 240, 320
    k = synthetic.intrinsics(w, h, 50)
    poses = synthetic.approach_arc(np.array([0.45, 0.0, 0.0]), 12)
    views, depth = synthetic.render_views(synthetic.random_scene(0, 5), poses, k, h, w)
    lut = {views.rgb[i].tobytes(): depth[i] for i in range(12)}
    prior = lambda rgb: np.sqrt(np.maximum(lut[rgb.tobytes()], 1e-3)).astype(np.float32)  # noqa: E731
    return views, prior


def step_seconds(config: str | NerfConfig, steps: int, views, prior) -> float:
    """Median seconds of one training step of a preset (or config) on `views`, timed after the
    occupancy grid's warm-up (so culling is on for `instant-ngp`)."""
    trainer = NerfTrainer(config, Box.around(Workspace()), prior)
    trainer.add_views(views)
    sampler = trainer.config.sampler
    warmup = sampler.occupancy_warmup_steps + 1 if sampler.kind == "occupancy" else 3
    trainer.train(warmup)
    return float(np.median([log.seconds for log in trainer.train(steps)]))


def interleaved_step_seconds(
    configs: list[str | NerfConfig], steps: int, views, prior, turns: int = 4
) -> list[float]:
    """Median seconds of one training step of each config, the configs taking turns of
    `steps` / `turns` steps each so that a slow spell of a shared machine falls on all alike."""
    trainers = [NerfTrainer(c, Box.around(Workspace()), prior) for c in configs]
    seconds: list[list[float]] = [[] for _ in configs]
    for trainer in trainers:
        trainer.add_views(views)
        trainer.train(3)
    for _ in range(turns):
        for trainer, times in zip(trainers, seconds, strict=True):
            times += [log.seconds for log in trainer.train(max(1, steps // turns))]
    return [float(np.median(times)) for times in seconds]


def _row(measure, setting, baseline, variant, unit, baseline_value, variant_value) -> dict:
    return {
        "measure": measure,
        "setting": setting,
        "baseline": baseline,
        "variant": variant,
        "unit": unit,
        "baseline_value": round(baseline_value, 4),
        "variant_value": round(variant_value, 4),
        "ratio": round(variant_value / baseline_value, 3),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--points", type=int, default=2**18)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--steps", type=int, default=20, help="training steps timed per preset")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    if load_kernel() is None:
        raise SystemExit("the C++ hash-grid kernel did not build; there is nothing to compare")
    rows = []
    sizes = {
        "rgbgrasp (12 levels, 2^17, finest 256)": HashGridConfig(),
        "nerfacto default (16 levels, 2^19, finest 2048)": HashGridConfig(
            num_levels=16, log2_hashmap_size=19, max_resolution=2048
        ),
        "small (8 levels, 2^16, finest 256)": HashGridConfig(
            num_levels=8, log2_hashmap_size=16, max_resolution=256
        ),
    }
    for name, cfg in sizes.items():
        torch_rate = encoding_rate(cfg, "torch", args.points, args.repeats) / 1e6
        cpp_rate = encoding_rate(cfg, "cpp", args.points, args.repeats) / 1e6
        rows.append(
            _row("hash encoding", name, "pytorch", "c++ kernel", "Mpts/s", torch_rate, cpp_rate)
        )
        print(rows[-1], flush=True)
    hidden = f"hidden {FieldConfig().hidden_dim}"
    f32, bf16 = (mlp_rate(dt, "torch", 2**16, args.repeats) / 1e6 for dt in ("float32", "bfloat16"))
    rows.append(_row("field MLPs", hidden, "float32", "bfloat16", "Mpts/s", f32, bf16))
    print(rows[-1], flush=True)
    if load_mlp_kernel() is not None:
        fused = mlp_rate("float32", "cpp", 2**16, args.repeats) / 1e6
        rows.append(_row("field MLPs", hidden, "pytorch", "fused kernel", "Mpts/s", f32, fused))
        print(rows[-1], flush=True)
    views, prior = training_views()
    base = step_seconds("rgbgrasp", args.steps, views, prior)
    if load_mlp_kernel() is not None:
        torch_mlps, fused = interleaved_step_seconds(
            [preset("rgbgrasp", mlp_backend="torch"), "rgbgrasp"], 2 * args.steps, views, prior
        )
        rows.append(
            _row(
                "training step",
                "2048 rays, taking turns",
                "rgbgrasp, pytorch MLPs",
                "rgbgrasp (fused MLPs)",
                "s",
                torch_mlps,
                fused,
            )
        )
        print(rows[-1], flush=True)
    # What a step's time scales with: the default against half its proposal samples, half its
    # fine samples and half its rays, taking turns; what halving none of them saves is fixed.
    default = preset("rgbgrasp")
    halves = {
        "half the proposal samples": dataclasses.replace(
            default,
            sampler=dataclasses.replace(
                default.sampler,
                num_proposal_samples=tuple(n // 2 for n in default.sampler.num_proposal_samples),
            ),
        ),
        "half the fine samples": dataclasses.replace(
            default,
            sampler=dataclasses.replace(
                default.sampler, num_nerf_samples=default.sampler.num_nerf_samples // 2
            ),
        ),
        "half the rays": dataclasses.replace(
            default,
            trainer=dataclasses.replace(
                default.trainer, rays_per_batch=default.trainer.rays_per_batch // 2
            ),
        ),
    }
    whole, *halved = interleaved_step_seconds(
        [default, *halves.values()], 4 * args.steps, views, prior
    )
    for name, seconds in zip(halves, halved, strict=True):
        rows.append(
            _row(
                "training step",
                "what it scales with, taking turns",
                "rgbgrasp",
                name,
                "s",
                whole,
                seconds,
            )
        )
        print(rows[-1], flush=True)
    for name in ("rgbgrasp-no-rank", "instant-ngp"):
        rows.append(
            _row(
                "training step",
                "2048 rays",
                "rgbgrasp",
                name,
                "s",
                base,
                step_seconds(name, args.steps, views, prior),
            )
        )
        print(rows[-1], flush=True)
    write_results(
        "nerf_speed",
        rows,
        "NeRF speed",
        notes=f"torch {torch.__version__}, {args.threads} threads; ratio = variant / baseline.",
    )


if __name__ == "__main__":
    main()
