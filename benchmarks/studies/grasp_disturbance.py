"""How far each grasp attempt moves the other objects, per method, on the frozen states of the
decision-level benchmark; and how hard the states each method's rounds lead to are for the
ground-truth-depth method.

    python -m benchmarks.studies.grasp_disturbance
    python -m benchmarks.studies.grasp_disturbance --variants gt-depth --limit 10 --out /tmp/gd

Disturbance (simulated). For every logged decision of the chosen `--variants` in the decision
benchmark's `decisions.jsonl` (`benchmarks.decision_benchmark`), the decision's frozen state is
restored (`decision_states.restore`, in an environment built with that run directory's own
`config.json` settings: same objects, views, image size, robot and fingers) and its logged grasp
is executed again (`replay.logged_action`; no policy, no reconstruction). The environment
reports in `info["grasp_moved_objects"]` the objects, other than the lifted one, whose pose
changed by more than `CAPTURE_MOVE_TOLERANCE` (2 mm or 2 degrees) over the attempt, measured
after the scene settled, and whether each left the workspace ("lost"). A replay whose outcome,
failure reason or grasped object differs from the logged one (`replay.compared`) is a mismatch:
it is kept in the log but left out of the figures, and counted per row (`mismatches`).
"No grasp" decisions execute nothing and are not replayed.

Each replay is one line of `<--out>/grasp_disturbance_replays.jsonl`, written as it finishes; a
rerun skips the (variant, state, logged grasp) replays already there, so a crash loses nothing
and repeats nothing (a line torn by a crash is dropped and redone).

Hardness (from the logged records, no simulation). The gt-depth variant's success rate on the
states by the state's `source_method` (whose logged round led there) and by decision: "first"
(attempt 0: a seed's initial scene, the same whoever plays it, so the source is nominal there),
"later" (attempt >= 1) and "all", with Wilson's 95 % interval (`statistics.proportion_ci95`,
the states independent).

Both tables go to `<--out>/grasp_disturbance.{json,md}`, one file, each row tagged by its
`table` field ("disturbance" or "hardness"). Disturbance rows, per (variant, logged outcome
success | failure, scene, materials) and per (variant, outcome) over all cells ("all"):
`attempts` (replays that matched), `moved_share` (fraction of attempts that moved at least one
other object by more than `MOVED_M` = 1 cm) with its Wilson 95 % interval, `moved_mean`
(mean number of other objects moved more than 1 cm), `max_displacement_mean_m` /
`max_displacement_max_m` (mean and max over attempts of the largest displacement of another
object, metres; an attempt that moved none beyond the 2 mm / 2 degree tolerance counts 0),
`lost_share` (fraction of attempts that knocked another object out of the workspace),
`mismatches` (replays of the group left out), `replay_s` (mean seconds per replay: restore,
grasp, settle and the environment's capture after the step).
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from benchmarks.decision.replays import (
    read_records,
    records_config,
    replay_all,
    replay_study_parser,
)
from benchmarks.results_file import write_results
from rgbgrasp_env.protocol.decision_states import ALL, DecisionState, in_cell, read_states, restore
from rgbgrasp_env.protocol.records import machine_description, moved_objects_line
from rgbgrasp_env.protocol.replay import compared, logged_action
from rgbgrasp_env.protocol.statistics import proportion_ci95, round4, round_interval

NAME = "grasp_disturbance"
REPLAYS_FILE = f"{NAME}_replays.jsonl"
VARIANTS = ("gt-depth", "rgbd-fused", "rgbgrasp")
REFERENCE = "gt-depth"
"""The variant whose success measures how hard a state is."""
MOVED_M = 0.01
"""An other object counts as moved when it moved more than this (metres)."""
OUTCOMES = ("success", "failure")
DECISIONS = ("first", "later", ALL)


# -- replaying -------------------------------------------------------------------------------------


def replay_record(env: Any, state: DecisionState, record: Mapping[str, Any]) -> dict:
    """Restore `state` in `env`, execute the record's logged grasp, and return the replay line:
    the record's labels, the replayed outcome, whether it matches the logged one, and the other
    objects the attempt moved (`info["grasp_moved_objects"]`)."""
    start = time.perf_counter()
    restore(env, state)
    _, _, _, _, info = env.step(logged_action(record))
    logged, replayed = compared(record, info)
    moved = moved_objects_line(info["grasp_moved_objects"])
    return {
        **{k: record[k] for k in ("variant", "state", "scene", "materials", "grasp_pose")},
        "attempt": state.attempt,
        "source_method": state.source_method,
        "logged": logged,
        "replayed": replayed,
        "matches": logged == replayed,
        "moved": moved,
        "wall_s": round(time.perf_counter() - start, 3),
        "machine": machine_description(),
    }


def progress_line(count: int, total: int, line: Mapping[str, Any]) -> str:
    far = [m["distance_m"] for m in line["moved"]]
    same = "" if line["matches"] else f" (MISMATCH: replayed {line['replayed']['outcome']})"
    return (
        f"[{count}/{total}] {line['variant']} {line['state']}: {line['logged']['outcome']}{same}, "
        f"{sum(d > MOVED_M for d in far)} moved > {MOVED_M:g} m, largest "
        f"{max(far, default=0.0):.3f} m, {line['wall_s']:.1f} s"
    )


# -- the tables ------------------------------------------------------------------------------------


def _cells(lines: Iterable[Mapping[str, Any]]) -> list[tuple[str, str]]:
    return [*dict.fromkeys((x["scene"], x["materials"]) for x in lines), (ALL, ALL)]


def displacements(line: Mapping[str, Any]) -> list[float]:
    """Metres each reported other object moved in a replay."""
    return [m["distance_m"] for m in line["moved"]]


def disturbance_row(lines: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """The figures of a group of replay lines (their mismatches left out, counted)."""
    kept = [x for x in lines if x["matches"]]
    n = len(kept)
    moved = [sum(d > MOVED_M for d in displacements(x)) for x in kept]
    largest = [max(displacements(x), default=0.0) for x in kept]
    lost = sum(any(m["lost"] for m in x["moved"]) for x in kept)
    moved_any = sum(k > 0 for k in moved)
    return {
        "attempts": n,
        "moved_share": round4(moved_any / n) if n else None,
        "moved_share_ci95": round_interval(proportion_ci95(moved_any, n)),
        "moved_mean": round4(sum(moved) / n) if n else None,
        "max_displacement_mean_m": round(sum(largest) / n, 4) if n else None,
        "max_displacement_max_m": round(max(largest), 4) if n else None,
        "lost_share": round4(lost / n) if n else None,
        "mismatches": len(lines) - n,
        "replay_s": round(sum(x["wall_s"] for x in lines) / len(lines), 2),
    }


def disturbance(lines: Sequence[Mapping[str, Any]]) -> list[dict]:
    """Per (variant, logged outcome, cell) and per (variant, outcome) over all cells."""
    variants = list(dict.fromkeys(x["variant"] for x in lines))
    rows = []
    for cell in _cells(lines):
        for variant in variants:
            for outcome in OUTCOMES:
                group = [
                    x
                    for x in lines
                    if x["variant"] == variant
                    and x["logged"]["outcome"] == outcome
                    and in_cell(x, cell)
                ]
                if group:
                    rows.append(
                        {
                            "table": "disturbance",
                            "variant": variant,
                            "outcome": outcome,
                            "scene": cell[0],
                            "materials": cell[1],
                            **disturbance_row(group),
                        }
                    )
    return rows


def _decision_of(record: Mapping[str, Any]) -> str:
    return "first" if record["attempt"] == 0 else "later"


def hardness(records: Sequence[Mapping[str, Any]], variant: str = REFERENCE) -> list[dict]:
    """`variant`'s success rate on the states by source method (and over all of them) and by
    first / later / all decisions, with Wilson's 95 % interval."""
    mine = [x for x in records if x["variant"] == variant]
    sources = [*dict.fromkeys(x["source_method"] for x in mine), ALL]
    rows = []
    for source in sources:
        for decision in DECISIONS:
            group = [
                x
                for x in mine
                if source in (ALL, x["source_method"]) and decision in (ALL, _decision_of(x))
            ]
            if not group:
                continue
            successes = sum(x["outcome"] == "success" for x in group)
            rows.append(
                {
                    "table": "hardness",
                    "variant": variant,
                    "source_method": source,
                    "decision": decision,
                    "states": len(group),
                    "success_rate": round4(successes / len(group)),
                    "success_rate_ci95": round_interval(proportion_ci95(successes, len(group))),
                }
            )
    return rows


NOTES = (
    "Two tables (`table`). disturbance: each logged grasp of the decision benchmark "
    "(`benchmarks/results/runs/decision_benchmark/decisions.jsonl`) executed again from its "
    "frozen state; grouped by the logged outcome. `attempts`: replays that ended as logged; "
    f"`moved_share`: fraction of them that moved another object more than {MOVED_M:g} m (95 % "
    f"Wilson interval); `moved_mean`: mean number of other objects moved more than {MOVED_M:g} "
    "m; `max_displacement_mean_m` / `max_displacement_max_m`: mean / max of the largest "
    "displacement of another object after the scene settled (m; 0 when none moved beyond the "
    "environment's 2 mm / 2 degree tolerance); `lost_share`: fraction that knocked another "
    "object out of the workspace; `mismatches`: replays that did not end as logged, left out; "
    "`replay_s`: mean seconds per replay. hardness: the gt-depth variant's logged success rate "
    "on the states by the source method whose round led to them, first (attempt 0, the same "
    "scene for every source) or later decisions, with its 95 % Wilson interval. Rows with scene "
    "or source 'all' pool the others. See `benchmarks/studies/grasp_disturbance.py`."
)


def report(
    lines: Sequence[Mapping[str, Any]], records: Sequence[Mapping[str, Any]], out: Path
) -> Path:
    """Write both tables to `<out>/grasp_disturbance.{json,md}`; the JSON path."""
    machines = "; ".join(sorted({x["machine"] for x in lines})) or None
    rows = disturbance(lines) + hardness(records)
    title = "Grasp disturbance: how far each grasp attempt moves the other objects"
    return write_results(NAME, rows, title, out, NOTES, machine=machines)


# -- the command line ------------------------------------------------------------------------------


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    parser = replay_study_parser(
        "benchmarks.studies.grasp_disturbance", __doc__, VARIANTS, "only the first N grasps"
    )
    return parser.parse_args(argv)


def main(argv: Sequence[str] | None = None) -> None:
    args = parse_args(argv)
    records = read_records(args.records, args.variants)
    if not records:
        raise SystemExit(f"{args.records} holds no decision of {args.variants}")
    states = {s.id: s for s in read_states(args.states)}
    missing = sorted({x["state"] for x in records} - set(states))
    if missing:
        raise SystemExit(f"{len(missing)} states of {args.records} are not in {args.states}")
    grasps = [x for x in records if x["outcome"] != "no_grasp"]
    print(f"{len(records) - len(grasps)} 'no grasp' decisions not replayed", flush=True)
    if args.limit is not None:
        grasps = grasps[: args.limit]
    config = records_config(args.records, args.states)
    log = args.out / REPLAYS_FILE
    lines = replay_all(grasps, states, config, log, replay_record, progress_line)
    print(f"{sum(not x['matches'] for x in lines)} of {len(lines)} replays did not end as logged")
    path = report(lines, records, args.out)
    print(path.with_suffix(".md").read_text())


if __name__ == "__main__":
    main()
