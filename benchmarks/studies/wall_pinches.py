"""Wall pinches: how often a grasp that closes on a thin wall (a bowl's or a cup's rim) succeeds
on each method's clouds, and what the default agent decides instead on those states under the
thin-wall rule (`AntipodalDetectorConfig.min_chord_estimated`). "The default" here is the agent
as its draws were logged, before the rule became its default (2026-12-23, on these tables).

    python -m benchmarks.studies.wall_pinches
    python -m benchmarks.studies.wall_pinches --draws rgbgrasp-rerun --limit 2 --out /tmp/wp

Two tables, from the decision benchmark's run directory (`--records`):

- `wall_pinches_by_chord`: every logged decision with a grasp, by the chord it closed on (the
  logged opening less the two finger clearances): under `WALL_CHORD_M` a wall, else a solid
  part. Success rate per group of variants (`GROUPS`, then every variant of the thin-wall rule).
- `wall_pinches`: per draw of the default agent in `--draws`, the states on which its logged
  grasp pinched a wall are decided again with the draw's own spec (`variants.json`) and the
  rule (`min_chord_estimated` = `RULE_MIN_CHORD_M`), its fit trained again (a fit is the same on
  one machine: `same_fit` counts the lines whose depth RMSE equals the logged one). Each line
  goes to `<--out>/wall_pinches_decisions.jsonl` as it finishes; a rerun decides only what is
  missing. Per draw: the pinch states, the logged successes there, the rule's, their paired
  difference, and the difference over the draw's whole pool (`pool_difference`: the other
  states keep their grasp, as `FULL_RUNS` measures). A draw that the decision benchmark ran in
  full under the rule (`FULL_RUNS`) gets its row from that run instead: there
  `other_states_same_grasp` counts the states without a pinch whose grasp stayed the same.
  Last, the draws pooled: each state's success averaged over the draws, the states as units.
"""

from __future__ import annotations

import argparse
import dataclasses
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from benchmarks.decision.draws import NO_FLOOR_AGENT_DRAWS
from benchmarks.decision.replays import records_config
from benchmarks.decision.run_dir import RUN_DIR, STATES_FILE, read_variant_specs
from benchmarks.decision.worker import DecisionLog, DecisionWorker
from benchmarks.results_file import RESULTS_DIR, write_results
from rgbgrasp_agent.grasping.antipodal import AntipodalDetectorConfig
from rgbgrasp_env.protocol import PolicySpec, read_jsonl
from rgbgrasp_env.protocol.decision_states import read_states
from rgbgrasp_env.protocol.executors import run_tasks
from rgbgrasp_env.protocol.records import reopen_jsonl
from rgbgrasp_env.protocol.statistics import (
    paired_mean_difference,
    paired_proportion_difference,
    proportion_ci95,
    round4,
    round_interval,
)

NAME = "wall_pinches"
DECISIONS_FILE = f"{NAME}_decisions.jsonl"
RULE_MIN_CHORD_M = 0.014
"""The thin-wall rule (`AntipodalDetectorConfig.min_chord_estimated`, its default since
2026-12-23): on an estimated cloud no grasp closes on less than this."""
WALL_CHORD_M = RULE_MIN_CHORD_M
"""A logged grasp closed on less than this (opening less two finger clearances) pinched a wall:
the test objects' walls are 3-5 mm thick (more where a bowl's flares), their thinnest solid
parts (a bottle's neck, a compound's bar) close on 19 mm and more."""
RULE_SUFFIX = f"-walls-{RULE_MIN_CHORD_M * 1000:g}mm"
"""A draw's variant under the rule is named `<draw><RULE_SUFFIX>`."""
FULL_RUNS = {
    "rgbgrasp-fused-mlp": "rgbgrasp-fused" + RULE_SUFFIX,
    "rgbgrasp-fused-seed-3": "rgbgrasp-fused-seed-3" + RULE_SUFFIX,
}
"""Draws the decision benchmark ran on every state under the rule: draw -> its rule variant."""
GROUPS = {
    "rgbgrasp (5 draws, no floor)": NO_FLOOR_AGENT_DRAWS,
    "gt-depth": ("gt-depth",),
    "rgbd-fused": ("rgbd-fused",),
}
CLEARANCE_M = AntipodalDetectorConfig().finger_clearance


def chord(line: Mapping[str, Any]) -> float | None:
    """The chord (m) a logged grasp closed on, or None for no grasp."""
    width = line.get("width")
    return None if width is None else float(width) - 2.0 * CLEARANCE_M


def pinches_wall(line: Mapping[str, Any]) -> bool:
    """Whether a logged grasp closed on a wall (chord under `WALL_CHORD_M`)."""
    c = chord(line)
    return c is not None and c < WALL_CHORD_M


def _rate_row(group: str, part: str, lines: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    n = len(lines)
    k = sum(x["outcome"] == "success" for x in lines)
    return {
        "variants": group,
        "chord": part,
        "decisions": n,
        "successes": k,
        "success_rate": round4(k / n) if n else None,
        "success_rate_ci95": round_interval(proportion_ci95(k, n)),
        "failed_approach_collision": sum(
            x["failure_reason"] == "approach_collision" for x in lines
        ),
    }


def by_chord(records: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Success by chord per group (`GROUPS`, then each variant named with `RULE_SUFFIX`)."""
    groups = dict(GROUPS)
    for variant in dict.fromkeys(x["variant"] for x in records):
        if variant.endswith(RULE_SUFFIX):
            groups[variant] = (variant,)
    rows = []
    for group, members in groups.items():
        grasps = [x for x in records if x["variant"] in members and chord(x) is not None]
        if not grasps:
            continue
        walls = [x for x in grasps if pinches_wall(x)]
        solid = [x for x in grasps if not pinches_wall(x)]
        rows.append(_rate_row(group, f"< {WALL_CHORD_M * 1000:g} mm (a wall)", walls))
        rows.append(_rate_row(group, f">= {WALL_CHORD_M * 1000:g} mm", solid))
    return rows


def rule_spec(draw: str, specs: Mapping[str, Mapping[str, Any]]) -> PolicySpec:
    """The draw's logged spec under the rule, named `<draw><RULE_SUFFIX>`."""
    if draw not in specs:
        raise SystemExit(f"the decision benchmark holds no variant {draw!r}")
    options = dict(specs[draw].get("options", {}))
    options["detector_options"] = {
        **options.get("detector_options", {}),
        "min_chord_estimated": RULE_MIN_CHORD_M,
    }
    return PolicySpec(**{**specs[draw], "name": draw + RULE_SUFFIX, "options": options})


def pool_outcomes(
    logged: Mapping[str, Mapping[str, Any]], decided: Mapping[str, Mapping[str, Any]]
) -> dict[str, tuple[bool, bool]]:
    """Per state of the draw's pool: (the default succeeded, the rule succeeded); a state not
    decided again under the rule keeps its logged outcome (its grasp stays: `FULL_RUNS`)."""
    success = {s: line["outcome"] == "success" for s, line in logged.items()}
    return {
        s: (ok, decided[s]["outcome"] == "success" if s in decided else ok)
        for s, ok in success.items()
    }


def draw_row(
    draw: str,
    logged: Mapping[str, Mapping[str, Any]],
    decided: Mapping[str, Mapping[str, Any]],
    full_run: bool,
    pool: Mapping[str, tuple[bool, bool]],
) -> dict[str, Any]:
    """One draw: `logged` and `decided` map state ids to its default's and the rule's lines,
    `pool` is their `pool_outcomes`."""
    pinch = [s for s in logged if pinches_wall(logged[s]) and s in decided]
    before = [logged[s]["outcome"] == "success" for s in pinch]
    after = [decided[s]["outcome"] == "success" for s in pinch]
    diff, interval = paired_proportion_difference(after, before)
    pool_diff, pool_interval = paired_proportion_difference(
        [b for _, b in pool.values()], [a for a, _ in pool.values()]
    )
    others = [s for s in logged if not pinches_wall(logged[s]) and s in decided]
    return {
        "draw": draw,
        "rule_variant": next(iter(decided.values()))["variant"] if decided else None,
        "decided_again": "every state" if full_run else "the pinch states",
        "pinch_states": len(pinch),
        "same_fit": sum(decided[s]["depth_rmse_m"] == logged[s]["depth_rmse_m"] for s in pinch),
        "same_grasp": sum(decided[s]["grasp_pose"] == logged[s]["grasp_pose"] for s in pinch),
        "default_successes": sum(before),
        "rule_successes": sum(after),
        "difference": round4(diff),
        "difference_ci95": round_interval(interval),
        "other_states": len(others) if full_run else None,
        "other_states_same_grasp": sum(
            decided[s]["grasp_pose"] == logged[s]["grasp_pose"] for s in others
        )
        if full_run
        else None,
        "pool_states": len(logged),
        "pool_difference": round4(pool_diff),
        "pool_difference_ci95": round_interval(pool_interval),
    }


def pooled_row(draws: Mapping[str, dict[str, tuple[bool, bool]]]) -> dict[str, Any]:
    """The draws together, on the states every draw decided: per state the rule's success rate
    over the draws less the default's, the states as the units (Student-t, 95 %)."""
    common = set.intersection(*(set(p) for p in draws.values()))
    states = sorted(common)
    before = [sum(draws[d][s][0] for d in draws) / len(draws) for s in states]
    after = [sum(draws[d][s][1] for d in draws) / len(draws) for s in states]
    diff, interval = paired_mean_difference(after, before)
    return {
        "draw": f"pooled over {len(draws)} draws",
        "pool_states": len(states),
        "pool_difference": round4(diff),
        "pool_difference_ci95": round_interval(interval),
    }


def decide_pinch_states(
    draws: Sequence[str],
    records: Sequence[Mapping[str, Any]],
    records_path: Path,
    states_path: Path,
    log: Path,
    workers: int,
    threads: int | None,
    limit: int | None,
) -> list[dict]:
    """Decide, under the rule, each draw's pinch states that `log` does not hold yet; every
    line of `log` after."""
    specs = read_variant_specs(records_path.parent)
    rules = {draw: rule_spec(draw, specs) for draw in draws}
    lines = reopen_jsonl(log)
    held = {(x["variant"], x["state"]) for x in lines}
    todo = [
        (rules[x["variant"]].name, x["state"])
        for x in records
        if x["variant"] in rules and pinches_wall(x)
    ]
    todo = [t for t in todo[:limit] if t not in held]
    print(f"{log}: {len(held)} decisions held, {len(todo)} to make", flush=True)
    if todo:
        environment = records_config(records_path, states_path)
        config = dataclasses.replace(environment, policies=tuple(rules.values()))
        states = read_states(states_path)
        variants = [name for name, _ in todo]
        handler = DecisionLog(log, len(todo), len(held), variants=variants, parallel=workers)
        try:
            run_tasks(DecisionWorker(config, states, threads), todo, handler, workers=workers)
        finally:
            handler.close()
    return read_jsonl(log)


def rows(
    records: Sequence[Mapping[str, Any]], decided: Sequence[Mapping[str, Any]], draws: Sequence[str]
) -> list[dict[str, Any]]:
    """The `wall_pinches` table: one row per draw of `draws` and of `FULL_RUNS` held."""
    by_variant: dict[str, dict[str, Mapping[str, Any]]] = {}
    for x in [*records, *decided]:
        by_variant.setdefault(x["variant"], {})[x["state"]] = x
    out, pools = [], {}
    for draw in dict.fromkeys([*FULL_RUNS, *draws]):
        logged = by_variant.get(draw, {})
        full = FULL_RUNS.get(draw)
        rule = by_variant.get(full or draw + RULE_SUFFIX, {})
        if logged and rule:
            pools[draw] = pool_outcomes(logged, rule)
            out.append(draw_row(draw, logged, rule, full is not None, pools[draw]))
    if len(pools) > 1:
        out.append(pooled_row(pools))
    return out


NOTES = (
    "`wall_pinches_by_chord`: every logged decision of the decision benchmark with a grasp, by "
    "the chord it closed on (opening less two finger clearances). `wall_pinches`: per draw of "
    "the default agent, the states where its logged grasp pinched a wall, decided again under "
    "the thin-wall rule (`min_chord_estimated`) on the draw's own fit (`same_fit`: depth "
    "RMSE as logged); `difference` is the rule's success rate less the logged one on those "
    "states (paired, 95 %), `pool_difference` the same over the draw's whole pool (a state "
    "not decided again keeps its outcome); the pooled row averages each state's outcomes over "
    "the draws (states as the units, Student-t). "
    "`benchmarks/studies/wall_pinches.py`."
)


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.studies.wall_pinches", description=__doc__.split("\n\n")[0]
    )
    parser.add_argument(
        "--draws",
        nargs="*",
        default=["rgbgrasp-rerun", "rgbgrasp-seed-1", "rgbgrasp-seed-2"],
        help="draws whose pinch states are decided again under the rule (%(default)s)",
    )
    parser.add_argument("--records", type=Path, default=RUN_DIR / "decisions.jsonl")
    parser.add_argument("--states", type=Path, default=STATES_FILE, help="(%(default)s)")
    parser.add_argument("--limit", type=int, default=None, help="only the first N pinch states")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--threads", type=int, default=1, help="torch threads per worker")
    parser.add_argument("--out", type=Path, default=RESULTS_DIR, help="(%(default)s)")
    return parser.parse_args(argv)


def main(argv: Sequence[str] | None = None) -> None:
    args = parse_args(argv)
    records = read_jsonl(args.records)
    decided = decide_pinch_states(
        args.draws,
        records,
        args.records,
        args.states,
        args.out / DECISIONS_FILE,
        args.workers,
        args.threads,
        args.limit,
    )
    machines = "; ".join(sorted({x["machine"] for x in [*records, *decided]})) or None
    write_results(
        f"{NAME}_by_chord",
        by_chord(records),
        "Wall pinches: decision success by the chord the grasp closed on",
        args.out,
        NOTES,
        machine=machines,
    )
    path = write_results(
        NAME,
        rows(records, decided, args.draws),
        "Wall pinches: the default's pinch states decided again under the thin-wall rule",
        args.out,
        NOTES,
        machine=machines,
    )
    print(path.with_suffix(".md").read_text())


if __name__ == "__main__":
    main()
