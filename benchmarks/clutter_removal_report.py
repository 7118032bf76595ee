"""Tables from clutter-removal run directories: success rate, declutter rate, their 95 %
confidence intervals over rounds (inside [0, 1]), depth RMSE and seconds per stage, one row per
cell.

    python -m benchmarks.clutter_removal_report runs/clutter_removal/<run> [<run> ...] \\
        [--out DIR] [--name clutter_removal]
    python -m benchmarks.clutter_removal_report benchmarks/results/runs/approach_nerf/ \
        benchmarks/results/runs/approach_rgbd/ benchmarks/results/runs/view_ranges/ --publish

By default the tables go into the first run directory given (into `runs/report/` when that one
lies in the committed `benchmarks/results/`); `--out DIR` puts them elsewhere, and `--publish`
rebuilds the published tables in `benchmarks/results/` (what `benchmarks/scripts/paper_tables.sh`
does; they record it as `--out benchmarks/results --name <name>`, the same thing spelled out,
so that a rebuild from the same rounds leaves them byte for byte).

Only committed rounds count (a line in `rounds.jsonl`); a round found in several run directories
counts once (the first directory given wins). The definitions of SR, DR and the 95 % intervals
(Korn and Graubard's Wilson interval over rounds) are `rgbgrasp_env.protocol.statistics`'s.
Besides `<name>.json` / `<name>.md`
(`benchmarks.results_file`; the Markdown ends with the same figures in the paper's form,
`benchmarks.report.tables`), it writes `<name>_outcomes.{json,md}` (how each cell's decisions
ended, success or each failure reason, as fractions, split into a round's first decision and the
later ones), `<name>_paired.{json,md}` (SR/DR differences between methods, and between view
ranges, over the rounds they played on the same scenes, with paired 95 % intervals),
`<name>_seconds_by_machine.{json,md}` when several machines added rounds (the stage times of
each method on each machine, so that no time mixes two machines) and draws `<name>_sr_dr.png`,
`<name>_paired.png` and, for circular trajectories, `<name>_rmse_view_range.png` (depth RMSE
against view range, the view range as the rounds recorded it).
"""

from __future__ import annotations

import argparse
import shlex
from collections.abc import Sequence
from pathlib import Path

from benchmarks.report import method_order, write_report
from benchmarks.results_file import RESULTS_DIR
from rgbgrasp_env.protocol.records import load_runs
from rgbgrasp_env.protocol.run_dir import AnotherConfigError, check_pooled_policies

ROOT = Path(__file__).resolve().parent.parent
UNCOMMITTED_DIR = Path("runs") / "report"
"""Where the tables of committed run directories go when no --out is given (relative to the
current directory)."""
DEFAULT_NAME = "clutter_removal"


def output_dir(run_dirs: Sequence[Path], out: Path | None, publish: bool) -> Path:
    """Where the tables go: `RESULTS_DIR` with --publish, else `out`, else the first run
    directory unless it lies in `RESULTS_DIR` (committed), then `UNCOMMITTED_DIR`."""
    if publish:
        return RESULTS_DIR
    if out is not None:
        return out
    first = Path(run_dirs[0]).resolve()
    return UNCOMMITTED_DIR if first.is_relative_to(RESULTS_DIR.resolve()) else Path(run_dirs[0])


def published_command(argv: Sequence[str], name: str) -> str:
    """The command the published tables record: `--publish` spelled out."""
    kept = [a for a in argv if a != "--publish"]
    out = ["--out", str(RESULTS_DIR.relative_to(ROOT)), "--name", name]
    if "--name" in kept:  # keep the order as typed: the spelled-out options replace --name
        i = kept.index("--name")
        del kept[i : i + 2]
    return " ".join(
        ["python", "-m", "benchmarks.clutter_removal_report", *map(shlex.quote, kept), *out]
    )


def main(argv: Sequence[str] | None = None) -> None:
    import sys

    parser = argparse.ArgumentParser(
        prog="rgbgrasp-report",
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("run_dirs", nargs="+", type=Path, help="run directories to pool")
    where = parser.add_mutually_exclusive_group()
    where.add_argument(
        "--out",
        type=Path,
        default=None,
        help="where the tables go (default: the first run dir; ./runs/report for a committed one)",
    )
    where.add_argument(
        "--publish",
        action="store_true",
        help=f"rebuild the published tables in {RESULTS_DIR.relative_to(ROOT)}/",
    )
    parser.add_argument("--name", default=DEFAULT_NAME, help="file stem of the tables")
    parser.add_argument(
        "--reference", default="rgbgrasp", help="method the paired table compares the others to"
    )
    argv = list(sys.argv[1:] if argv is None else argv)
    args = parser.parse_args(argv)
    try:
        warnings = check_pooled_policies(args.run_dirs)
    except AnotherConfigError as error:
        raise SystemExit(str(error)) from None
    for warning in warnings:
        print(warning, file=sys.stderr, flush=True)
    rounds, attempts = load_runs(args.run_dirs)
    if not rounds:
        raise SystemExit("no committed rounds in " + ", ".join(map(str, args.run_dirs)))
    out = output_dir(args.run_dirs, args.out, args.publish)
    command = published_command(argv, args.name) if args.publish else None
    order = method_order(args.run_dirs)
    path, plots = write_report(
        rounds, attempts, out, args.name, args.reference, method_order=order, command=command
    )
    print(path.with_suffix(".md").read_text())
    print(f"tables: {out}/{args.name}*.md; plots: " + ", ".join(map(str, plots)))


if __name__ == "__main__":
    main()
