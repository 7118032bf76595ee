"""Why grasps failed: logged grasps replayed in their seeded scenes (`replay`) and set against
the true object surfaces in the state the policy decided in.

Points sampled on the visual surfaces of the objects still present are tested against the hand
at the grasp (the hand of the run's fingers, `env.unwrapped.hand`, metres, world frame):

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

`diagnose_runs` writes `<out>/grasp_diagnoses.jsonl` as rounds finish, one line per round (its
key and the records of its attempts), so a crash can tear only a whole round, which a rerun
replays again; the rounds already there it skips.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rgbgrasp_env.grasp_execution import GraspExecutionConfig
from rgbgrasp_env.materials import MATERIAL_KINDS
from rgbgrasp_env.oracle_grasps import object_surface_points
from rgbgrasp_env.protocol.config import ProtocolConfig, load_config
from rgbgrasp_env.protocol.executors import run_tasks
from rgbgrasp_env.protocol.records import (
    KEY_FIELDS,
    RoundKey,
    load_runs,
    read_jsonl,
    reopen_jsonl,
    round_key,
)
from rgbgrasp_env.protocol.replay import replay_round
from rgbgrasp_env.protocol.runner import make_env
from rgbgrasp_task.grasp import Grasp
from rgbgrasp_task.hand import HandGeometry
from rgbgrasp_task.hand_collision import closing_region_mask, points_in_hand
from rgbgrasp_task.rotations import pose_from_position_quaternion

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


def true_surfaces(world: Any, samples: int = SURFACE_SAMPLES) -> list[TrueSurface]:
    """The sampled surfaces of the objects present in a `rgbgrasp_env.scene.World`."""
    return [
        TrueSurface(
            world.objects[i].mesh.name,
            world.objects[i].material.kind,
            object_surface_points(world, i, samples),
        )
        for i in np.flatnonzero(world.present)
    ]


def logged_grasp(line: dict) -> Grasp | None:
    """The grasp of a logged attempt line (None for "no grasp")."""
    if line["grasp_pose"] is None:
        return None
    pose = np.asarray(line["grasp_pose"], dtype=float)
    return Grasp(pose_from_position_quaternion(pose[:3], pose[3:]), line["width"], 0.0)


class _Diagnose:
    """Observer of a replay: diagnoses each logged grasp in the state it was decided in."""

    def __init__(self, env: Any, lines: list[dict], hand: HandGeometry) -> None:
        self.env, self.lines, self.hand = env, lines, hand
        self.sweep = GraspExecutionConfig().transit_distance
        self.step, self.diagnoses = 0, {}

    def before_step(self, obs: Any, info: Any, decision: Any) -> None:
        line = self.lines[self.step]
        self.step += 1
        grasp = logged_grasp(line)
        if grasp is not None:
            surfaces = true_surfaces(self.env.unwrapped.world)
            self.diagnoses[line["attempt"]] = diagnose_grasp(surfaces, grasp, self.hand, self.sweep)


def diagnose_round(
    config: ProtocolConfig, lines: list[dict], hand: HandGeometry | None = None
) -> list[dict]:
    """Replay one round's attempt lines (attempts 0..n-1 in order) and diagnose each executed
    grasp against `hand` (None: the hand of the run's fingers, which executed the grasps); one
    record per attempt replayed: the line's cell, round, attempt, outcome and reason,
    `replayed_as_logged`, and for a grasp the `GraspDiagnosis` fields."""
    first = lines[0]
    env = make_env(config, first["scene"], first["materials"], first["trajectory"])
    try:
        observer = _Diagnose(env, lines, env.unwrapped.hand if hand is None else hand)
        steps = replay_round(env, lines, observer=observer).steps
    finally:
        env.close()
    records = []
    for line, step in zip(lines, steps, strict=False):  # a replay that diverged ends early
        record = {k: line[k] for k in (*KEY_FIELDS, "seed", "attempt")}
        record.update(
            outcome=line["outcome"],
            failure_reason=line["failure_reason"],
            replayed_as_logged=step["matches"],
        )
        if line["attempt"] in observer.diagnoses:
            d = asdict(observer.diagnoses[line["attempt"]])
            d["hand_hits"] = list(d["hand_hits"])
            record.update(d)
        records.append(record)
    return records


def rounds_to_diagnose(
    run_dirs: Iterable[Path], methods: Sequence[str] | None, common_scenes: bool
) -> list[tuple[Path, RoundKey, list[dict]]]:
    """(run dir, round, its attempt lines in order) of the committed rounds to replay; with
    `common_scenes`, only the scenes every chosen method played in a scene / materials /
    trajectory, so that the methods' rows compare the same scenes."""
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


class _DiagnosisWorker:
    """Executor worker: diagnoses (run dir, key, lines) tasks."""

    def __call__(self) -> _DiagnosisWorker:
        return self

    def run(self, task: tuple[str, RoundKey, list[dict]], emit: Any) -> list[dict]:
        run_dir, _, lines = task
        return diagnose_round(load_config(run_dir), lines)

    def close(self) -> None:
        pass


class _DiagnosisLog:
    """Appends a line per diagnosed round as it finishes."""

    def __init__(self, log: Any, total: int) -> None:
        self.log, self.total, self.count, self.errors = log, total, 0, []

    def on_event(self, kind: str, payload: Any) -> None:
        pass

    def on_done(self, task: tuple, records: list[dict]) -> None:
        _, key, _ = task
        self.count += 1
        line = {**dict(zip(KEY_FIELDS, key, strict=True)), "attempts": records}
        self.log.write(json.dumps(line) + "\n")
        self.log.flush()
        failures = sum(r["outcome"] == "failure" for r in records)
        print(f"[{self.count}/{self.total}] {' / '.join(map(str, key))}: {failures} failures")

    def on_error(self, task: tuple, traceback: str) -> None:
        self.errors.append(task[1])
        print(f"round {list(task[1])} failed:\n{traceback}", file=sys.stderr)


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
    diagnosed = reopen_jsonl(path)
    done = {round_key(line) for line in diagnosed}
    todo = [(str(d), key, lines) for d, key, lines in chosen if key not in done]
    print(f"{len(chosen)} rounds to diagnose, {len(chosen) - len(todo)} already in {path}")
    with path.open("a") as log:
        handler = _DiagnosisLog(log, len(todo))
        run_tasks(_DiagnosisWorker(), todo, handler, workers=workers)
    if handler.errors:
        raise RuntimeError(f"{len(handler.errors)} rounds failed to replay: {handler.errors}")
    keys = {key for _, key, _ in chosen}
    return [r for line in read_jsonl(path) if round_key(line) in keys for r in line["attempts"]]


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
