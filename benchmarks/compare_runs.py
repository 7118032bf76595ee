"""Whether a rerun made the records of a reference run, bit for bit, round by round.

    python -m benchmarks.compare_runs REFERENCE_RUN_DIR RERUN_DIR [--out DIR --name NAME]

Compares the committed rounds both run directories hold (times and machines left out) and
prints, per method, how many rounds are identical; for the others, the first attempt that
differs and the stage it differs at (`rgbgrasp_env.protocol.compare`: observation, cloud, grasp,
outcome). With `--out`, writes `<name>.json` / `<name>.md` there (one row per round). Exits 1
when any round differs, when the rerun lacks a committed round of the reference, or when the
two hold different configs (each said in a line).
"""

from __future__ import annotations

import argparse
from collections import Counter
from collections.abc import Sequence
from pathlib import Path

from benchmarks.results_file import write_results
from rgbgrasp_env.protocol.compare import compare_runs, comparison_problems


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog="rgbgrasp-compare",
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("reference", type=Path, help="the run directory taken as logged")
    parser.add_argument("rerun", type=Path, help="the run directory that reran its rounds")
    parser.add_argument("--out", type=Path, default=None, help="write the rows here")
    parser.add_argument("--name", default="same_records", help="file stem under --out")
    args = parser.parse_args(argv)
    for run_dir in (args.reference, args.rerun):
        if not (run_dir / "rounds.jsonl").is_file():
            parser.error(f"{run_dir} is not a run directory (no rounds.jsonl)")
    try:
        comparison = compare_runs(args.reference, args.rerun)
    except (OSError, ValueError) as error:
        raise SystemExit(f"{parser.prog}: error: {error}") from None
    rows = comparison.rows
    if not rows:
        parser.error("the two run directories share no committed round")
    same, total = Counter(), Counter()
    for row in rows:
        total[row["method"]] += 1
        same[row["method"]] += row["identical"]
    for method in sorted(total):
        print(f"{method}: {same[method]} of {total[method]} rounds identical")
    for row in rows:
        if not row["identical"]:
            print(
                f"  {row['method']} {row['scene']} {row['materials']} {row['trajectory']} round "
                f"{row['round']}: attempt {row['first_different_attempt']} differs at "
                f"{row['first_different_stage']}"
            )
    if args.out is not None:
        title = f"Records of {args.rerun} against {args.reference}"
        write_results(args.name, rows, title, args.out)
    for line in comparison_problems(comparison):
        print(line)
    if not comparison.identical:
        raise SystemExit(1)


if __name__ == "__main__":
    main()
