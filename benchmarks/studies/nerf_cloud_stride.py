"""How dense a NeRF's point cloud must be: in the states a benchmark round decided in, one NeRF
fitted, its cloud rendered at several pixel strides, and the grasp the agent picks on each cloud
executed from that same state.

The clutter benchmark's NeRF methods render depth at every 4th pixel of each view
(`NerfReconstruction.cloud_stride = 4`, about 16k points after thinning, against the 50k cap the
depth-map methods reach), and their excess failures over the ground-truth depth oracle are mostly
grasps whose hand meets true geometry the cloud did not show (`clutter_removal_failures.md`).
This script asks whether a denser cloud removes them, everything else held fixed. For the first
`--rounds` committed rounds of each cell of a benchmark run directory, and every attempt of
those rounds, it replays the logged steps before the attempt (`rgbgrasp_env.protocol.replay_to`,
the protocol's round loop with the logged actions), fits the
method's NeRF on the observation there, builds the cloud at each `--strides` value from that
same NeRF, lets the benchmark's detector and selection pick a grasp on each, and executes each
grasp from the same state (replayed again for each). The `gt-depth` oracle's grasp on the same
observation is executed too, as the ceiling. Each grasp is also set against the objects' true
surfaces (`rgbgrasp_env.protocol.diagnosis.diagnose_grasp`).

    python -m benchmarks.studies.nerf_cloud_stride benchmarks/results/runs/approach_nerf \\
        --cells pile:diffuse packed:mixed --rounds 4

One line per observation goes to `<--out>/observations.jsonl` as it finishes; a rerun skips the
observations there (a line torn by a crash is dropped and redone). Rows, one per (cell,
variant), go to benchmarks/results/<--name>.{json,md}: success rate, failure kinds, cloud size
and time, and each variant's paired difference in success against the first stride.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from benchmarks.results_file import RESULTS_DIR, write_results
from rgbgrasp_agent.policy import METHODS, GraspingAgent, Plan, make_agent
from rgbgrasp_agent.reconstruction.nerf import NerfReconstructor
from rgbgrasp_env.grasp_execution import GraspExecutionConfig
from rgbgrasp_env.protocol.config import ProtocolConfig, load_config
from rgbgrasp_env.protocol.diagnosis import KINDS, diagnose_grasp, true_surfaces
from rgbgrasp_env.protocol.records import (
    load_runs,
    machine_description,
    reopen_jsonl,
    round_key,
)
from rgbgrasp_env.protocol.replay import replay_to
from rgbgrasp_env.protocol.runner import make_env
from rgbgrasp_env.protocol.statistics import paired_ratio_difference, round4, round_interval

ORACLE = "gt-depth"
"""The variant that executes the ground-truth depth oracle's grasp (the ceiling)."""


class FittedReconstructor:
    """A reconstructor that hands out one reconstruction it was given (no fitting)."""

    uses_ground_truth = False

    def __init__(self, reconstruction: Any) -> None:
        self.reconstruction = reconstruction

    def reconstruct(self, obs: Any) -> Any:
        return self.reconstruction


def parse_cell(text: str) -> tuple[str, str]:
    """'pile:mixed' -> ('pile', 'mixed'), with an error that names a malformed cell."""
    scene, sep, materials = text.partition(":")
    if not sep or scene not in ("pile", "packed") or not materials:
        raise argparse.ArgumentTypeError(
            f"a cell is <pile|packed>:<materials>, e.g. pile:mixed; got {text!r}"
        )
    return scene, materials


def _variant_record(plan: Plan, surfaces, outcome: dict, hand) -> dict:
    record: dict[str, Any] = {
        "num_points": plan.num_points,
        "cloud_s": round(plan.timing["cloud_s"], 3),
        "detect_s": round(plan.timing["detect_s"], 3),
        "grasp_pose": None if plan.grasp is None else np.round(plan.grasp.pose7(), 6).tolist(),
        "width": None if plan.grasp is None else round(plan.grasp.width, 6),
        "kind": None,
        "target_material": None,
    }
    if plan.grasp is not None:
        d = diagnose_grasp(surfaces, plan.grasp, hand, GraspExecutionConfig().transit_distance)
        record.update(kind=d.kind, target_material=d.target_material)
    record.update(outcome)
    return record


def run_observation(
    config: ProtocolConfig, lines: list[dict], attempt: int, strides: Sequence[int]
) -> dict | None:
    """Plan and execute every variant on the state before logged `attempt` of a round (its
    attempt lines, in order); its log line, or None if the replay left the logged scene."""
    first = lines[0]
    method, scene, materials = first["method"], first["scene"], first["materials"]
    env = make_env(config, scene, materials, first["trajectory"])
    try:
        state = replay_to(env, lines, attempt)
        if state is None:
            return None
        obs, info = state
        workspace = env.unwrapped.workspace
        surfaces = true_surfaces(env.unwrapped.world)
        torch.manual_seed(first["seed"])
        agent = config.policy(method).build(workspace)  # as the run built it, options and all
        if not isinstance(getattr(agent, "reconstructor", None), NerfReconstructor):
            raise ValueError(f"{method!r} of the run is not a NeRF method of the built-in agent")
        detector, hand = agent.detector, agent.hand
        start = time.perf_counter()
        fitted = agent.reconstructor.reconstruct(obs)
        fit_s = time.perf_counter() - start
        plans = {
            f"stride {s}": GraspingAgent(
                FittedReconstructor(dataclasses.replace(fitted, cloud_stride=s)),
                detector,
                workspace,
                hand=hand,
            ).decide(obs)
            for s in strides
        }
        oracle = make_agent(ORACLE, workspace, hand=hand, detector=detector)
        plans[ORACLE] = oracle.decide(obs, info)
        variants = {}
        for name, plan in plans.items():
            if replay_to(env, lines, attempt) is None:  # deterministic: it replayed once
                raise RuntimeError(
                    f"{method} / {scene} / {materials} round {first['round']}: the replay to "
                    f"attempt {attempt} ended otherwise the second time"
                )
            _, _, _, _, step = env.step(plan.action)
            outcome = {
                "outcome": step["outcome"],
                "failure_reason": plan.no_grasp_reason or step.get("failure_reason", ""),
                "grasped_object": step.get("grasped_object"),
            }
            variants[name] = _variant_record(plan, surfaces, outcome, hand)
    finally:
        env.close()
    logged = lines[attempt]
    return {
        **{k: first[k] for k in ("method", "scene", "materials", "trajectory", "round", "seed")},
        "attempt": attempt,
        "strides": list(strides),
        "logged_outcome": logged["outcome"],
        "fit_s": round(fit_s, 3),
        "machine": machine_description(),
        "variants": variants,
    }


def summarize(lines: Sequence[dict]) -> list[dict]:
    """One row per (method, scene, materials, trajectory, variant) over the observations: their
    success rate, failure kinds and no-grasp share (fractions of the observations), mean cloud
    size and seconds, and the paired difference in success against the cell's first variant
    with its 95 % interval that takes the rounds as the independent units (observations of one
    round share its scene; `statistics.paired_ratio_difference`)."""
    cells: dict[tuple[str, str, str, str], list[dict]] = {}
    for line in lines:
        key = (line["method"], line["scene"], line["materials"], line["trajectory"])
        cells.setdefault(key, []).append(line)
    rows = []
    for (method, scene, materials, trajectory), cell in sorted(cells.items()):
        names = list(cell[0]["variants"])
        rounds = sorted({line["round"] for line in cell})
        success = {
            n: np.array([line["variants"][n]["outcome"] == "success" for line in cell], float)
            for n in names
        }
        of_round = np.array([line["round"] for line in cell])
        for name in names:
            records = [line["variants"][name] for line in cell]
            row = {
                "method": ORACLE if name == ORACLE else method,
                "cloud": name,
                "scene": scene,
                "materials": materials,
                "trajectory": trajectory,
                "rounds": len(rounds),
                "observations": len(cell),
                "success_rate": round(float(success[name].mean()), 4),
                "logged_success_rate": round(
                    float(np.mean([line["logged_outcome"] == "success" for line in cell])), 4
                ),
                "no_grasp": round(float(np.mean([r["grasp_pose"] is None for r in records])), 4),
            }
            for kind in KINDS:
                failed = [r["kind"] == kind and r["outcome"] != "success" for r in records]
                row[f"failed_{kind}"] = round(float(np.mean(failed)), 4)
            row["num_points"] = round(float(np.mean([r["num_points"] for r in records])))
            row["cloud_s"] = round(float(np.mean([r["cloud_s"] for r in records])), 3)
            row["detect_s"] = round(float(np.mean([r["detect_s"] for r in records])), 3)
            if name != names[0]:
                per_round = [
                    [
                        (float(success[n][of_round == r].sum()), float((of_round == r).sum()))
                        for r in rounds
                    ]
                    for n in (name, names[0])
                ]
                diff, interval = paired_ratio_difference(*per_round)
                row[f"success_vs_{names[0].replace(' ', '_')}"] = round4(diff)
                row["success_diff_ci95"] = round_interval(interval)
            rows.append(row)
    return rows


NOTES = (
    "Per observation of the first rounds of each cell (the state the benchmark's logged "
    "decision was taken in, replayed): one NeRF fitted, its cloud rendered at each pixel "
    "stride, and the grasp the benchmark's detector and selection pick on it executed from that "
    "state; `gt-depth` executes the oracle's grasp on the same observation. `success_rate`: "
    "grasps that succeeded, over the observations; `logged_success_rate`: how the benchmark's "
    "own decisions there ended (its NeRF fitted in the run); `no_grasp`: observations where no "
    "grasp was selected; `failed_<kind>`: failed grasps of each kind "
    "(`rgbgrasp_env/protocol/diagnosis.py`); `num_points`, `cloud_s`, `detect_s`: cloud "
    "size and seconds to build it and to detect on it; `success_vs_<first>`: mean paired "
    "difference in success against the first variant on the same observations, with a 95 % "
    "interval (paired over rounds, `statistics.paired_ratio_difference`). "
    "See `benchmarks/studies/nerf_cloud_stride.py`."
)


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run_dir", type=Path, help="a clutter benchmark run directory")
    parser.add_argument("--method", default="rgbgrasp", help="a NeRF method of the run")
    parser.add_argument(
        "--cells", type=parse_cell, nargs="+", default=[("pile", "diffuse"), ("packed", "mixed")]
    )
    parser.add_argument("--trajectory", default="approach")
    parser.add_argument("--rounds", type=int, default=4, help="first committed rounds per cell")
    parser.add_argument("--strides", type=int, nargs="+", default=[4, 2])
    parser.add_argument("--out", type=Path, default=Path("runs/nerf_cloud_stride"))
    parser.add_argument("--results", type=Path, default=RESULTS_DIR)
    parser.add_argument("--name", default="nerf_cloud_stride")
    args = parser.parse_args(argv)
    if args.method not in METHODS or METHODS.get(args.method).reconstructor != "nerf":
        nerf = [m for m in METHODS.names() if METHODS.get(m).reconstructor == "nerf"]
        parser.error(f"--method must be a NeRF method ({', '.join(nerf)}), got {args.method!r}")
    if any(s < 1 for s in args.strides):
        parser.error(f"strides must be >= 1, got {args.strides}")
    if not (args.run_dir / "config.json").is_file():
        sys.exit(f"{args.run_dir} is not a benchmark run directory (no config.json)")
    config = load_config(args.run_dir)
    rounds, attempts = load_runs([args.run_dir])
    cells = [tuple(c) for c in args.cells]
    by_round: dict[tuple, list[dict]] = {}
    for a in sorted(attempts, key=lambda a: a["attempt"]):
        by_round.setdefault(round_key(a), []).append(a)
    chosen = {}  # (scene, materials, round) -> its attempt lines in order
    for scene, materials in cells:
        cell = (args.method, scene, materials, args.trajectory)
        indices = sorted(r["round"] for r in rounds if round_key(r)[:4] == cell)
        if not indices:
            sys.exit(f"{args.run_dir} has no committed round of {' / '.join(cell)}")
        for index in indices[: args.rounds]:
            chosen[(scene, materials, index)] = by_round[cell + (index,)]
    args.out.mkdir(parents=True, exist_ok=True)
    log = args.out / "observations.jsonl"
    logged = reopen_jsonl(log)
    ours = [
        x
        for x in logged
        if (x["method"], x["trajectory"], x["strides"])
        == (args.method, args.trajectory, args.strides)
        and (x["scene"], x["materials"], x["round"]) in chosen
    ]
    done = {(x["scene"], x["materials"], x["round"], x["attempt"]) for x in ours}
    todo = [
        (*key, k)
        for key, lines in chosen.items()
        for k in range(len(lines))
        if (*key, k) not in done
    ]
    print(f"{len(done)} observations logged in {log}, {len(todo)} to run", flush=True)
    for i, (scene, materials, index, attempt) in enumerate(todo):
        where = f"{scene} {materials} round {index} attempt {attempt}"
        line = run_observation(config, chosen[(scene, materials, index)], attempt, args.strides)
        if line is None:
            print(f"{where}: skipped, the replay left the logged scene before it", flush=True)
            continue
        with open(log, "a") as f:
            f.write(json.dumps(line) + "\n")
        ours.append(line)
        outcomes = ", ".join(f"{n}: {v['outcome']}" for n, v in line["variants"].items())
        print(
            f"[{i + 1}/{len(todo)}] {where}, logged {line['logged_outcome']}: {outcomes}",
            flush=True,
        )
    rows = summarize(ours)
    title = f"NeRF cloud density: {args.method}'s grasps at each pixel stride of its cloud"
    # The machine that measured the observations' seconds, not the one that tables them.
    machines = sorted({line.get("machine", "not recorded") for line in ours})
    path = write_results(args.name, rows, title, args.results, NOTES, machine="; ".join(machines))
    print(path.with_suffix(".md").read_text())


if __name__ == "__main__":
    main()
