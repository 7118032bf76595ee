"""The decision benchmark's tables from a run directory: success per variant and cell, paired
differences on the same states, and configurations pooled over their NeRF fits, each written in
the shared results shape (`benchmarks.results_file`) with the command that decides as the run
directory's variants did.
"""

from __future__ import annotations

import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from benchmarks.decision import draws
from benchmarks.decision.run_dir import (
    observation_arguments,
    pool_states,
    read_variant_specs,
    shown_path,
)
from benchmarks.results_file import write_results
from rgbgrasp_env.protocol import read_jsonl
from rgbgrasp_env.protocol.decision_states import ALL, DecisionState, in_cell
from rgbgrasp_env.protocol.diagnosis import KINDS
from rgbgrasp_env.protocol.run_dir import stored_policy_records
from rgbgrasp_env.protocol.statistics import (
    excludes_zero,
    made_reconstruction_seconds,
    paired_proportion_difference,
    proportion_ci95,
    round4,
    round_interval,
)

__all__ = [
    "CHOSEN",
    "COMMAND",
    "REFERENCES",
    "RESULTS_NAME",
    "fit_references",
    "paired",
    "paired_by_cell",
    "pool_composition",
    "report",
    "reproducing_command",
    "summarize",
    "undecided_states",
]

REFERENCES = (
    "gt-depth-pads",
    "rgbd-fused-pads",
    "gt-depth-retry",
    "rgbd-fused-walls-14mm-retry",
    "gt-depth",
    "rgbd-fused",
)
"""The variants every other one is compared with, state by state: the ceiling and fused sensor
depth as they are built now (the detector on the pads, `AntipodalDetectorConfig.plan_on_pads`),
then as they were before it (with the thin-wall floor, `min_chord_estimated`, and the second try
on more contacts, `retry_contacts`), then as logged before either of those existed."""
CHOSEN = "rgbgrasp-pads"
"""The agent's default configuration: the variant its row marks as `chosen` (trainer seed 0,
the fused MLP kernel, the thin-wall floor, the detector's second try, the detector on the
pads). `rgbgrasp-fused-walls-14mm-retry` is the same before the pads."""
RESULTS_NAME = "decision_benchmark"
"""The file stem of the tables: `<stem>.{json,md}`, `<stem>_paired.*` and `<stem>_fits.*`."""
COMMAND = "python -m benchmarks.decision_benchmark run"
"""How the tables' reproducing command starts: the `run` subcommand, from the repository root
(the run directories it names are relative to it)."""


def _cells(states: Sequence[DecisionState]) -> list[tuple[str, str]]:
    return list(dict.fromkeys((s.scene, s.materials) for s in states))


def summarize(lines: Sequence[dict], cells: Sequence[tuple[str, str]], chosen: str) -> list[dict]:
    """One row per (variant, cell) and per variant over all cells: states decided, success
    rate with its 95 % Wilson interval (one decision per state, the states independent),
    failures of each kind and "no grasp" decisions (fractions of the states), mean seconds of
    reconstruction (with its cloud; None where every fit was loaded from a fit cache), torch
    threads, mean depth RMSE (m), and the machines the decisions ran on."""
    variants = list(dict.fromkeys(line["variant"] for line in lines))
    rows = []
    for cell in [*cells, (ALL, ALL)]:
        for name in variants:
            mine = [x for x in lines if x["variant"] == name and in_cell(x, cell)]
            if not mine:
                continue
            n = len(mine)
            successes = sum(x["outcome"] == "success" for x in mine)
            row: dict[str, Any] = {
                "method": mine[0]["method"],
                "variant": name,
                "chosen": name == chosen,
                "scene": cell[0],
                "materials": cell[1],
                "states": n,
                "success_rate": round4(successes / n),
                "success_rate_ci95": round_interval(proportion_ci95(successes, n)),
            }
            for kind in KINDS:
                failed = sum(x["outcome"] == "failure" and x["kind"] == kind for x in mine)
                row[f"failed_{kind}"] = round4(failed / n)
            row["no_grasp"] = round4(sum(x["outcome"] == "no_grasp" for x in mine) / n)
            made = made_reconstruction_seconds([x["timing"] for x in mine])
            row["reconstruct_s"] = round(sum(made) / len(made), 3) if made else None
            threads = sorted({x["threads"] for x in mine if x["threads"] is not None})
            row["threads"] = threads[0] if len(threads) == 1 else (threads or None)
            rmses = [x["depth_rmse_m"] for x in mine if x["depth_rmse_m"] is not None]
            row["depth_rmse_m"] = round(sum(rmses) / len(rmses), 6) if rmses else None
            # reconstruct_s compares only within one machine (and one load on it)
            row["machine"] = "; ".join(sorted({x.get("machine", "unknown") for x in mine}))
            rows.append(row)
    return rows


def paired(
    lines: Sequence[dict],
    cells: Sequence[tuple[str, str]],
    chosen: str | None = None,
    same_fits: Mapping[str, str] | None = None,
) -> list[dict]:
    """Per cell and over all cells, each variant against each reference (`REFERENCES`, then
    the `chosen` variant, so every variant tried is set against the agent's default; a
    reference against the ones before it only) on the states both decided: the difference in
    success rate and its 95 % interval (`statistics.paired_proportion_difference`: the pairs'
    correlation counts). A variant in `same_fits` is also set against the variant whose fits
    it reuses (`fit_references`): the only comparison free of the fits' own scatter."""
    variants = list(dict.fromkeys(line["variant"] for line in lines))
    references = tuple(dict.fromkeys([*REFERENCES, *([chosen] if chosen else [])]))
    success = {(x["variant"], x["state"]): x["outcome"] == "success" for x in lines}
    rows = []
    for cell in [*cells, (ALL, ALL)]:
        ids = {
            name: [x["state"] for x in lines if x["variant"] == name and in_cell(x, cell)]
            for name in variants
        }
        pairs = [
            (name, reference)
            for reference in references
            for name in variants
            # not itself, nor the mirror of a row already there
            if name not in references[: references.index(reference) + 1]
        ]
        pairs += [
            (name, reference)
            for name, reference in (same_fits or {}).items()
            if reference not in references and (name, reference) not in pairs
        ]
        for name, reference in pairs:
            common = sorted(set(ids.get(name, [])) & set(ids.get(reference, [])))
            if not common:
                continue
            a = [success[(name, s)] for s in common]
            b = [success[(reference, s)] for s in common]
            diff, interval = paired_proportion_difference(a, b)
            ci = round_interval(interval)
            rows.append(
                {
                    "scene": cell[0],
                    "materials": cell[1],
                    "variant": name,
                    "reference": reference,
                    "states": len(common),
                    "success_rate": round4(sum(a) / len(a)),
                    "reference_success_rate": round4(sum(b) / len(b)),
                    "difference": round4(diff),
                    "difference_ci95": ci,
                    "significant": excludes_zero(ci),
                }
            )
    return rows


def paired_by_cell(rows: Sequence[dict]) -> list[dict]:
    """`paired`'s rows, one per (variant, reference): the states and both success rates over
    all cells, then each cell's difference with its 95 % interval as text, in bold where the
    interval excludes 0; grouped by reference, in `paired`'s order. For the Markdown table."""
    references = list(dict.fromkeys(r["reference"] for r in rows))
    lines: dict[tuple[str, str], dict] = {}
    for r in sorted(rows, key=lambda r: references.index(r["reference"])):  # stable
        lines.setdefault((r["variant"], r["reference"]), {})[(r["scene"], r["materials"])] = r
    out = []
    for (variant, reference), by_cell in lines.items():
        whole = by_cell.get((ALL, ALL), {})
        line = {
            "variant": variant,
            "reference": reference,
            "states": whole.get("states", ""),
            "success_rate": whole.get("success_rate", ""),
            "reference_success_rate": whole.get("reference_success_rate", ""),
        }
        for (scene, materials), r in by_cell.items():
            text = f"{r['difference']:+.2f}"
            if r["difference_ci95"] is not None:
                lo, hi = r["difference_ci95"]
                text += f" [{lo:.2f}, {hi:.2f}]"
            key = "all" if (scene, materials) == (ALL, ALL) else f"{scene} {materials}"
            line[key] = f"**{text}**" if r["significant"] else text
        out.append(line)
    return out


def fit_references(specs: Mapping[str, Mapping], lines: Sequence[dict]) -> dict[str, str]:
    """{variant: the variant whose fits it reuses}: of the variants that load the same fits
    (`draws.shares_fits`: one fit cache, the same options that shape a fit), the one
    that decided first trained them."""
    order = [v for v in dict.fromkeys(x["variant"] for x in lines) if v in specs]
    references = {}
    for i, name in enumerate(order):
        trainer = next((e for e in order[:i] if draws.shares_fits(specs[e], specs[name])), None)
        if trainer is not None:
            references[name] = references.get(trainer, trainer)
    return references


def pool_composition(states: Sequence[DecisionState]) -> list[dict]:
    """Per cell: states, and first / later decisions of each source method."""
    rows = []
    for cell in _cells(states):
        mine = [s for s in states if (s.scene, s.materials) == cell]
        row: dict[str, Any] = {"scene": cell[0], "materials": cell[1], "states": len(mine)}
        for method in dict.fromkeys(s.source_method for s in mine):
            of = [s for s in mine if s.source_method == method]
            row[f"{method}_first"] = sum(s.first for s in of)
            row[f"{method}_later"] = sum(not s.first for s in of)
        rows.append(row)
    return rows


NOTES = (
    "One decision per (variant, frozen state) of `benchmarks/decision_states.jsonl`, its grasp "
    "executed from that state (`benchmarks/decision_benchmark.py`). `states`: states decided; "
    "`success_rate`: successful grasps over the states (a 'no grasp' decision is no success), "
    "with its 95 % Wilson interval (`success_rate_ci95`, the states independent); "
    "`failed_<kind>`: failed grasps of each kind against the true surfaces "
    "(`rgbgrasp_env/protocol/diagnosis.py`); `no_grasp`: decisions that found no grasp (the "
    "four fractions sum to 1); `reconstruct_s`: mean seconds of the reconstruction and its "
    "cloud; `threads`: torch threads; `depth_rmse_m`: mean depth RMSE of the estimate against "
    "the true depth of the views (m). `chosen` marks the agent's default configuration. Rows "
    "with scene and materials 'all' pool every cell."
)
PAIRED_NOTES = (
    f"Each variant against the references ({', '.join(REFERENCES)}: the ceiling and fused "
    "sensor depth as the detector is built now, then as first logged) and against the chosen "
    "variant (the agent's default), and a "
    "variant that loads another's NeRF fits (a shared `fit_cache` and the same options that "
    "shape a fit) against that one too, on the states both decided: "
    "`difference` = success_rate - reference_success_rate, with its 95 % interval (MOVER with "
    "the pairs' correlation, `statistics.paired_proportion_difference`); `significant` when "
    "the interval excludes 0."
)


PAIRED_TABLE_NOTES = (
    " Here one line per variant and reference: `states` and the two success rates over all "
    "cells, then per cell `difference [95 % interval]`, in bold when significant; the JSON "
    "holds one row per cell with every figure."
)


def reproducing_command(run_dir: Path, lines: Sequence[dict]) -> str:
    """The command that decides as the run directory's variants did: their methods, in its
    observation (`observation_arguments`), with a pointer to the specs of variants that replace
    parts (`variants.json`)."""
    variants = list(dict.fromkeys(x["variant"] for x in lines))
    plain = [v for v in variants if v == next(x["method"] for x in lines if x["variant"] == v)]
    cells = []  # the cells decided, when not all of the pool's
    pool = pool_states(run_dir)
    for flag, key in (("--scenes", "scene"), ("--materials", "materials")):
        decided = sorted({x[key] for x in lines})
        if pool is None or set(decided) != {getattr(s, key) for s in pool}:
            cells += [flag, *decided]
    command = " ".join(
        [
            f"{COMMAND} --methods",
            *plain,
            *cells,
            *observation_arguments(run_dir),
        ]
    )
    others = [v for v in variants if v not in plain]
    if others:
        command += f" (and {', '.join(others)}: see {shown_path(run_dir)}/variants.json)"
    return command


def undecided_states(
    lines: Sequence[dict], states: Sequence[DecisionState]
) -> dict[str, tuple[int, int]]:
    """variant -> (states it holds no line on, states) over the cells it decided in, for the
    variants that miss some."""
    undecided = {}
    for variant in dict.fromkeys(x["variant"] for x in lines):
        mine = [x for x in lines if x["variant"] == variant]
        cells = {(x["scene"], x["materials"]) for x in mine}
        pool = {s.id for s in states if (s.scene, s.materials) in cells}
        missing = len(pool - {x["state"] for x in mine})
        if missing:
            undecided[variant] = (missing, len(pool))
    return undecided


def report(run_dir: Path, states: Sequence[DecisionState], results: Path, chosen: str) -> Path:
    """Write the tables of every variant in `run_dir` on `states` into `results`."""
    ids = {s.id for s in states}
    lines = [x for x in read_jsonl(run_dir / "decisions.jsonl") if x["state"] in ids]
    if not lines:
        raise SystemExit(f"{run_dir} holds no decision on these states yet")
    if not any(x["variant"] == chosen for x in lines):
        print(
            f"{run_dir} holds no variant {chosen!r} (--chosen): no row is marked as the agent's "
            "default; give --chosen VARIANT to mark one of its variants",
            file=sys.stderr,
            flush=True,
        )
    cells = _cells(states)
    machines = "; ".join(sorted({x["machine"] for x in lines}))
    composition = " ".join(
        f"{r['scene']}/{r['materials']}: "
        + ", ".join(f"{k} {v}" for k, v in r.items() if k not in ("scene", "materials"))
        + "."
        for r in pool_composition(states)
    )
    notes = f"{NOTES}\n\nThe pool: {composition}"
    undecided = undecided_states(lines, states)
    if undecided:
        notes += (
            "\n\nStates of a variant's cells it holds no decision on (views the environment "
            "refused to capture along the run's trajectory, or a run not finished): "
            + ", ".join(f"{v} {n} of {m}" for v, (n, m) in undecided.items())
            + "."
        )
    specs = read_variant_specs(run_dir)
    command = reproducing_command(run_dir, lines)
    path = write_results(
        RESULTS_NAME,
        summarize(lines, cells, chosen),
        "Decision-level benchmark: one decision per frozen state",
        results,
        notes,
        machine=machines,
        command=command,
    )
    differences = paired(lines, cells, chosen, fit_references(specs, lines))
    write_results(
        f"{RESULTS_NAME}_paired",
        differences,
        "Decision-level benchmark: paired differences in success on the same states",
        results,
        PAIRED_NOTES + PAIRED_TABLE_NOTES,
        machine=machines,
        command=command,
        markdown_rows=paired_by_cell(differences),
    )
    write_results(
        f"{RESULTS_NAME}_fits",
        draws.pooled_rows(lines, specs, cells, REFERENCES, chosen, stored_policy_records(run_dir)),
        "Decision-level benchmark: configurations pooled over their NeRF fits",
        results,
        draws.NOTES,
        machine=machines,
        command=command,
    )
    return path
