"""Time the environment on this machine: scene reset, per-view capture, grasp execution.

    python -m benchmarks.env_timing [--rounds 3]

For each scene type, a full Panda arm, 12 approach views of 240 x 320 pixels, the ground-truth
oracle as the policy (so grasps really execute). `reset_s` is the whole `reset()` (scene
generation plus the first trajectory); `capture_per_view_s` is one view of a trajectory (arm
motion, IK and rendering), `grasp_s` one executed grasp (without settling and recapture).
Writes `results/env_timing.{json,md}`.
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np

import rgbgrasp_env  # noqa: F401  (registers the environments)
from benchmarks.results_file import write_results
from rgbgrasp_env.oracle_grasps import top_down_grasp
from rgbgrasp_task.grasp import grasp_action


def time_scene(scene: str, rounds: int, sensor_depth: bool) -> dict:
    env = gym.make(
        f"RGBGrasp/{scene.capitalize()}-v0", materials="mixed", sensor_depth=sensor_depth
    )
    resets, captures, grasps, views = [], [], [], 0
    for seed in range(rounds):
        t0 = time.perf_counter()
        obs, info = env.reset(seed=seed)
        resets.append(time.perf_counter() - t0)
        captures.append(info["timing"]["capture_s"] / len(obs["rgb"]))
        world = env.unwrapped.world
        for _ in range(3):
            present = np.flatnonzero(world.present)
            grasp = top_down_grasp(world, int(present[0])) if len(present) else None
            if grasp is None:
                break
            _, _, terminated, _, info = env.step(grasp_action(grasp.T_world_tcp, grasp.width))
            grasps.append(info["timing"]["grasp_s"])
            if "capture_s" in info["timing"]:
                captures.append(info["timing"]["capture_s"] / len(obs["rgb"]))
            if terminated:
                break
        views += len(obs["rgb"])
    env.close()
    return {
        "scene": scene,
        "sensor_depth": sensor_depth,
        "rounds": rounds,
        "reset_s": float(np.median(resets)),
        "capture_per_view_s": float(np.median(captures)),
        "grasp_s": float(np.median(grasps)) if grasps else None,
        "grasps_timed": len(grasps),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    rows = []
    for scene in ("pile", "packed"):
        for sensor_depth in (False, True):
            rows.append(time_scene(scene, args.rounds, sensor_depth))
            print(rows[-1], flush=True)
    write_results(
        "env_timing",
        rows,
        "Environment timing",
        notes="Medians over rounds; 12 approach views of 240x320, full Panda arm, mixed materials.",
    )


if __name__ == "__main__":
    main()
