"""Time the environment on this machine: scene reset, per-view capture, grasp execution.

    python -m benchmarks.speed.env_timing [--rounds 3]

For each scene type, a full Panda arm, 12 approach views of 240 x 320 pixels, the privileged
top-down oracle as the policy (so grasps really execute), through the protocol's round loop.
`reset_s` is `reset()`'s scene generation plus its first trajectory (the environment's own
timing); `capture_per_view_s` is one view of a trajectory (arm motion, IK and rendering),
`grasp_s` one executed grasp (without settling and recapture).
Writes `results/env_timing.{json,md}`.
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np

import rgbgrasp_env  # noqa: F401  (registers the environments)
from benchmarks.results_file import write_results
from rgbgrasp_env.oracle_grasps import TopDownOracle
from rgbgrasp_env.protocol.round_loop import play_round


class FirstSteps:
    """Observes the oracle's round: the capture time of the first observation, and stops
    after `steps` executed grasps."""

    def __init__(self, steps: int) -> None:
        self.steps, self.seen, self.first_info = steps, 0, None

    def before_step(self, obs: dict, info: dict, decision) -> bool:
        if self.first_info is None:
            self.first_info = info
        self.seen += 1
        return self.seen > self.steps


def time_scene(scene: str, rounds: int, sensor_depth: bool) -> dict:
    env = gym.make(
        f"RGBGrasp/{scene.capitalize()}-v1", materials="mixed", sensor_depth=sensor_depth
    )
    oracle = TopDownOracle(env)
    resets, captures, grasps = [], [], []
    for seed in range(rounds):
        observer = FirstSteps(3)
        result = play_round(env, oracle, seed, observer=observer)
        timing = observer.first_info["timing"]
        resets.append(timing["scene_s"] + timing["capture_s"])
        captures.append(timing["capture_s"] / env.unwrapped.num_views)
        for step in result.steps:
            if step.no_grasp:
                continue
            grasps.append(step.info["timing"]["grasp_s"])
            if "capture_s" in step.info["timing"]:
                captures.append(step.info["timing"]["capture_s"] / env.unwrapped.num_views)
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
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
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
