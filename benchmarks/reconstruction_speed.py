"""Seconds and depth RMSE of the agent's NeRF reconstruction at one and two torch threads,
for this checkout and, optionally, a reference commit measured in the same run.

Issue 24's speed targets: at most 15 s per decision with one thread, at most 10 s for one agent
given both cores, with a depth RMSE no worse. Each configuration runs
`benchmarks.nerf_reconstruction` (the `rgbgrasp` preset, the default 300 steps, the same
seeded env scenes: pile and packed, diffuse and mixed, the approach trajectory) in a process of
its own; `--reference REV` also runs the code of commit REV (from a git worktree, on this
install) so the speed-up is a ratio within one run. The codes and thread counts take turns
cell by cell, so that a slow spell of a shared machine falls on all of them alike. Run it on
an otherwise idle machine.

    python -m benchmarks.reconstruction_speed --reference 54f8415 --scenes 1

Rows (`benchmarks/results/reconstruction_speed.{json,md}`): per code x threads, the
mean `train_s` (the trainer's construction, the views with their prior maps and the steps: what
the agent waits for after the capture, less the ~1 s cloud), the mean depth RMSE (m) and both
as ratios to the reference at the same thread count; per-scene lines in the `_scenes.jsonl`.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from benchmarks.results_file import RESULTS_DIR, write_results

ROOT = Path(__file__).resolve().parent.parent


CELLS = (("pile", "diffuse"), ("pile", "mixed"), ("packed", "diffuse"), ("packed", "mixed"))


def run_cell(
    code: Path, threads: int, cell: tuple[str, str], args: argparse.Namespace, out: Path
) -> list[dict]:
    """The per-scene lines of one `nerf_reconstruction` run of the code at `code` on one
    cell's seeded scenes."""
    kind, materials = cell
    command = [
        sys.executable,
        "-m",
        "benchmarks.nerf_reconstruction",
        "--source",
        "env",
        "--scenes",
        str(args.scenes),
        "--kinds",
        kind,
        "--materials",
        materials,
        "--trajectories",
        "approach",
        "--presets",
        "rgbgrasp",
        "--budget",
        "1000",
        "--max-steps",
        str(args.steps),
        "--threads",
        str(threads),
        "--out",
        str(out),
    ]
    env = {**os.environ, "PYTHONPATH": str(code)}
    subprocess.run(command, cwd=code, env=env, check=True, stdout=subprocess.DEVNULL)
    with open(out.with_name(out.stem + "_scenes.jsonl")) as f:
        return [json.loads(line) for line in f if line.strip()]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--reference", help="a commit to measure beside the working tree")
    ap.add_argument("--scenes", type=int, default=1, help="seeded scenes per cell (4 cells)")
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--out", type=Path, default=RESULTS_DIR)
    args = ap.parse_args()
    codes = {"working tree": ROOT}
    worktree = None
    if args.reference:
        worktree = Path(tempfile.mkdtemp()) / "reference"
        subprocess.run(
            ["git", "worktree", "add", "-q", "--detach", str(worktree), args.reference],
            cwd=ROOT,
            check=True,
        )
        codes = {args.reference: worktree, **codes}
    configs = [(label, threads) for threads in (1, 2) for label in codes]
    scenes: list[dict] = []
    try:
        for code in codes.values():  # the C++ kernel's one-time build is not timed
            warm = "from rgbgrasp_agent.nerf.encodings import load_kernel; load_kernel()"
            env = {**os.environ, "PYTHONPATH": str(code)}
            subprocess.run([sys.executable, "-c", warm], cwd=code, env=env, check=True)
        with tempfile.TemporaryDirectory() as tmp:
            for c, cell in enumerate(CELLS):
                for i, (label, threads) in enumerate(configs):
                    print(f"{'/'.join(cell)}: {label}, {threads} thread(s)", flush=True)
                    out = Path(tmp) / f"cell{c}_config{i}.json"
                    for line in run_cell(codes[label], threads, cell, args, out):
                        scenes.append({"code": label, "threads": threads, **line})
                        print(json.dumps(scenes[-1]), flush=True)
    finally:
        if worktree is not None:
            subprocess.run(["git", "worktree", "remove", "--force", str(worktree)], cwd=ROOT)
            shutil.rmtree(worktree.parent, ignore_errors=True)
    rows = []
    for label, threads in configs:
        mine = [x for x in scenes if x["code"] == label and x["threads"] == threads]
        rows.append(
            {
                "code": label,
                "threads": threads,
                "scenes": len(mine),
                "steps": args.steps,
                "train_s": float(np.mean([x["train_s"] for x in mine])),
                "depth_rmse_m": float(np.mean([x["depth_rmse_m"] for x in mine])),
            }
        )
    base = {r["threads"]: r for r in rows if r["code"] == args.reference}
    for r in rows:
        ref = base.get(r["threads"])
        if ref is not None:
            r["train_s_vs_reference"] = r["train_s"] / ref["train_s"]
            r["depth_rmse_vs_reference"] = r["depth_rmse_m"] / ref["depth_rmse_m"]
    args.out.mkdir(parents=True, exist_ok=True)
    with open(args.out / "reconstruction_speed_scenes.jsonl", "w") as f:
        for line in scenes:
            f.write(json.dumps(line) + "\n")
    path = write_results(
        "reconstruction_speed",
        rows,
        "NeRF reconstruction: seconds and depth RMSE at one and two threads",
        args.out,
        notes="train_s: mean over the scenes of the NerfTrainer's construction, add_views (with "
        "the prior maps) and the steps; one line per scene in reconstruction_speed_scenes.jsonl.",
    )
    print(path.with_suffix(".md").read_text())


if __name__ == "__main__":
    main()
