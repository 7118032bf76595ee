"""Why grasps failed: the logged grasps of clutter-removal runs replayed in their seeded scenes
and set against the true object surfaces.

    python -m benchmarks.clutter_removal_failures benchmarks/results/runs/approach_nerf \\
        benchmarks/results/runs/approach_rgbd --out runs/failures --workers 2

A thin command line over `rgbgrasp_env.protocol.diagnosis` (its docstring defines the kinds):
every executed grasp of a committed round is executed again (the protocol's replay: the seeded
scene and the logged grasps, no reconstruction), and in the state the agent decided in, points
sampled on the visual surfaces of the objects still present are tested against the hand at the
grasp: `hand_hits_object`, else `closes_on_nothing`, else `object_between_fingers`.

By default only the scenes every selected method played in a scene / materials / trajectory
are used, so that the methods' rows compare the same scenes (`--all-rounds` takes them all).
The diagnoses go to `<out>/grasp_diagnoses.jsonl` as rounds finish, one line per round, so a
crash can tear only a whole round, which a rerun replays again; the rounds already there it
skips. The summary, one row per cell, goes to `<results>/<name>.{json,md}` (by default
`benchmarks/results/clutter_removal_failures`): failures by kind as fractions of the cell's
executed grasps, and the success rate by the target's material. Replays that end otherwise
than logged (poses are logged rounded to 1e-6) are cut at the first such step and counted.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from benchmarks.results_file import RESULTS_DIR, write_results
from rgbgrasp_env.protocol.diagnosis import (
    PENETRATION_M,
    diagnose_runs,
    summarize_diagnoses,
)

NOTES = (
    "Per cell, over the scenes every method listed played: `grasps` executed grasps, their "
    "`success_rate`; `failed_<kind>`: failed grasps of each kind as a fraction of the executed "
    "grasps (the three add up to 1 - success_rate): `hand_hits_object` (true surface more "
    f"than {PENETRATION_M * 1000:g} mm inside a finger or the casing at the grasp or on its "
    "way in: the cloud missed or misplaced it), `closes_on_nothing` (else, no true surface "
    "between the fingers: the cloud showed one there), `object_between_fingers` (a clear path "
    "and an object between the fingers, failed anyway); `<material>_grasps` / "
    "`<material>_success_rate`: grasps whose target (the object with most true surface "
    "between the fingers) has that material, and how many of them succeeded; `replays_cut`: "
    "replayed steps that ended otherwise than logged (the replay of that round stops there). "
    "See `benchmarks/clutter_removal_failures.py`."
)


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog="rgbgrasp-diagnose",
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("run_dirs", type=Path, nargs="+")
    parser.add_argument("--methods", nargs="+", help="only these methods (default: all)")
    parser.add_argument("--all-rounds", action="store_true", help="not only the common scenes")
    parser.add_argument(
        "--out", type=Path, default=Path("runs/failures"), help="replay records (./runs/failures)"
    )
    parser.add_argument(
        "--results",
        type=Path,
        default=RESULTS_DIR,
        help=f"where the tables go (the committed {RESULTS_DIR.parent.name}/{RESULTS_DIR.name})",
    )
    parser.add_argument("--name", default="clutter_removal_failures")
    parser.add_argument("--workers", type=int, default=1)
    args = parser.parse_args(argv)
    for run_dir in args.run_dirs:
        if not (run_dir / "config.json").is_file():
            sys.exit(f"{run_dir} is not a benchmark run directory (no config.json)")
    records = diagnose_runs(
        args.run_dirs, args.out, args.methods, not args.all_rounds, args.workers
    )
    rows = summarize_diagnoses(records)
    path = write_results(args.name, rows, "Clutter removal: why grasps failed", args.results, NOTES)
    print(path.with_suffix(".md").read_text())


if __name__ == "__main__":
    main()
