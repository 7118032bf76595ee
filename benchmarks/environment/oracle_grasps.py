"""Validate grasp physics: ground-truth top-down grasps on isolated test-split objects.

    python -m benchmarks.environment.oracle_grasps [--seeds 30] [--robot panda] \
        [--fingers franka ...]

Each seed places one object of the procedural test split (packed placement: upright, then
settled), or of another built-in set (`--object-set low`: the low objects; its table goes to
`results/oracle_grasps_low.*`), and executes the oracle's grasp
(`rgbgrasp_env.oracle_grasps.top_down_grasp`: from the true mesh and pose, straight down, across
the narrowest direction that fits the hand of the chosen `--fingers`,
`rgbgrasp_env.robot.FINGER_MODELS`).
Writes `results/oracle_grasps.{json,md}` with one row per finger model and material mode.
"""

from __future__ import annotations

import argparse
import collections

import gymnasium as gym
import numpy as np

import rgbgrasp_env  # noqa: F401  (registers the environments)
from benchmarks.results_file import write_results
from rgbgrasp_env.oracle_grasps import OracleConfig, TopDownOracle
from rgbgrasp_env.protocol.round_loop import play_round
from rgbgrasp_env.robot import DEFAULT_FINGERS, FINGER_MODELS


class OneGrasp:
    """Stops the round after its first decision; remembers which object the oracle took."""

    def __init__(self, env) -> None:
        self.env, self.target = env, None

    def before_step(self, obs, info, decision) -> bool:
        if self.target is not None:
            return True
        world = self.env.unwrapped.world
        self.target = world.objects[int(np.flatnonzero(world.present)[0])].mesh
        return False


def run(
    materials: str,
    seeds: int,
    robot: str,
    fingers: str = DEFAULT_FINGERS,
    object_set: str = "test",
    config: OracleConfig = OracleConfig(),
) -> dict:
    """The oracle's row on `seeds` isolated objects of `object_set` (a built-in set's name)."""
    env = gym.make(
        "RGBGrasp/Packed-v1",
        materials=materials,
        num_objects=1,
        num_views=1,
        robot=robot,
        fingers=fingers,
        object_set=object_set,
    )
    oracle = TopDownOracle(env, config)
    successes, reasons = 0, collections.Counter()
    for seed in range(seeds):
        observer = OneGrasp(env)
        (step,) = play_round(env, oracle, seed, observer=observer).steps
        mesh = observer.target
        if step.no_grasp:
            reasons["oracle_found_no_grasp"] += 1
            continue
        successes += int(step.reward)
        if not step.reward:
            reasons[f"{mesh.family}:{step.info['failure_reason']}"] += 1
        print(f"{materials} seed {seed}: {mesh.name} -> {step.reward:g}", flush=True)
    env.close()
    return {
        "objects": "test-split isolated" if object_set == "test" else f"{object_set}-set isolated",
        "table_clearance_m": config.table_clearance,
        "materials": materials,
        "robot": robot,
        "fingers": fingers,
        "attempts": seeds,
        "success_rate": successes / seeds,
        "failures": dict(reasons),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=30)
    parser.add_argument("--robot", default="panda", choices=["panda", "flying"])
    parser.add_argument("--materials", nargs="+", default=["diffuse"])
    parser.add_argument(
        "--object-set", default="test", help="a built-in set: train | test | low | test+low"
    )
    parser.add_argument(
        "--fingers",
        nargs="+",
        default=[DEFAULT_FINGERS],
        choices=FINGER_MODELS,
        help="the Panda's fingers: the real Franka Hand's, gymnasium-robotics' 1.75x ones, or "
        "both (a row each)",
    )
    args = parser.parse_args()
    rows = [
        run(m, args.seeds, args.robot, f, args.object_set)
        for f in args.fingers
        for m in args.materials
    ]
    for row in rows:
        print(row)
    name = "oracle_grasps" if args.object_set == "test" else f"oracle_grasps_{args.object_set}"
    write_results(name, rows, f"Oracle grasps on isolated {args.object_set}-set objects")


if __name__ == "__main__":
    main()
