"""Low objects (lids, coasters, dominoes: the "low" set, 5 to 20 mm tall as they rest): the
oracle on isolated ones, and whole rounds of the low set mixed into the test set ("test+low"),
for the antipodal detector as it ships (`plan_on_pads`) and as it was before.

    python -m benchmarks.environment.low_objects [--methods gt-depth rgbgrasp] [--rounds 10] \
        [--workers 2]

Runs, each resumed where it stopped when the command is given again (a run longer than a
session continues with the same command):

- the oracle (`rgbgrasp_env.oracle_grasps`), `--oracle-seeds` isolated objects per row: the low
  set at the oracle's former fingertip clearance (6 mm) and at today's (3 mm), and the test
  split at today's, beside the low set's failures;
- for every method, pile and packed rounds of "test+low", mixed materials, with the detector as
  it ships (`<method>_pads`) and as it was (`<method>_former`, `plan_on_pads=False`), on the
  same seeds, in `--out` (one run directory each). NeRF methods share one fit cache
  (`--fit-cache`, not committed), so a state both detectors reach is fitted once.

Then `benchmarks/results/low_objects_oracle.{json,md}` (the oracle's rows),
`benchmarks/results/low_objects.{json,md}` (per method, detector and scene, SR and DR over all
objects, and over the low objects alone: placed, removed) and
`benchmarks/results/low_objects_paired.{json,md}` (the two detectors' differences, paired by
seed). The
decision benchmark's pairing on the standard states is `rgbgrasp-decisions` and
`benchmarks.studies.decision_observations` (the commands are in `low_objects.md`).
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from pathlib import Path

import gymnasium as gym
import numpy as np

import rgbgrasp_env  # noqa: F401  (registers the environments)
from benchmarks import clutter_removal
from benchmarks.environment.oracle_grasps import run as oracle_run
from benchmarks.results_file import RESULTS_DIR, invoked_command, write_results
from rgbgrasp_agent.policy import METHODS
from rgbgrasp_env.oracle_grasps import OracleConfig
from rgbgrasp_env.protocol.records import read_jsonl
from rgbgrasp_env.protocol.statistics import (
    excludes_zero,
    paired_ratio_difference,
    ratio_ci95,
    round4,
    round_interval,
)

RUNS_DIR = RESULTS_DIR / "runs" / "low_objects"
"""Where the rounds' run directories and the oracle's rows (`oracle_rows.json`) go."""
OBJECT_SET = "test+low"
LOW_PREFIX = "low_"
"""Names of the low set's objects start with this (`rgbgrasp_env.objects.low_object_set`)."""
DETECTORS: dict[str, dict] = {"pads": {}, "former": {"plan_on_pads": False}}
"""The detector's options per label: as it ships, and as it was before it planned on pads."""
FORMER_ORACLE_CLEARANCE = 0.006
"""The oracle's fingertip clearance above the table until 2026-12-25, metres."""


def oracle_rows(out: Path, seeds: int) -> list[dict]:
    """The oracle's rows, each measured once and kept in `out/oracle_rows.json`."""
    path = out / "oracle_rows.json"
    done = json.loads(path.read_text()) if path.exists() else []
    wanted = [
        ("low", FORMER_ORACLE_CLEARANCE),
        ("low", OracleConfig().table_clearance),
        ("test", OracleConfig().table_clearance),
    ]
    for object_set, clearance in wanted:
        key = {"objects": f"{object_set}-set isolated", "table_clearance_m": clearance}
        if any(all(row.get(k) == v for k, v in key.items()) for row in done):
            continue
        row = oracle_run(
            "diffuse", seeds, "panda", object_set=object_set,
            config=OracleConfig(table_clearance=clearance),
        )  # fmt: skip
        done.append({**row, "objects": key["objects"]})
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(done, indent=2) + "\n")
    return done


def run_rounds(
    run_dir: Path, method: str, detector: str, rounds: int, workers: int, fit_cache: Path
) -> None:
    """Play (or go on with) the rounds of `method` with the `detector` label's options."""
    if (run_dir / "config.json").exists():
        argv = ["--resume", str(run_dir)]
    else:
        argv = ["--methods", method, "--variant", f"{method}-{detector}"]
        argv += ["--scenes", "pile", "packed", "--materials", "mixed"]
        argv += ["--object-set", OBJECT_SET, "--rounds", str(rounds), "--out", str(run_dir)]
        for key, value in DETECTORS[detector].items():
            argv += ["--detector-option", f"{key}={json.dumps(value)}"]
        if METHODS.get(method).reconstructor == "nerf":  # the fits are worth keeping
            argv += ["--reconstructor-option", f"fit_cache={fit_cache}"]
    clutter_removal.main([*argv, "--workers", str(workers)])


def placed_objects(scene: str, seeds: list[int], num_objects: int) -> dict[int, list[str]]:
    """Names of the objects each round of `scene` with one of `seeds` starts with, by seed
    (the scene is the same whatever the views, so one environment with one small view builds
    them all)."""
    env = gym.make(
        f"RGBGrasp/{scene.capitalize()}-v1", object_set=OBJECT_SET, num_objects=num_objects,
        num_views=1, image_size=(48, 64), materials="mixed",
    )  # fmt: skip
    placed = {}
    for seed in seeds:
        env.reset(seed=seed)
        world = env.unwrapped.world
        placed[seed] = [world.objects[i].mesh.name for i in np.flatnonzero(world.present)]
    env.close()
    return placed


def rounds_rows(run_dir: Path, detector: str, placed: dict) -> list[dict]:
    """Rows per (method, scene) of a run directory: all objects, and the low ones alone."""
    config = json.loads((run_dir / "config.json").read_text())
    rounds = read_jsonl(run_dir / "rounds.jsonl")
    attempts = read_jsonl(run_dir / "attempts.jsonl")
    rows = []
    for scene in config["scenes"]:
        cell = [r for r in rounds if r["scene"] == scene]
        if not cell:
            continue
        missing = [r["seed"] for r in cell if (scene, r["seed"]) not in placed]
        if missing:
            built = placed_objects(scene, missing, config["num_objects"])
            placed.update({(scene, seed): names for seed, names in built.items()})
        low_placed, low_removed = [], []
        for r in cell:
            key = (scene, r["seed"])
            low = [n for n in placed[key] if n.startswith(LOW_PREFIX)]
            grasped = {
                a["grasped_object"]
                for a in attempts
                if a["scene"] == scene and a["seed"] == r["seed"] and a["outcome"] == "success"
            }
            low_placed.append(len(low))
            low_removed.append(sum(n in grasped for n in low))
        successes = [r["successes"] for r in cell]
        tries = [r["attempts"] for r in cell]
        removed, objects = [r["removed"] for r in cell], [r["objects"] for r in cell]
        rows.append(
            {
                "method": cell[0]["policy"],
                "variant": cell[0]["method"],
                "detector": detector,
                "hand": config["fingers"],
                "object_set": config["object_set"],
                "scene": scene,
                "materials": "+".join(config["materials"]),
                "rounds": len(cell),
                "attempts": sum(tries),
                "success_rate": round4(sum(successes) / max(sum(tries), 1)),
                "declutter_rate": round4(sum(removed) / max(sum(objects), 1)),
                "declutter_rate_ci95": round_interval(ratio_ci95(removed, objects)),
                "low_placed": sum(low_placed),
                "low_removed": sum(low_removed),
                "low_declutter_rate": round4(sum(low_removed) / max(sum(low_placed), 1)),
                "low_declutter_rate_ci95": round_interval(ratio_ci95(low_removed, low_placed)),
                "rounds_ended_no_grasp": sum(r["end"] == "no_grasp" for r in cell),
            }
        )
    return rows


def paired_rows(run_dirs: dict[str, Path], method: str) -> list[dict]:
    """Per scene, the shipped detector's SR and DR less the former one's, paired by seed
    (`paired_ratio_difference`: the same scene, each detector's own round in it)."""
    rounds = {
        detector: {(r["scene"], r["seed"]): r for r in read_jsonl(path / "rounds.jsonl")}
        for detector, path in run_dirs.items()
    }
    pads, former = rounds["pads"], rounds["former"]
    rows = []
    for scene in dict.fromkeys(scene for scene, _ in pads):
        keys = sorted(k for k in pads if k[0] == scene and k in former)
        row = {"method": method, "scene": scene, "rounds": len(keys)}
        for rate, (num, den) in {
            "sr": ("successes", "attempts"),
            "dr": ("removed", "objects"),
        }.items():
            a = [(pads[k][num], pads[k][den]) for k in keys]
            b = [(former[k][num], former[k][den]) for k in keys]
            difference, interval = paired_ratio_difference(a, b)
            row[f"{rate}_difference"] = round4(difference)
            row[f"{rate}_difference_ci95"] = round_interval(interval)
            row[f"{rate}_significant"] = excludes_zero(round_interval(interval))
        rows.append(row)
    return rows


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.environment.low_objects", description=__doc__.split("\n\n")[0]
    )
    parser.add_argument("--methods", nargs="+", default=["gt-depth", "rgbgrasp"])
    parser.add_argument("--rounds", type=int, default=10, help="rounds per cell (10)")
    parser.add_argument("--workers", type=int, default=1, help="worker processes (1)")
    parser.add_argument("--oracle-seeds", type=int, default=36, help="objects per oracle row")
    parser.add_argument("--out", type=Path, default=RUNS_DIR, help="run directories")
    parser.add_argument("--fit-cache", type=Path, default=Path("runs/fit_cache/low_objects"))
    parser.add_argument("--results", type=Path, default=RESULTS_DIR, help="where the table goes")
    parser.add_argument(
        "--table-only", action="store_true", help="write the table of the runs so far"
    )
    return parser.parse_args(argv)


def main(argv: Sequence[str] | None = None) -> None:
    args = parse_args(argv)
    if not args.table_only:
        oracle_rows(args.out, args.oracle_seeds)
        for method in args.methods:
            for detector in DETECTORS:
                run_dir = args.out / f"{method.replace('-', '_')}_{detector}"
                run_rounds(run_dir, method, detector, args.rounds, args.workers, args.fit_cache)
    placed: dict = {}
    rows, paired = [], []
    for method in args.methods:
        run_dirs = {d: args.out / f"{method.replace('-', '_')}_{d}" for d in DETECTORS}
        for detector, run_dir in run_dirs.items():
            if (run_dir / "rounds.jsonl").exists():
                rows += rounds_rows(run_dir, detector, placed)
        if all((d / "rounds.jsonl").exists() for d in run_dirs.values()):
            paired += paired_rows(run_dirs, method)
    # The command that makes the runs and the tables (`--table-only` only remakes the tables).
    command = invoked_command().replace(" --table-only", "")
    oracle_path = args.out / "oracle_rows.json"
    if oracle_path.exists():
        write_results(
            "low_objects_oracle",
            json.loads(oracle_path.read_text()),
            "Low objects: the oracle on isolated objects",
            out_dir=args.results,
            notes=ORACLE_NOTES,
            command=command,
        )
    write_results(
        "low_objects",
        rows,
        "Low objects: rounds of the low set mixed into the test set",
        out_dir=args.results,
        notes=ROUNDS_NOTES,
        command=command,
    )
    write_results(
        "low_objects_paired",
        paired,
        "Low objects: the shipped detector against the former, paired by seed",
        out_dir=args.results,
        notes=PAIRED_NOTES,
        command=command,
    )


ORACLE_NOTES = (
    "The oracle (`rgbgrasp_env.oracle_grasps`: the true mesh and pose, straight down) on one\n"
    "object per seed, diffuse, packed placement, the real Franka hand; `table_clearance_m`: how\n"
    "high above the table its fingertips stay (6 mm until 2026-12-25, 3 mm now, the detector's).\n"
)
PAIRED_NOTES = (
    "`*_difference`: the rate with the detector as it ships (`plan_on_pads=True`) less the rate\n"
    "with the former one, over the rounds both played on the same seeds; `*_ci95`: the 95 %\n"
    "interval of the paired ratio difference (`rgbgrasp_env.protocol.statistics`); significant\n"
    "where it excludes 0.\n"
)
ROUNDS_NOTES = (
    "`detector`: `pads`, the antipodal detector as it ships (`plan_on_pads=True`); `former`, as\n"
    "it was before (`plan_on_pads=False`). `low_*`: the low set's objects alone (placed, removed,\n"
    "declutter rate). A method's two detectors play the same seeds, so they start from the same\n"
    "scenes. SR = successful grasps / executed grasps, DR = objects removed / objects placed;\n"
    "`*_ci95` with the rounds as the units (`rgbgrasp_env.protocol.statistics.ratio_ci95`).\n"
)


if __name__ == "__main__":
    main()
