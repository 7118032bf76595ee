"""The lines of a run directory: one per decision (`attempts.jsonl`), one per finished round
(`rounds.jsonl`); how they are built from a played round, keyed, and read back.

An attempt line: method, scene, materials, trajectory, round, seed, attempt, grasp_pose (TCP
xyz m + quaternion wxyz, world, rounded to 1e-6), width (m), score, num_points, num_grasps,
outcome ("success" | "failure" | "no_grasp"), failure_reason (the policy's no-grasp reason, else
the environment's), grasped_object, depth_rmse_m, timing (seconds per stage: the policy's, then
the environment's). A round line: the key fields and seed, objects, removed, attempts,
successes, end, depth_rmse_m, wall_s, machine, then what names the policy (`policy`,
`detector`, `reconstructor`), the trajectory's `view_range_deg` and, for a trajectory file,
`trajectory_file`.
"""

from __future__ import annotations

import functools
import json
import os
import platform
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from rgbgrasp_env.protocol.round_loop import RoundResult, Step
from rgbgrasp_task.grasp import parse_action

RoundKey = tuple[str, str, str, str, int]
"""(method, scene, materials, trajectory, round index)."""
KEY_FIELDS = ("method", "scene", "materials", "trajectory", "round")
TIMING_KEYS = ("timing", "wall_s", "machine")
"""Fields of the logs that vary from run to run (times, and the machine that measured them);
everything else is reproducible."""


def round_key(record: Mapping[str, Any]) -> RoundKey:
    """The round a log line belongs to."""
    return (
        record["method"],
        record["scene"],
        record["materials"],
        record["trajectory"],
        int(record["round"]),
    )


def key_labels(key: RoundKey) -> dict[str, Any]:
    """The key fields of a line, in order."""
    return dict(zip(KEY_FIELDS, key, strict=True))


@functools.cache
def machine_description() -> str:
    """CPU, core count and system of this machine, e.g. 'AMD EPYC (family 26, model 2), 2
    cores, Linux' (`cpu_name`)."""
    try:
        cpuinfo = Path("/proc/cpuinfo").read_text()
    except OSError:
        cpuinfo = ""
    name = cpu_name(cpuinfo, platform.processor() or platform.machine())
    return f"{name}, {os.cpu_count()} cores, {platform.system()}"


def cpu_name(cpuinfo: str, fallback: str) -> str:
    """The first processor's model name in `cpuinfo` (/proc/cpuinfo's text; `fallback` without
    one), with its family and model numbers where given: a virtual machine's name may say only
    'AMD EPYC', which two hosts more than twice apart in speed shared here."""
    fields: dict[str, str] = {}
    for line in cpuinfo.splitlines():
        key, sep, value = line.partition(":")
        if sep:
            fields.setdefault(key.strip(), value.strip())
        elif fields:
            break  # the first processor's block is enough
    name = fields.get("model name", fallback)
    if "cpu family" in fields and "model" in fields:
        name += f" (family {fields['cpu family']}, model {fields['model']})"
    return name


def moved_objects_line(moved: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """The record of the other objects an attempt moved (the env's `grasp_moved_objects`):
    name, distance (m), rotation (degrees), whether it left the workspace."""
    return [
        {
            "name": m["name"],
            "distance_m": round(m["distance_m"], 6),
            "rotation_deg": round(m["rotation_deg"], 3),
            "lost": bool(m["lost"]),
        }
        for m in moved
    ]


def attempt_line(key: RoundKey, seed: int, attempt: int, step: Step) -> dict[str, Any]:
    """The attempts.jsonl line of one step of a round."""
    decision, info = step.decision, step.info
    pose, width, no_grasp = parse_action(decision.action)
    return {
        **key_labels(key),
        "seed": seed,
        "attempt": attempt,
        "grasp_pose": None if no_grasp else np.round(pose, 6).tolist(),
        "width": None if no_grasp else round(width, 6),
        "score": None if no_grasp or decision.score is None else round(float(decision.score), 6),
        "num_points": decision.num_points,
        "num_grasps": decision.num_grasps,
        "outcome": info["outcome"],
        "failure_reason": decision.no_grasp_reason or info.get("failure_reason", ""),
        "grasped_object": info.get("grasped_object"),
        # for how much a failed grasp disturbs the next state
        "moved_objects": moved_objects_line(info.get("grasp_moved_objects", [])),
        "depth_rmse_m": None if step.depth_rmse_m is None else round(step.depth_rmse_m, 6),
        "timing": {**decision.timing, **info.get("timing", {})},
    }


def attempt_lines(key: RoundKey, result: RoundResult) -> list[dict[str, Any]]:
    """The attempts.jsonl lines of a played round, in order."""
    return [attempt_line(key, result.seed, k, step) for k, step in enumerate(result.steps)]


def round_line(
    key: RoundKey,
    result: RoundResult,
    labels: Mapping[str, Any],
    trajectory_file: str | None = None,
) -> dict[str, Any]:
    """The rounds.jsonl line of a played round; `labels` name the policy
    (`PolicySpec.round_labels`)."""
    rmse = result.depth_rmse_m
    line = {
        **key_labels(key),
        "seed": result.seed,
        "objects": result.objects,
        "removed": result.removed,
        "attempts": result.attempts,
        "successes": result.successes,
        "end": result.end,
        "depth_rmse_m": None if rmse is None else round(rmse, 6),
        "wall_s": round(result.wall_s, 3),
        "machine": machine_description(),
    }
    clash = set(labels) & set(line)
    if clash:
        raise ValueError(f"policy labels {sorted(clash)} would overwrite record fields")
    line.update(labels)
    view_range = result.view_range_deg
    line["view_range_deg"] = None if view_range is None else round(view_range, 4)
    if trajectory_file is not None:
        line["trajectory_file"] = trajectory_file
    return line


def read_jsonl(path: Path) -> list[dict]:
    """The complete lines of a JSON-lines file; a line torn by a crash mid-write is skipped."""
    if not Path(path).exists():
        return []
    out = []
    for line in Path(path).read_text().splitlines():
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError:
            continue  # a line torn by a crash; its round is not committed
    return out


def rewrite_jsonl(path: Path, records: Iterable[dict]) -> None:
    """Replace a JSON-lines file, atomically, by `records` (a line each)."""
    path = Path(path)
    tmp = path.with_suffix(".tmp")
    with open(tmp, "w") as f:
        for r in records:
            f.write(json.dumps(r) + "\n")
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def reopen_jsonl(path: Path) -> list[dict]:
    """The complete lines of a JSON-lines log about to be appended to. The file is rewritten
    without any line a crash tore, so the next append starts a line of its own; its folder is
    made if missing."""
    path = Path(path)
    lines = read_jsonl(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    rewrite_jsonl(path, lines)
    return lines


def contributed_rounds(run_dirs: Iterable[Path]) -> list[tuple[Path, list[dict]]]:
    """Per directory of `run_dirs`, in order, the committed round lines it gives when they are
    pooled: each round once, the first directory that has it wins."""
    out = []
    seen: set[RoundKey] = set()
    for run_dir in run_dirs:
        new = []
        for r in read_jsonl(Path(run_dir) / "rounds.jsonl"):
            if round_key(r) not in seen:
                seen.add(round_key(r))
                new.append(r)
        out.append((Path(run_dir), new))
    return out


def load_runs(run_dirs: Iterable[Path]) -> tuple[list[dict], list[dict]]:
    """(round lines, attempt lines) of the committed rounds of `run_dirs`, each round once (the
    first directory that has it wins); an attempt counts only if its round line was written."""
    rounds: list[dict] = []
    attempts: list[dict] = []
    for run_dir, new in contributed_rounds(run_dirs):
        keys = {round_key(r) for r in new}
        rounds += new
        attempts += [a for a in read_jsonl(run_dir / "attempts.jsonl") if round_key(a) in keys]
    return rounds, attempts


class MissingRoundError(LookupError):
    """The run directory has no committed round of that key."""


def load_round(run_dir: Path, key: RoundKey) -> tuple[dict, list[dict]]:
    """(round line, attempt lines in order) of one committed round of a run directory;
    `MissingRoundError` naming what the run has when it lacks the round."""
    run_dir = Path(run_dir)
    rounds, attempts = load_runs([run_dir])
    line = next((r for r in rounds if round_key(r) == key), None)
    if line is None:
        cells = sorted({round_key(r)[:4] for r in rounds})
        same_cell = sorted(round_key(r)[4] for r in rounds if round_key(r)[:4] == key[:4])
        method, scene, materials, trajectory, index = key
        where = (
            f"its rounds of that cell are {_ranges(same_cell)}"
            if same_cell
            else ("its cells are " + ", ".join(" / ".join(c) for c in cells))
            if cells
            else "it has no committed rounds"
        )
        raise MissingRoundError(
            f"{run_dir} has no committed round {index} of {method} / {scene} / {materials} / "
            f"{trajectory}; {where}"
        )
    lines = sorted((a for a in attempts if round_key(a) == key), key=lambda a: a["attempt"])
    if [a["attempt"] for a in lines] != list(range(len(lines))):
        raise ValueError(f"{run_dir}: the attempts of round {key} are not 0..n-1 once each")
    return line, lines


def _ranges(values: list[int]) -> str:
    """'0-4, 7' for [0, 1, 2, 3, 4, 7]."""
    parts: list[str] = []
    for v in values:
        if parts and v == int(parts[-1].split("-")[-1]) + 1:
            parts[-1] = f"{parts[-1].split('-')[0]}-{v}"
        else:
            parts.append(str(v))
    return ", ".join(parts)
