"""Why grasps failed: the logged grasps of clutter-removal runs replayed in their seeded scenes
and set against the true object surfaces.

    python -m benchmarks.clutter_removal_failures benchmarks/results/runs/approach_nerf \\
        benchmarks/results/runs/approach_rgbd --out runs/failures --workers 2

Every executed grasp of a committed round is executed again (`benchmarks.demo_round`'s replay:
the seeded scene and the logged grasps, no reconstruction), and in the state the agent decided
in, points sampled on the visual surfaces of the objects still present are tested against the
hand at the grasp (`SIMULATED_PANDA_HAND`, metres, world frame):

- the grasp's `target` is the object with the most true surface between the fingers (the box
  they sweep as they close: fingertips to casing, across the finger width, the opening long);
- `hand_hits_object`: true surface lies more than `PENETRATION_M` inside a finger or the
  casing, at the grasp or on the straight way in from the transit pose
  (`GraspExecutionConfig.transit_distance` behind it): the cloud the grasp was detected on
  missed or misplaced geometry that the hand then met;
- else `closes_on_nothing`: no true surface lies between the fingers, so the cloud showed a
  surface where there is none (a floater, or a surface at the wrong depth);
- else `object_between_fingers`: an object between the fingers on a clear path, and the grasp
  failed anyway (how it held, slipped, or pushed; or the collision geometry, the visual mesh's
  convex decomposition, reaches beyond the visual surface).

By default only the scenes every selected method played in a scene / materials / trajectory
are used, so that the methods' rows compare the same scenes (`--all-rounds` takes them all).
The diagnoses go to `<out>/grasp_diagnoses.jsonl` as rounds finish, one line per round (its
key and the records of its attempts), so a crash can tear only a whole round, which a rerun
replays again; the rounds already there it skips. The summary, one row per cell, goes to
`<results>/<name>.{json,md}` (by default `benchmarks/results/clutter_removal_failures`):
failures by kind as fractions of the cell's executed grasps, and the success rate by the
target's material. Replays that end otherwise
than logged (poses are logged rounded to 1e-6) are cut at the first such step and counted.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import sys
from collections.abc import Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from benchmarks.clutter_removal import BenchmarkConfig, load_config, rewrite_jsonl
from benchmarks.clutter_removal_report import RoundKey, load_runs, read_jsonl, round_key
from benchmarks.results_file import RESULTS_DIR, write_results
from rgbgrasp_agent.grasping import SIMULATED_PANDA_HAND, HandGeometry
from rgbgrasp_agent.grasping.collision import points_in_hand
from rgbgrasp_agent.grasping.grasp import Grasp, pose_from_position_quaternion
from rgbgrasp_env.grasp_execution import GraspExecutionConfig
from rgbgrasp_env.materials import MATERIAL_KINDS
from rgbgrasp_env.oracle_grasps import object_surface_points

SURFACE_SAMPLES = 5000
"""Points sampled on each object's visual surface (a few millimetres apart on these objects)."""
PENETRATION_M = 0.003
"""How deep true surface must lie inside the hand to count as a hit (sampling, and contact
that the simulator resolves without stopping the hand, stay below it)."""
KINDS = ("hand_hits_object", "closes_on_nothing", "object_between_fingers")
"""What the true geometry says of a grasp, in the order they are tested."""


@dataclass(frozen=True)
class TrueSurface:
    """Sampled visual surface of one object present in the scene, world frame (metres)."""

    name: str
    material: str
    points: np.ndarray


@dataclass(frozen=True)
class GraspDiagnosis:
    """What the true surfaces say of one executed grasp."""

    target: str | None
    """Object with the most true surface between the fingers; None when there is none."""
    target_material: str | None
    points_between_fingers: int
    """True surface points of the target between the fingers."""
    hand_hits: tuple[str, ...]
    """Objects with true surface deeper than `PENETRATION_M` inside a finger or the casing, at
    the grasp or on its way in."""
    kind: str
    """One of `KINDS`."""


def closing_region_mask(points: np.ndarray, grasp: Grasp, hand: HandGeometry) -> np.ndarray:
    """Mask of the (N, 3) world points in the box the fingers sweep as they close: across
    +-finger_width / 2 (TCP x), +-width / 2 (TCP y, the closing axis), from the casing's front
    face to the fingertips (TCP z)."""
    local = (np.asarray(points, dtype=float) - grasp.position) @ grasp.rotation
    half = 0.5 * grasp.width
    return (
        (np.abs(local[:, 0]) <= 0.5 * hand.finger_width)
        & (np.abs(local[:, 1]) <= half)
        & (local[:, 2] >= hand.palm_z)
        & (local[:, 2] <= hand.tip_z)
    )


def diagnose_grasp(
    surfaces: Sequence[TrueSurface], grasp: Grasp, hand: HandGeometry, sweep: float
) -> GraspDiagnosis:
    """Set a grasp against the true surfaces of the objects present; `sweep` (m) is how far
    behind the grasp the hand's straight way in starts."""
    between = [int(closing_region_mask(s.points, grasp, hand).sum()) for s in surfaces]
    hits = tuple(
        s.name
        for s in surfaces
        if points_in_hand(s.points, grasp, hand, sweep, margin=-PENETRATION_M).any()
    )
    best = int(np.argmax(between)) if between else -1
    if best < 0 or between[best] == 0:
        target, material, count = None, None, 0
    else:
        target, material, count = surfaces[best].name, surfaces[best].material, between[best]
    if hits:
        kind = "hand_hits_object"
    else:
        kind = "closes_on_nothing" if target is None else "object_between_fingers"
    return GraspDiagnosis(target, material, count, hits, kind)


def true_surfaces(world, samples: int = SURFACE_SAMPLES) -> list[TrueSurface]:
    """The sampled surfaces of the objects present in a `rgbgrasp_env.scene.World`."""
    return [
        TrueSurface(
            world.objects[i].mesh.name,
            world.objects[i].material.kind,
            object_surface_points(world, i, samples),
        )
        for i in np.flatnonzero(world.present)
    ]


def diagnose_round(
    config: BenchmarkConfig, lines: list[dict], hand: HandGeometry = SIMULATED_PANDA_HAND
) -> list[dict]:
    """Replay one round's attempt lines (attempts 0..n-1 in order) and diagnose each executed
    grasp; one record per attempt replayed: the line's cell, round, attempt, outcome and
    reason, `replayed_as_logged`, and for a grasp the `GraspDiagnosis` fields."""
    from benchmarks.demo_round import replay_round

    sweep = GraspExecutionConfig().transit_distance
    diagnoses: dict[int, GraspDiagnosis] = {}

    def diagnose(env, line: dict) -> None:
        if line["grasp_pose"] is None:
            return
        pose = np.asarray(line["grasp_pose"], dtype=float)
        grasp = Grasp(pose_from_position_quaternion(pose[:3], pose[3:]), line["width"], 0.0)
        diagnoses[line["attempt"]] = diagnose_grasp(true_surfaces(env.world), grasp, hand, sweep)

    steps = replay_round(config, lines, before_step=diagnose)
    records = []
    for line, step in zip(lines, steps, strict=False):  # a replay that diverged ends early
        record = {
            k: line[k]
            for k in ("method", "scene", "materials", "trajectory", "round", "seed", "attempt")
        }
        record.update(
            outcome=line["outcome"],
            failure_reason=line["failure_reason"],
            replayed_as_logged=step["matches"],
        )
        if line["attempt"] in diagnoses:
            d = asdict(diagnoses[line["attempt"]])
            d["hand_hits"] = list(d["hand_hits"])
            record.update(d)
        records.append(record)
    return records


def rounds_to_diagnose(
    run_dirs: Iterable[Path], methods: Sequence[str] | None, common_scenes: bool
) -> list[tuple[Path, RoundKey, list[dict]]]:
    """(run dir, round, its attempt lines in order) of the committed rounds to replay."""
    chosen: list[tuple[Path, RoundKey, list[dict]]] = []
    seen: set[RoundKey] = set()
    for run_dir in run_dirs:
        _, attempts = load_runs([run_dir])
        by_round: dict[RoundKey, list[dict]] = {}
        for a in attempts:
            if methods is None or a["method"] in methods:
                by_round.setdefault(round_key(a), []).append(a)
        for key, lines in sorted(by_round.items()):
            if key not in seen:
                seen.add(key)
                chosen.append((Path(run_dir), key, sorted(lines, key=lambda a: a["attempt"])))
    if not common_scenes:
        return chosen
    seeds: dict[tuple[str, str, str], dict[str, set[int]]] = {}
    for _, key, lines in chosen:
        method, scene, materials, trajectory, _ = key
        seeds.setdefault((scene, materials, trajectory), {}).setdefault(method, set()).add(
            lines[0]["seed"]
        )
    common = {cell: set.intersection(*by_method.values()) for cell, by_method in seeds.items()}
    return [c for c in chosen if c[2][0]["seed"] in common[c[1][1:4]]]


def _diagnose_task(run_dir: Path, lines: list[dict]) -> list[dict]:
    return diagnose_round(load_config(run_dir), lines)


def diagnose_runs(
    run_dirs: Sequence[Path],
    out_dir: Path,
    methods: Sequence[str] | None = None,
    common_scenes: bool = True,
    workers: int = 1,
) -> list[dict]:
    """Diagnose the chosen rounds into `out_dir/grasp_diagnoses.jsonl`, a line per round as it
    finishes (rounds already there are skipped); all attempt records of the chosen rounds."""
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / "grasp_diagnoses.jsonl"
    chosen = rounds_to_diagnose(run_dirs, methods, common_scenes)
    diagnosed = read_jsonl(path)
    rewrite_jsonl(path, diagnosed)  # drops a line a crash tore, before anything is appended
    done = {round_key(line) for line in diagnosed}
    todo = [(d, key, lines) for d, key, lines in chosen if key not in done]
    print(f"{len(chosen)} rounds to diagnose, {len(chosen) - len(todo)} already in {path}")
    with path.open("a") as log:
        results = _map(todo, workers)
        for count, ((_, key, _), records) in enumerate(results, start=1):
            fields = ("method", "scene", "materials", "trajectory", "round")
            labels = dict(zip(fields, key, strict=True))
            log.write(json.dumps({**labels, "attempts": records}) + "\n")
            log.flush()
            failures = sum(r["outcome"] == "failure" for r in records)
            print(f"[{count}/{len(todo)}] {' / '.join(map(str, key))}: {failures} failures")
    keys = {key for _, key, _ in chosen}
    return [r for line in read_jsonl(path) if round_key(line) in keys for r in line["attempts"]]


def _map(todo: list, workers: int):
    """(task, records) per task, in the order they finish."""
    if workers <= 1:
        for task in todo:
            yield task, _diagnose_task(task[0], task[2])
        return
    context = mp.get_context("spawn")  # MuJoCo's renderers do not survive a fork
    with ProcessPoolExecutor(workers, mp_context=context) as pool:
        futures = {pool.submit(_diagnose_task, t[0], t[2]): t for t in todo}
        for future in as_completed(futures):
            yield futures[future], future.result()


def summarize_diagnoses(records: Sequence[dict]) -> list[dict]:
    """One row per cell: executed grasps, failures by kind (fractions of the executed grasps),
    and successes / grasps by the target's material."""
    cells: dict[tuple[str, str, str, str], list[dict]] = {}
    for r in records:
        cells.setdefault((r["method"], r["scene"], r["materials"], r["trajectory"]), []).append(r)
    rows = []
    for (method, scene, materials, trajectory), cell in sorted(cells.items()):
        grasps = [r for r in cell if "kind" in r]
        failed = [g for g in grasps if g["outcome"] == "failure"]
        row = {
            "method": method,
            "scene": scene,
            "materials": materials,
            "trajectory": trajectory,
            "rounds": len({r["round"] for r in cell}),
            "grasps": len(grasps),
            "success_rate": _fraction(len(grasps) - len(failed), len(grasps)),
        }
        for kind in KINDS:
            row[f"failed_{kind}"] = _fraction(sum(g["kind"] == kind for g in failed), len(grasps))
        for material in MATERIAL_KINDS:
            aimed = [g for g in grasps if g["target_material"] == material]
            row[f"{material}_grasps"] = len(aimed)
            row[f"{material}_success_rate"] = _fraction(
                sum(g["outcome"] == "success" for g in aimed), len(aimed)
            )
        row["replays_cut"] = sum(not r["replayed_as_logged"] for r in cell)
        rows.append(row)
    return rows


def _fraction(part: int, whole: int) -> float | None:
    return round(part / whole, 4) if whole else None


NOTES = (
    "Per cell, over the scenes every method listed played: `grasps` executed grasps, their "
    "`success_rate`; `failed_<kind>`: failed grasps of each kind as a fraction of the executed "
    "grasps (the three add up to 1 - success_rate): `hand_hits_object` (true surface more "
    f"than {PENETRATION_M * 1000:g} mm inside a finger or the casing at the grasp or on its "
    "way in: the cloud missed or misplaced it), `closes_on_nothing` (else, no true surface "
    "between the fingers: the cloud showed one there), `object_between_fingers` (a clear path "
    "and an object between the fingers, failed anyway); `<material>_grasps` / "
    "`<material>_success_rate`: grasps whose target (the object with most true surface "
    "between the fingers) has that material, and how many of them succeeded; `replays_cut`: "
    "replayed steps that ended otherwise than logged (the replay of that round stops there). "
    "See `benchmarks/clutter_removal_failures.py`."
)


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dirs", type=Path, nargs="+")
    parser.add_argument("--methods", nargs="+", help="only these methods (default: all)")
    parser.add_argument("--all-rounds", action="store_true", help="not only the common scenes")
    parser.add_argument("--out", type=Path, default=Path("runs/failures"))
    parser.add_argument("--results", type=Path, default=RESULTS_DIR)
    parser.add_argument("--name", default="clutter_removal_failures")
    parser.add_argument("--workers", type=int, default=1)
    args = parser.parse_args(argv)
    for run_dir in args.run_dirs:
        if not (run_dir / "config.json").is_file():
            sys.exit(f"{run_dir} is not a benchmark run directory (no config.json)")
    records = diagnose_runs(
        args.run_dirs, args.out, args.methods, not args.all_rounds, args.workers
    )
    rows = summarize_diagnoses(records)
    path = write_results(args.name, rows, "Clutter removal: why grasps failed", args.results, NOTES)
    print(path.with_suffix(".md").read_text())


if __name__ == "__main__":
    main()
