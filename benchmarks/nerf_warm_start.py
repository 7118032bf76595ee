"""Warm start against from-scratch NeRF training on the second observation of a round.

Within a clutter-removal round the scene changes only where an object was lifted (and where its
neighbours slid), so the NeRF of the previous attempt is a good initialisation for the next one.
For each seeded scene this script reconstructs the first observation from scratch, executes the
ground-truth oracle's best grasp (so the scene changes as it does in a round), and reconstructs
the second observation with the same preset from scratch with the preset's steps, and
warm-started from the first reconstruction with each of `--warm-steps`
(`NerfReconstructor(warm_start_steps=...)`, the path the benchmark's `--nerf-warm-start-steps`
takes). Both are scored by the benchmark's depth RMSE over workspace pixels; the time ratio and
the RMSE ratio are taken against from-scratch on the same observation.

    python -m benchmarks.nerf_warm_start --scenes pile packed --seeds 3 --warm-steps 100 150

Rows go to benchmarks/results/<--name>.{json,md} (default nerf_warm_start).
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np
import torch

import rgbgrasp_env  # noqa: F401  (registers the environments)
from benchmarks.results_file import RESULTS_DIR, write_results
from rgbgrasp_agent.grasping import SIMULATED_PANDA_HAND
from rgbgrasp_agent.nerf import preset
from rgbgrasp_agent.policy import make_agent
from rgbgrasp_agent.reconstruction import reconstruction_depth_rmse
from rgbgrasp_agent.reconstruction.nerf import NerfReconstructor


def timed_rmse(reconstructor, obs, info, workspace, stride: int) -> tuple[float, float]:
    """(seconds to reconstruct, depth RMSE in metres) of one observation."""
    t0 = time.perf_counter()
    rec = reconstructor.reconstruct(obs)
    seconds = time.perf_counter() - t0
    rmse = reconstruction_depth_rmse(
        rec, info["gt_depth"], obs["cam2world_cv"], obs["intrinsic_cv"], workspace, stride
    )
    return seconds, float(rmse)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--preset", default="rgbgrasp", help="NeRF preset of both runs")
    parser.add_argument("--scenes", nargs="+", default=["pile", "packed"])
    parser.add_argument("--materials", default="mixed")
    parser.add_argument("--seeds", type=int, default=3, help="scenes per scene type (seeds 0..)")
    parser.add_argument("--warm-steps", type=int, nargs="+", default=[100, 150])
    parser.add_argument("--steps", type=int, default=None, help="from-scratch steps (preset's)")
    parser.add_argument("--rmse-stride", type=int, default=2)
    parser.add_argument("--name", default="nerf_warm_start", help="results file stem")
    args = parser.parse_args()

    rows = []
    for scene in args.scenes:
        env = gym.make(
            "RGBGrasp/Packed-v0" if scene == "packed" else "RGBGrasp/Pile-v0",
            materials=args.materials,
            object_set="test",
        )
        workspace = env.unwrapped.workspace
        oracle = make_agent("gt-depth", workspace, detector_options={"hand": SIMULATED_PANDA_HAND})
        per_seed = []  # (scratch s, scratch rmse, then s and rmse per warm-steps value)
        for seed in range(args.seeds):
            torch.manual_seed(seed)
            scratch = NerfReconstructor(args.preset, workspace, steps=args.steps)
            warm = {
                w: NerfReconstructor(args.preset, workspace, steps=args.steps, warm_start_steps=w)
                for w in args.warm_steps
            }
            obs, info = env.reset(seed=seed)
            t0 = time.perf_counter()
            first = scratch.reconstruct(obs)
            first_s = time.perf_counter() - t0
            action = oracle.act(obs, info)
            obs, _, terminated, _, info = env.step(action)
            if terminated or action["no_grasp"]:
                print(f"{scene} seed {seed}: the round ended after one step; skipped")
                continue
            line = [*timed_rmse(scratch, obs, info, workspace, args.rmse_stride)]
            for rec in warm.values():
                rec.continue_from(first)
                line += timed_rmse(rec, obs, info, workspace, args.rmse_stride)
            per_seed.append(line)
            print(
                f"{scene} seed {seed}: first {first_s:.1f} s | second from scratch "
                f"{line[0]:.1f} s {1000 * line[1]:.1f} mm | "
                + ", ".join(
                    f"warm {w}: {line[2 + 2 * i]:.1f} s {1000 * line[3 + 2 * i]:.1f} mm"
                    for i, w in enumerate(args.warm_steps)
                ),
                flush=True,
            )
        env.close()
        if not per_seed:
            continue
        a = np.asarray(per_seed)
        scratch_steps = args.steps or preset(args.preset).trainer.steps
        runs = {"scratch": (scratch_steps, 0)}
        runs.update({f"warm {w}": (w, 2 + 2 * i) for i, w in enumerate(args.warm_steps)})
        for start, (steps, col) in runs.items():
            rows.append(
                {
                    "preset": args.preset,
                    "scene": scene,
                    "materials": args.materials,
                    "start": start.split()[0],
                    "steps": steps,
                    "scenes": len(a),
                    "reconstruct_s": round(float(a[:, col].mean()), 3),
                    "depth_rmse_m": round(float(a[:, col + 1].mean()), 6),
                    "time_vs_scratch": round(float(np.mean(a[:, col] / a[:, 0])), 3),
                    "rmse_vs_scratch": round(float(np.mean(a[:, col + 1] / a[:, 1])), 3),
                }
            )
    path = write_results(
        args.name,
        rows,
        "NeRF warm start against from-scratch, second observation of a round",
        RESULTS_DIR,
    )
    print(path.with_suffix(".md").read_text())


if __name__ == "__main__":
    main()
