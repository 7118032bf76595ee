"""The grasping ceiling: the built-in detector on ground-truth clouds, in clutter-removal rounds.

Every view of the observation is back-projected with its ground-truth depth
(`info["gt_depth"]`, which a policy never sees), the views are fused in the world frame by the
`gt-depth` oracle reconstructor (cropped to the workspace grown by its margin, thinned to 2 mm
voxels, capped at 50k points) and handed to the `antipodal` detector, configured with the
hand of the environment's fingers (`--fingers`: the real Franka Hand by default, or the
gymnasium-robotics model's 1.75x fingers). The best grasp is executed; no grasp ends the round.
Perception is perfect here, so every failure is the detector's (or the robot's): the number
every perception method is measured against.

    python -m benchmarks.studies.grasp_ceiling   # writes results/grasp_ceiling.{json,md}
    python -m benchmarks.studies.grasp_ceiling --rows isolated:diffuse:2 pile:mixed:1

Success rate = successful grasps / attempts; declutter rate = objects removed / objects placed,
both pooled over the rounds of a row (VGN's clutter-removal protocol).
"""

from __future__ import annotations

import argparse
import collections
import json
from pathlib import Path

import gymnasium as gym
import numpy as np

import rgbgrasp_env  # noqa: F401  (registers the environments)
from benchmarks.results_file import RESULTS_DIR, write_results
from rgbgrasp_agent.policy import GraspingAgent, make_agent
from rgbgrasp_env.protocol.round_loop import play_round
from rgbgrasp_env.robot import FINGER_MODELS, finger_hand
from rgbgrasp_task.options import parse_options
from rgbgrasp_task.workspace import Workspace

DEFAULT_ROWS = [
    "isolated:diffuse:20",
    "pile:diffuse:8",
    "pile:mixed:8",
    "packed:diffuse:8",
    "packed:mixed:8",
]


def run_round(env, oracle: GraspingAgent, seed: int) -> dict:
    """One clutter-removal round of the oracle (the protocol's round loop); its summary line."""
    result = play_round(env, oracle, seed)
    reasons: collections.Counter = collections.Counter()
    for step in result.steps:
        if step.no_grasp:
            reasons["no_grasp"] += 1
        elif step.reward <= 0:
            reasons[step.info.get("failure_reason") or "failure"] += 1
    return {
        "seed": seed,
        "objects": result.objects,
        "removed": result.removed,
        "attempts": result.attempts,
        "successes": result.successes,
        "reasons": dict(reasons),
        "detect_s": [s.decision.timing["detect_s"] for s in result.steps],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--rows",
        nargs="+",
        default=DEFAULT_ROWS,
        help="scene:materials:rounds per table row; scene is isolated (one object), pile, packed",
    )
    parser.add_argument("--objects", type=int, default=5, help="objects per pile/packed scene")
    parser.add_argument("--num-views", type=int, default=12)
    parser.add_argument("--robot", default="panda", choices=["panda", "flying"])
    parser.add_argument(
        "--fingers", default="franka", choices=FINGER_MODELS, help="the environment's fingers"
    )
    parser.add_argument("--seed", type=int, default=0, help="first scene seed")
    parser.add_argument(
        "--detector-option",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a field of AntipodalDetectorConfig (VALUE is JSON or text; repeatable), e.g. "
        "finger_clearance=0.008",
    )
    parser.add_argument("--out", type=Path, default=RESULTS_DIR)
    args = parser.parse_args()

    workspace = Workspace()
    try:
        options = parse_options(args.detector_option)
    except ValueError as error:
        parser.error(f"--detector-option: {error}")
    # The best-scored grasp, feasible or not: the detector alone is measured.
    oracle = make_agent(
        "gt-depth",
        workspace,
        hand=finger_hand(args.fingers),
        select="best",
        detector_options=options,
    )
    rows = []
    args.out.mkdir(parents=True, exist_ok=True)
    round_log = open(args.out / "grasp_ceiling_rounds.jsonl", "w")  # one line per round, as run
    for spec in args.rows:
        scene, materials, n_rounds = spec.split(":")
        env_id = "RGBGrasp/Packed-v1" if scene == "packed" else "RGBGrasp/Pile-v1"
        env = gym.make(
            env_id,
            num_objects=1 if scene == "isolated" else args.objects,
            materials=materials,
            num_views=args.num_views,
            robot=args.robot,
            fingers=args.fingers,
            object_set="test",
            workspace=workspace,
        )
        rounds = []
        for r in range(int(n_rounds)):
            seed = args.seed + r
            result = run_round(env, oracle, seed)
            rounds.append(result)
            round_log.write(json.dumps({"scene": scene, "materials": materials, **result}) + "\n")
            round_log.flush()
            print(
                f"{scene:8s} {materials:8s} seed {seed:3d}: {result['successes']}/"
                f"{result['attempts']} grasps, {result['removed']}/{result['objects']} "
                f"removed {result['reasons']}",
                flush=True,
            )
        env.close()
        attempts = sum(r["attempts"] for r in rounds)
        detect = [t for r in rounds for t in r["detect_s"]]
        reasons: collections.Counter = collections.Counter()
        for r in rounds:
            reasons.update(r["reasons"])
        rows.append(
            {
                "scene": scene,
                "materials": materials,
                "fingers": args.fingers,
                "rounds": len(rounds),
                "attempts": attempts,
                "success_rate": round(sum(r["successes"] for r in rounds) / max(attempts, 1), 4),
                "declutter_rate": round(
                    sum(r["removed"] for r in rounds) / max(sum(r["objects"] for r in rounds), 1),
                    4,
                ),
                "detect_s_per_50k": round(float(np.median(detect)), 4) if detect else None,
                "failures": dict(reasons),
            }
        )
        print(json.dumps(rows[-1]), flush=True)

    round_log.close()
    notes = f"robot={args.robot}, views={args.num_views}, detector options: {options or 'defaults'}"
    write_results(
        "grasp_ceiling",
        rows,
        "Grasping ceiling: built-in detector on ground-truth clouds",
        out_dir=args.out,
        notes=notes,
    )


if __name__ == "__main__":
    main()
