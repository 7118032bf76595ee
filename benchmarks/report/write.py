"""Every table and plot of committed clutter-removal rounds, written under one folder."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from benchmarks.report.machines import machine_of, machines_of, seconds_by_machine
from benchmarks.report.plots import write_plots
from benchmarks.report.tables import paper_form_tables
from benchmarks.results_file import write_results
from rgbgrasp_env.protocol.config import load_config
from rgbgrasp_env.protocol.records import load_runs
from rgbgrasp_env.protocol.statistics import (
    outcomes,
    paired_comparisons,
    summarize,
    view_ranges,
)

CI_NOTE = (
    "SR = successful grasps / executed grasps, DR = objects removed / objects placed, pooled "
    "over a cell's rounds. `*_ci95`: a 95 % interval [lower, upper] with the rounds as the "
    "independent units (a round's grasps share its scene), inside [0, 1] at any number of "
    "rounds: Wilson's score interval on the effective number of trials that the ratio "
    "estimator's variance over rounds gives, widened for few rounds by Student's t (Korn and "
    "Graubard; `rgbgrasp_env.protocol.statistics`)."
)


def write_report(
    rounds: Sequence[dict],
    attempts: Sequence[dict],
    out_dir: Path,
    stem: str = "clutter_removal",
    reference: str = "rgbgrasp",
    method_order: Sequence[str] = (),
    command: str | None = None,
) -> tuple[Path, list[Path]]:
    """Every table and plot of committed `rounds` / `attempts` under `out_dir`: `<stem>` (a row
    per cell, then the paper's form, methods in `method_order`), `<stem>_outcomes`,
    `<stem>_paired` (when `reference` has something to be compared with),
    `<stem>_seconds_by_machine` (when several machines added rounds) and the PNGs; `command`
    is the command the tables record (default: this process's). Returns (the main table's
    JSON, the plots)."""
    rows = summarize(rounds, attempts)
    machine = machines_of(rounds)
    degrees = view_ranges(rounds)
    path = write_results(
        stem,
        rows,
        "Clutter removal",
        out_dir=out_dir,
        notes=CI_NOTE
        + "\n\n## In the paper's form\n\n"
        + paper_form_tables(rows, method_order, degrees),
        machine=machine,
        command=command,
    )
    write_results(
        f"{stem}_outcomes",
        outcomes(attempts),
        "Clutter removal: how the decisions ended",
        out_dir=out_dir,
        notes="Fractions of each row's decisions (count); `first`: the first decision of a "
        "round, `later`: the others.",
        machine=machine,
        command=command,
    )
    paired = paired_comparisons(rounds, reference)
    if paired:
        write_results(
            f"{stem}_paired",
            paired,
            "Clutter removal: paired differences on the same scenes",
            out_dir=out_dir,
            notes="Differences a - b of success and declutter rate (fractions) over the rounds "
            "both cells played on the same seeded scene, with 95 % intervals [lower, upper]: "
            "Newcombe's square-and-add (MOVER) of the two rates' intervals with the "
            "correlation of their paired rounds, inside [-1, 1]; a difference whose interval "
            "excludes 0 is significant.",
            machine=machine,
            command=command,
        )
    if len({machine_of(r) for r in rounds}) > 1:
        write_results(
            f"{stem}_seconds_by_machine",
            seconds_by_machine(rounds, attempts),
            "Clutter removal: seconds per decision on each machine",
            out_dir=out_dir,
            notes="The main table's times pool every machine that added rounds; here each "
            "machine's own, pooled over scenes and materials. Compare times within a machine.",
            machine=machine,
            command=command,
        )
    return path, write_plots(rows, out_dir, stem, paired, degrees)


def method_order(run_dirs: Sequence[Path]) -> list[str]:
    """The policies of the runs' configs, in config order, each once (a directory without a
    readable config adds none)."""
    names: list[str] = []
    for run_dir in run_dirs:
        try:
            names += load_config(run_dir).policy_names
        except (OSError, ValueError, TypeError, KeyError):
            continue
    return list(dict.fromkeys(names))


def write_summary(run_dir: Path) -> None:
    """Write a run directory's `summary*` tables and plots (committed rounds only)."""
    rounds, attempts = load_runs([run_dir])
    if rounds:
        write_report(rounds, attempts, run_dir, "summary", method_order=method_order([run_dir]))
