"""The agent against its ceiling when both are pooled over their own draws, on the decision
benchmark's frozen states.

The ceiling (the detector on true depth, `gt-depth`) draws too: its cloud holds more points than
the 50,000 of the cap (`PointCloudConfig.max_points`), and which subset it keeps is seeded
(`--reconstructor-option seed=N`); a grasp moves with it. The decision benchmark compares every
variant with one draw of each reference. This study pools the agent's draws (its fits' trainer
seeds) and the ceiling's (its cloud seeds) each per state, and gives per cell their pooled
success rates (`statistics.ratio_ci95`, the states as units), the rate of every draw, and the
agent's paired difference from the ceiling (`statistics.paired_ratio_difference`) on the states
all of them decided.

    python -m benchmarks.studies.ceiling_draws
    python -m benchmarks.studies.ceiling_draws --out-dir runs/ceiling \\
        --ceiling gt-depth-retry gt-depth-retry-cloud-seed-1
"""

from __future__ import annotations

import argparse
from collections.abc import Mapping, Sequence
from pathlib import Path

from benchmarks.decision_draws import successes_per_state
from benchmarks.results_file import RESULTS_DIR, write_results
from rgbgrasp_env.protocol.decision_states import ALL, in_cell
from rgbgrasp_env.protocol.records import read_jsonl
from rgbgrasp_env.protocol.statistics import (
    paired_ratio_difference,
    ratio_ci95,
    round4,
    round_interval,
)

RUN_DIR = RESULTS_DIR / "runs" / "decision_benchmark"
"""The decision benchmark's committed run directory."""

AGENT_DRAWS = (
    "rgbgrasp-fused-walls-14mm-retry",
    "rgbgrasp-fused-seed-3-walls-14mm-retry",
    "rgbgrasp-fused-seed-4-walls-14mm-retry",
)
"""The default agent's draws (trainer seeds 0, 3 and 4)."""

CEILING_DRAWS = (
    "gt-depth-retry",
    "gt-depth-retry-cloud-seed-1",
    "gt-depth-retry-cloud-seed-2",
    "gt-depth-retry-cloud-seed-3",
)
"""The ceiling as built now, with the cap's subsets of seeds 0 to 3."""


def pooled_rows(
    lines: Sequence[Mapping], agent: Sequence[str], ceiling: Sequence[str]
) -> list[dict]:
    """Per cell (and over all): both pools' rates, each draw's, and the agent's paired
    difference from the ceiling, on the states every draw of both decided."""
    decided: dict[str, set] = {}
    for x in lines:
        decided.setdefault(x["variant"], set()).add(x["state"])
    missing = [v for v in (*agent, *ceiling) if v not in decided]
    if missing:
        raise SystemExit(f"no decisions of {', '.join(missing)} in the run directory")
    won = {(x["variant"], x["state"]) for x in lines if x["outcome"] == "success"}
    cells = [*dict.fromkeys((x["scene"], x["materials"]) for x in lines), (ALL, ALL)]
    rows = []
    for cell in cells:
        here = {x["state"] for x in lines if in_cell(x, cell)}
        states = sorted(here.intersection(*(decided[v] for v in (*agent, *ceiling))))
        if not states:
            continue
        row = {"scene": cell[0], "materials": cell[1], "states": len(states)}
        for name, draws in (("agent", agent), ("ceiling", ceiling)):
            pairs = successes_per_state(won, draws, states)
            row[f"{name}_draws"] = len(draws)
            row[f"{name}_success_rate"] = round4(
                sum(y for y, _ in pairs) / sum(n for _, n in pairs)
            )
            row[f"{name}_success_rate_ci95"] = round_interval(
                ratio_ci95([y for y, _ in pairs], [n for _, n in pairs])
            )
            row[f"{name}_success_rate_per_draw"] = [
                round4(sum(y for y, _ in successes_per_state(won, [d], states)) / len(states))
                for d in draws
            ]
        diff, interval = paired_ratio_difference(
            successes_per_state(won, agent, states), successes_per_state(won, ceiling, states)
        )
        row["difference"] = round4(diff)
        row["difference_ci95"] = round_interval(interval)
        rows.append(row)
    return rows


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--run-dir", type=Path, default=RUN_DIR, help="the decision benchmark's run directory"
    )
    parser.add_argument("--agent", nargs="+", default=list(AGENT_DRAWS), help="agent's draws")
    parser.add_argument(
        "--ceiling", nargs="+", default=list(CEILING_DRAWS), help="the ceiling's draws"
    )
    parser.add_argument(
        "--out-dir", type=Path, default=RESULTS_DIR, help="where the tables go (benchmarks/results)"
    )
    parser.add_argument("--name", default="decision_ceiling_draws", help="stem of the tables")
    args = parser.parse_args(argv)
    lines = read_jsonl(args.run_dir / "decisions.jsonl")
    if not lines:
        parser.error(f"{args.run_dir} holds no decisions.jsonl lines")
    rows = pooled_rows(lines, args.agent, args.ceiling)
    machines = sorted({x.get("machine", "?") for x in lines if x["variant"] in args.agent})
    path = write_results(
        args.name,
        rows,
        "The default agent against the ceiling, each pooled over its own draws",
        out_dir=args.out_dir,
        machine="; ".join(machines),
        notes=(
            f"Agent draws: {', '.join(args.agent)}. Ceiling draws: {', '.join(args.ceiling)}. "
            "Rates per state pooled over the draws (the states as units, 95 % intervals); "
            "difference: agent minus ceiling, paired by state. Machine: where the agent's fits "
            "were trained."
        ),
    )
    print(path)


if __name__ == "__main__":
    main()
