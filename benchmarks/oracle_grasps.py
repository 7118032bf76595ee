"""Validate grasp physics: ground-truth top-down grasps on isolated test-split objects.

    python -m benchmarks.oracle_grasps [--seeds 30] [--robot panda]

Each seed places one object of the procedural test split (packed placement: upright, then
settled) and executes the oracle's grasp (`rgbgrasp_env.oracle_grasps.top_down_grasp`: from the
true mesh and pose, straight down, across the narrowest direction that fits the hand).
Writes `results/oracle_grasps.{json,md}` with one row per material mode.
"""

from __future__ import annotations

import argparse
import collections

import gymnasium as gym
import numpy as np

import rgbgrasp_env  # noqa: F401  (registers the environments)
from benchmarks.results_file import write_results
from rgbgrasp_env.oracle_grasps import top_down_grasp
from rgbgrasp_task.grasp import grasp_action


def run(materials: str, seeds: int, robot: str) -> dict:
    env = gym.make(
        "RGBGrasp/Packed-v0", materials=materials, num_objects=1, num_views=1, robot=robot
    )
    successes, reasons = 0, collections.Counter()
    for seed in range(seeds):
        env.reset(seed=seed)
        world = env.unwrapped.world
        i = int(np.flatnonzero(world.present)[0])
        grasp = top_down_grasp(world, i)
        if grasp is None:
            reasons["oracle_found_no_grasp"] += 1
            continue
        _, reward, _, _, info = env.step(grasp_action(grasp.T_world_tcp, grasp.width))
        successes += int(reward)
        if not reward:
            reasons[f"{world.objects[i].mesh.family}:{info['failure_reason']}"] += 1
        print(f"{materials} seed {seed}: {world.objects[i].mesh.name} -> {reward}", flush=True)
    env.close()
    return {
        "objects": "test-split isolated",
        "materials": materials,
        "robot": robot,
        "attempts": seeds,
        "success_rate": successes / seeds,
        "failures": dict(reasons),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=30)
    parser.add_argument("--robot", default="panda", choices=["panda", "flying"])
    parser.add_argument("--materials", nargs="+", default=["diffuse"])
    args = parser.parse_args()
    rows = [run(m, args.seeds, args.robot) for m in args.materials]
    for row in rows:
        print(row)
    write_results("oracle_grasps", rows, "Oracle grasps on isolated test-split objects")


if __name__ == "__main__":
    main()
