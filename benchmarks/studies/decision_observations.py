"""The decision benchmark under other observations: the same frozen states decided with other
capture settings (views per trajectory, image size, robot, the trajectory the views were captured
along), set side by side and paired by state.

A decision-benchmark run directory holds one observation (`decision_benchmark.open_run_dir`
refuses another), so a capture setting is decided in a run directory of its own, e.g.

    python -m benchmarks.decision_benchmark run --methods rgbgrasp --num-views 24 \
        --out benchmarks/results/runs/decision_benchmark_24_views \
        --results benchmarks/results/decision_benchmark_24_views --chosen rgbgrasp --resume

and this study reads several such directories:

    RUNS=benchmarks/results/runs
    DRAWS=rgbgrasp-fused-walls-14mm-retry,rgbgrasp-fused-seed-3-walls-14mm-retry
    python -m benchmarks.studies.decision_observations \
        --entry "rgbgrasp, 12 views=$RUNS/decision_benchmark:$DRAWS" \
        --entry "rgbgrasp, 24 views=$RUNS/decision_benchmark_24_views:rgbgrasp"

An entry is `LABEL=RUN_DIR:VARIANT[,VARIANT...]`; the variants of one entry are draws of one
configuration (fits of other trainer seeds), pooled as `decision_draws` pools them: per state
the successes over the draws, the states as the independent units. Every run directory must
hold decisions on the same pool (its `config.json` names the pool's hash). Two tables:
`<name>` (per entry and cell: its observation, states, success rate with its 95 % interval,
each draw's rate, the failures' kinds as fractions of the states, mean reconstruction seconds)
and `<name>_paired` (each entry against each `--against` entry, by default the first, and
each `--pair`, on the states both decided: the paired difference of success and its 95 %
interval).
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

from benchmarks.decision.draws import successes_per_state
from benchmarks.decision.run_dir import VIEW_TRAJECTORY_KEY
from benchmarks.results_file import RESULTS_DIR, write_results
from rgbgrasp_env.protocol import read_jsonl
from rgbgrasp_env.protocol.decision_states import ALL, in_cell
from rgbgrasp_env.protocol.statistics import (
    excludes_zero,
    made_reconstruction_seconds,
    paired_ratio_difference,
    ratio_ci95,
    round4,
    round_interval,
)

NAME = "decision_observations"
OBSERVATION_FIELDS = ("num_views", "image_size", "robot")
"""What of a run directory's environment the tables show beside each entry."""
FAILURES = ("approach_collision", "nothing_grasped", "unreachable")
"""Failure reasons counted per entry (fractions of its states); the rest go to `failed_other`."""


@dataclass(frozen=True)
class Entry:
    """One configuration as decided in one run directory: its draws' decision lines."""

    label: str
    run_dir: Path
    draws: tuple[str, ...]
    observation: dict[str, Any]
    states_sha256: str
    lines: tuple[dict, ...]

    @cached_property
    def won(self) -> set[tuple[str, str]]:
        """The (variant, state) pairs of its successful decisions."""
        return {(x["variant"], x["state"]) for x in self.lines if x["outcome"] == "success"}


def parse_entry(text: str) -> tuple[str, Path, tuple[str, ...]]:
    """`LABEL=RUN_DIR:VARIANT[,VARIANT...]` as (label, run directory, variants)."""
    label, sep, rest = text.partition("=")
    run_dir, colon, variants = rest.rpartition(":")
    draws = tuple(v.strip() for v in variants.split(",") if v.strip())
    if not sep or not label.strip() or not colon or not run_dir or not draws:
        raise ValueError(f"an entry is LABEL=RUN_DIR:VARIANT[,VARIANT...], not {text!r}")
    return label.strip(), Path(run_dir), draws


def load_entry(
    label: str,
    run_dir: Path,
    draws: Sequence[str],
    scenes: Sequence[str] | None = None,
    materials: Sequence[str] | None = None,
) -> Entry:
    """The entry's decision lines from `run_dir` (those of the `scenes` and `materials` asked
    for, all when None), checked: a decision-benchmark run directory that holds every draw
    named."""
    config_path = run_dir / "config.json"
    if not config_path.is_file():
        raise ValueError(f"{run_dir} is not a decision-benchmark run: it has no config.json")
    config = json.loads(config_path.read_text())
    lines = [
        x
        for x in read_jsonl(run_dir / "decisions.jsonl")
        if (scenes is None or x["scene"] in scenes)
        and (materials is None or x["materials"] in materials)
    ]
    held = {x["variant"] for x in lines}
    missing = [d for d in draws if d not in held]
    if missing:
        raise ValueError(
            f"{run_dir} holds no decisions of {', '.join(missing)}"
            f"{' in the cells asked for' if scenes or materials else ''} "
            f"(it holds: {', '.join(sorted(held))})"
        )
    environment = config["environment"]
    return Entry(
        label=label,
        run_dir=run_dir,
        draws=tuple(draws),
        observation={
            **{f: environment.get(f) for f in OBSERVATION_FIELDS},
            "views_along": environment.get(VIEW_TRAJECTORY_KEY) or "the pool's trajectory",
        },
        states_sha256=config["states_sha256"],
        lines=tuple(x for x in lines if x["variant"] in draws),
    )


def check_same_pool(entries: Sequence[Entry]) -> None:
    """Entries pair by state only if they decided on the same pool."""
    pools = {e.states_sha256 for e in entries}
    if len(pools) > 1:
        shown = "; ".join(f"{e.label}: {e.run_dir} ({e.states_sha256[:12]})" for e in entries)
        raise ValueError(f"the run directories decided on different pools of states: {shown}")


def _cells(entries: Sequence[Entry]) -> list[tuple[str, str]]:
    return list(dict.fromkeys((x["scene"], x["materials"]) for e in entries for x in e.lines))


def _complete_states(entry: Entry, cell: tuple[str, str]) -> list[str]:
    """The cell's states every draw of the entry decided."""
    decided = [
        {x["state"] for x in entry.lines if x["variant"] == d and in_cell(x, cell)}
        for d in entry.draws
    ]
    return sorted(set.intersection(*decided))


def _rate(counts: Sequence[tuple[int, int]]) -> float:
    """Successes over decisions of `successes_per_state`'s pairs."""
    return sum(y for y, _ in counts) / sum(x for _, x in counts)


def entry_rows(entries: Sequence[Entry]) -> list[dict]:
    """Per entry, per cell and over all cells (scene and materials "all")."""
    rows = []
    for cell in [*_cells(entries), (ALL, ALL)]:
        for e in entries:
            states = _complete_states(e, cell)
            if not states:
                continue
            counts = successes_per_state(e.won, e.draws, states)
            in_states = set(states)
            decided = [x for x in e.lines if x["state"] in in_states]
            reasons = [x["failure_reason"] for x in decided if x["outcome"] == "failure"]
            made = made_reconstruction_seconds([x["timing"] for x in decided])
            row: dict[str, Any] = {
                "entry": e.label,
                "run_dir": str(e.run_dir),
                **e.observation,
                "draws": ", ".join(e.draws),
                "scene": cell[0],
                "materials": cell[1],
                "states": len(states),
                "success_rate": round4(_rate(counts)),
                "success_rate_ci95": round_interval(
                    ratio_ci95([y for y, _ in counts], [x for _, x in counts])
                ),
                "success_rate_per_draw": [
                    round4(_rate(successes_per_state(e.won, [d], states))) for d in e.draws
                ],
            }
            for reason in FAILURES:
                row[f"failed_{reason}"] = round4(reasons.count(reason) / len(decided))
            row["failed_other"] = round4(sum(r not in FAILURES for r in reasons) / len(decided))
            row["no_grasp"] = round4(
                sum(x["outcome"] == "no_grasp" for x in decided) / len(decided)
            )
            row["reconstruct_s"] = round(sum(made) / len(made), 3) if made else None
            rmses = [x["depth_rmse_m"] for x in decided if x.get("depth_rmse_m") is not None]
            row["depth_rmse_m"] = round(sum(rmses) / len(rmses), 6) if rmses else None
            rows.append(row)
    return rows


def paired_rows(
    entries: Sequence[Entry], against: Sequence[str], pairs: Sequence[tuple[str, str]] = ()
) -> list[dict]:
    """Each entry against each entry labelled in `against`, then each (entry, against) of
    `pairs` not among those, per cell and over all cells, on the states both decided in full."""
    by_label = {e.label: e for e in entries}
    ordered = [(e.label, ref) for ref in against for e in entries if e.label != ref]
    ordered += [pair for pair in pairs if pair not in ordered]
    rows = []
    for cell in [*_cells(entries), (ALL, ALL)]:
        for label, ref_label in ordered:
            e, ref = by_label[label], by_label[ref_label]
            common = sorted(set(_complete_states(e, cell)) & set(_complete_states(ref, cell)))
            if not common:
                continue
            a = successes_per_state(e.won, e.draws, common)
            b = successes_per_state(ref.won, ref.draws, common)
            diff, interval = paired_ratio_difference(a, b)
            ci = round_interval(interval)
            rows.append(
                {
                    "entry": e.label,
                    "against": ref_label,
                    "scene": cell[0],
                    "materials": cell[1],
                    "states": len(common),
                    "success_rate": round4(_rate(a)),
                    "against_success_rate": round4(_rate(b)),
                    "difference": round4(diff),
                    "difference_ci95": ci,
                    "significant": excludes_zero(ci),
                }
            )
    return rows


def machines(entries: Sequence[Entry]) -> str:
    return "; ".join(sorted({x.get("machine", "unknown") for e in entries for x in e.lines}))


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(
        prog="python -m benchmarks.studies.decision_observations",
        description=__doc__.split("\n\n")[0],
    )
    ap.add_argument(
        "--entry",
        action="append",
        required=True,
        metavar="LABEL=RUN_DIR:VARIANT[,VARIANT...]",
        help="a configuration as decided in a run directory; its variants are draws, pooled; "
        "repeatable, at least two",
    )
    ap.add_argument(
        "--against",
        action="append",
        metavar="LABEL",
        help="entries every other entry is paired against (repeatable; default: the first, "
        "unless --pair is given)",
    )
    ap.add_argument(
        "--pair",
        action="append",
        default=[],
        metavar="LABEL=AGAINST",
        help="one more paired comparison: the entry LABEL against the entry AGAINST (repeatable)",
    )
    ap.add_argument("--scenes", nargs="+", default=None, help="only these cells' states (all)")
    ap.add_argument("--materials", nargs="+", default=None, help="only these (all)")
    ap.add_argument("--out", type=Path, default=RESULTS_DIR, help="where the tables go")
    ap.add_argument("--name", default=NAME, help="the tables' file name")
    args = ap.parse_args(argv)
    if len(args.entry) < 2:
        ap.error("give at least two --entry")
    try:
        args.parsed = [parse_entry(t) for t in args.entry]
    except ValueError as error:
        ap.error(str(error))
    labels = [label for label, _, _ in args.parsed]
    if len(set(labels)) != len(labels):
        ap.error(f"entry labels repeat: {labels}")
    args.pairs = []
    for text in args.pair:
        label, sep, against = text.partition("=")
        if not sep or label == against:
            ap.error(f"--pair {text!r}: give LABEL=AGAINST, two entries' labels")
        args.pairs.append((label, against))
    args.against = args.against or ([] if args.pairs else [labels[0]])
    named = [*args.against, *(label for pair in args.pairs for label in pair)]
    unknown = [label for label in named if label not in labels]
    if unknown:
        ap.error(f"--against or --pair names no entry: {unknown} (entries: {labels})")
    return args


def main(argv: Sequence[str] | None = None) -> None:
    args = parse_args(argv)
    try:
        entries = [load_entry(*parsed, args.scenes, args.materials) for parsed in args.parsed]
        check_same_pool(entries)
    except ValueError as error:
        raise SystemExit(str(error)) from None
    machine = machines(entries)
    write_results(
        args.name,
        entry_rows(entries),
        "The decision benchmark under other observations: success per entry and cell",
        out_dir=args.out,
        machine=machine,
        notes="Draws of an entry are pooled per state (the states as units); failures and "
        "no_grasp are fractions of the entry's decisions; reconstruct_s compares within one "
        "machine and session only.",
    )
    write_results(
        f"{args.name}_paired",
        paired_rows(entries, args.against, args.pairs),
        "The decision benchmark under other observations: paired by state",
        out_dir=args.out,
        machine=machine,
        notes="difference: the entry's success minus the `against` entry's on the states both "
        "decided, each state's successes pooled over the entry's draws; 95 % interval "
        "(statistics.paired_ratio_difference).",
    )
    print(f"wrote {args.out / args.name}.md and {args.out / args.name}_paired.md")


if __name__ == "__main__":
    main()
