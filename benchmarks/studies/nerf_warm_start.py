"""Warm start against from-scratch NeRF training over the observations of a round.

Within a clutter-removal round the scene changes only where an object was lifted (and where its
neighbours slid), so the NeRF of the previous attempt is a good initialisation for the next one.
For each seeded scene this script runs a chain of `--grasps` ground-truth oracle grasps (so the
scene changes as it does in a round) and reconstructs every observation after the first:

- `scratch`: from scratch with the preset's steps (the paper);
- `warm`: warm-started from the same variant's previous reconstruction with each of
  `--warm-steps` (the plug-in `benchmarks.studies.warm_start.WarmStartReconstructor`), uniform
  rays as the preset has them.

The committed `nerf_warm_start.md` also holds `warm-focus` rows (half of each batch drawn from
the pixels where the previous model disagreed with the new views), an option removed from the
library since: commit 96f0e41 reruns them (`benchmarks/studies/README.md`).

Each observation is scored by the benchmark's depth RMSE over workspace pixels and by whether
the grasp the agent would execute on its cloud (the benchmark's detector and selection) closes
on nothing: no true object surface point lies in the region its fingers close over (the
failure diagnosis' `closing_region_mask`; the committed `nerf_warm_start.md` was measured with a
1 x 2 cm box around the TCP instead). A warm start that keeps a
lifted object's ghost proposes grasps on it. Time and RMSE ratios are taken against `scratch`
on the same observation.

    python -m benchmarks.studies.nerf_warm_start --scenes pile packed --seeds 3 --grasps 3

Rows go to benchmarks/results/<--name>.{json,md} (default nerf_warm_start).
"""

from __future__ import annotations

import argparse
from collections import defaultdict

import gymnasium as gym
import numpy as np
import torch

import rgbgrasp_env  # noqa: F401  (registers the environments)
from benchmarks.results_file import RESULTS_DIR, write_results
from benchmarks.studies.warm_start import WarmStartReconstructor
from rgbgrasp_agent.nerf import preset
from rgbgrasp_agent.policy import GraspingAgent, make_agent
from rgbgrasp_agent.reconstruction.nerf import NerfReconstructor
from rgbgrasp_env.protocol.diagnosis import true_surfaces
from rgbgrasp_env.protocol.round_loop import play_round
from rgbgrasp_task.depth_metrics import depth_maps_rmse
from rgbgrasp_task.hand import HandGeometry
from rgbgrasp_task.hand_collision import closing_region_mask


def closes_on_nothing(grasp, surfaces, hand: HandGeometry) -> bool:
    """Whether no true object surface point lies in the region the fingers of `hand` close over
    (the failure diagnosis' `closing_region_mask`)."""
    return not any(closing_region_mask(s.points, grasp, hand).any() for s in surfaces)


def score(agent, obs, info, workspace, stride: int, surfaces) -> tuple[float, float, float]:
    """(seconds to reconstruct, depth RMSE in metres, 1 if the agent's grasp closes on nothing
    else 0; NaN when it finds no grasp) of one observation."""
    plan = agent.decide(obs)
    rmse = depth_maps_rmse(
        plan.depth_maps(stride),
        info["gt_depth"],
        obs["cam2world_cv"],
        obs["intrinsic_cv"],
        workspace,
        stride,
    )
    hand = agent.hand  # the environment's, which the agent plans with
    empty = np.nan if plan.grasp is None else float(closes_on_nothing(plan.grasp, surfaces, hand))
    return plan.timing["reconstruct_s"], float(rmse), empty


class ScoreLaterObservations:
    """Observes the oracle's round: fits the variants' first NeRF on the first observation (the
    warm starts continue from it), scores every variant on each later one, and stops the round
    after `grasps` oracle grasps."""

    def __init__(
        self, env, agents: dict[str, GraspingAgent], grasps: int, stride: int, label: str
    ) -> None:
        self.env, self.agents, self.grasps = env, agents, grasps
        self.stride, self.label = stride, label
        self.seen = 0
        self.scores: dict[str, list[tuple[float, float, float]]] = defaultdict(list)

    def before_step(self, obs: dict, info: dict, decision) -> bool:
        workspace = next(iter(self.agents.values())).workspace
        if self.seen == 0:
            first = self.agents["scratch"].reconstructor.reconstruct(obs)
            for agent in self.agents.values():
                if isinstance(agent.reconstructor, WarmStartReconstructor):
                    agent.reconstructor.continue_from(first)
        else:
            line = []
            surfaces = true_surfaces(self.env.unwrapped.world)
            for run, agent in self.agents.items():
                s = score(agent, obs, info, workspace, self.stride, surfaces)
                self.scores[run].append(s)
                line.append(f"{run} {s[0]:.1f} s {1000 * s[1]:.1f} mm empty {s[2]:.0f}")
            print(f"{self.label} grasp {self.seen}: " + " | ".join(line), flush=True)
        self.seen += 1
        return self.seen > self.grasps  # scored after `grasps` oracle grasps: stop


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--preset", default="rgbgrasp", help="NeRF preset of every run")
    parser.add_argument("--scenes", nargs="+", default=["pile", "packed"])
    parser.add_argument("--materials", default="mixed")
    parser.add_argument("--seeds", type=int, default=3, help="scenes per scene type (seeds 0..)")
    parser.add_argument("--grasps", type=int, default=3, help="oracle grasps per scene")
    parser.add_argument("--warm-steps", type=int, nargs="+", default=[100])
    parser.add_argument("--steps", type=int, default=None, help="from-scratch steps (preset's)")
    parser.add_argument("--rmse-stride", type=int, default=2)
    parser.add_argument("--name", default="nerf_warm_start", help="results file stem")
    args = parser.parse_args()

    config = preset(args.preset)
    scratch_steps = args.steps or config.trainer.steps
    runs = {"scratch": (None, scratch_steps)}
    for w in args.warm_steps:
        runs[f"warm {w}"] = (w, w)

    rows = []
    for scene in args.scenes:
        env = gym.make(
            "RGBGrasp/Packed-v1" if scene == "packed" else "RGBGrasp/Pile-v1",
            materials=args.materials,
            object_set="test",
        )
        workspace = env.unwrapped.workspace
        hand = env.unwrapped.hand  # the fingers the environment executes with
        oracle = make_agent("gt-depth", workspace, hand=hand)
        scores = defaultdict(list)  # run -> [(s, rmse, on nothing)] per later observation

        def reconstructor(warm_steps: int | None, workspace=workspace):
            scratch = NerfReconstructor(config, workspace, steps=args.steps)
            return scratch if warm_steps is None else WarmStartReconstructor(scratch, warm_steps)

        for seed in range(args.seeds):
            torch.manual_seed(seed)
            agents = {
                run: make_agent(None, workspace, hand=hand, reconstructor=reconstructor(w))
                for run, (w, _) in runs.items()
            }
            observer = ScoreLaterObservations(
                env, agents, args.grasps, args.rmse_stride, f"{scene} seed {seed}"
            )
            result = play_round(env, oracle, seed, observer=observer)
            if result.end != "stopped":
                print(f"{scene} seed {seed}: the round ended after {len(result.steps)} grasps")
            for run, values in observer.scores.items():
                scores[run].extend(values)
        env.close()
        if not scores["scratch"]:
            continue
        base = np.asarray(scores["scratch"])
        for run, (_, steps) in runs.items():
            a = np.asarray(scores[run])
            rows.append(
                {
                    "preset": args.preset,
                    "scene": scene,
                    "materials": args.materials,
                    "start": run.split()[0],
                    "steps": steps,
                    "observations": len(a),
                    "reconstruct_s": round(float(a[:, 0].mean()), 3),
                    "depth_rmse_m": round(float(a[:, 1].mean()), 6),
                    "grasps_on_nothing": round(float(np.nanmean(a[:, 2])), 3),
                    "time_vs_scratch": round(float(np.mean(a[:, 0] / base[:, 0])), 3),
                    "rmse_vs_scratch": round(float(np.mean(a[:, 1] / base[:, 1])), 3),
                }
            )
    path = write_results(
        args.name,
        rows,
        "NeRF warm start against from-scratch over the observations of a round",
        RESULTS_DIR,
        notes=(
            "Means over the observations after the first of each scene (one per oracle grasp). "
            "grasps_on_nothing: fraction of them whose selected grasp has no true object point "
            "between its fingers (observations without a grasp left out)."
        ),
    )
    print(path.with_suffix(".md").read_text())


if __name__ == "__main__":
    main()
