"""Seconds and depth RMSE of the agent's NeRF reconstruction at one and two torch threads,
for this checkout and, optionally, a reference commit measured in the same run.

Issue 24's speed targets: at most 15 s per decision with one thread, at most 10 s for one agent
given both cores, with a depth RMSE no worse. Each configuration runs
`benchmarks.reconstruction.nerf_reconstruction` (the `rgbgrasp` preset, the default 300 steps, the
same seeded env scenes: pile and packed, diffuse and mixed, the approach trajectory) in a process of
its own; `--reference REV` also runs the code of commit REV (from a git worktree, on this
install) so the speed-up is a ratio within one run. The codes and thread counts take turns
cell by cell, so that a slow spell of a shared machine falls on all of them alike. Run it on
an otherwise idle machine.

    python -m benchmarks.speed.reconstruction_speed --reference 54f8415 --scenes 1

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
from rgbgrasp_env.protocol.records import read_jsonl
from rgbgrasp_env.protocol.statistics import paired_mean_difference, round4

ROOT = Path(__file__).resolve().parents[2]


SCENES_FILE = "reconstruction_speed_scenes.jsonl"

WARM_KERNELS = """
try:
    from rgbgrasp_agent.nerf.kernels import warm_kernels
except ImportError:  # code from before the fused MLPs: the hash grid's kernel only
    from rgbgrasp_agent.nerf.encodings import load_kernel as warm_kernels
warm_kernels()
"""
"""Builds a code's kernels in a process of their own, before any timed fit."""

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
        "benchmarks.reconstruction.nerf_reconstruction",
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
    return read_jsonl(out.with_name(out.stem + "_scenes.jsonl"))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--reference", help="a commit to measure beside the working tree")
    ap.add_argument("--scenes", type=int, default=1, help="seeded scenes per cell (4 cells)")
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--out", type=Path, default=RESULTS_DIR)
    ap.add_argument(
        "--report-only",
        action="store_true",
        help=f"remake the tables from --out's {SCENES_FILE} (the run's command is kept)",
    )
    args = ap.parse_args()
    if args.report_only:
        scenes = read_jsonl(args.out / SCENES_FILE)
        logged = json.loads((args.out / "reconstruction_speed.json").read_text())
        reference = next((x["code"] for x in scenes if x["code"] != "working tree"), None)
        report(scenes, reference, scenes[0]["steps"], args.out, command=logged["command"])
        return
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
        for code in codes.values():  # the C++ kernels' one-time build is not timed
            warm = WARM_KERNELS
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
    args.out.mkdir(parents=True, exist_ok=True)
    with open(args.out / SCENES_FILE, "w") as f:
        for line in scenes:
            f.write(json.dumps(line) + "\n")
    report(scenes, args.reference, args.steps, args.out)


def _metres(value: float) -> float:
    return round(value, 6)  # micrometres: a paired difference of a tenth of a millimetre shows


def summary_rows(scenes: list[dict], reference: str | None, steps: int) -> list[dict]:
    """Per code x threads: mean seconds and depth RMSE over the scenes, and against the
    reference at the same thread count on the same scenes: both as ratios of the means, and the
    depth RMSE as a paired difference (m) with its 95 % interval."""
    configs = list(dict.fromkeys((x["code"], x["threads"]) for x in scenes))
    configs.sort(key=lambda c: (c[1], c[0] != reference))

    def by_scene(label: str, threads: int) -> dict[tuple, dict]:
        return {
            (x["scene"], x["materials"], x["seed"]): x
            for x in scenes
            if x["code"] == label and x["threads"] == threads
        }

    rows = []
    for label, threads in configs:
        mine = by_scene(label, threads)
        row = {
            "code": label,
            "threads": threads,
            "scenes": len(mine),
            "steps": steps,
            "train_s": round(float(np.mean([x["train_s"] for x in mine.values()])), 2),
            "depth_rmse_m": _metres(float(np.mean([x["depth_rmse_m"] for x in mine.values()]))),
        }
        base = by_scene(reference, threads) if reference not in (None, label) else {}
        shared = [k for k in mine if k in base]
        if shared:
            ref_s = np.mean([base[k]["train_s"] for k in shared])
            ref_rmse = np.mean([base[k]["depth_rmse_m"] for k in shared])
            diff, interval = paired_mean_difference(
                [mine[k]["depth_rmse_m"] for k in shared], [base[k]["depth_rmse_m"] for k in shared]
            )
            row.update(
                train_s_vs_reference=round4(
                    float(np.mean([mine[k]["train_s"] for k in shared])) / ref_s
                ),
                depth_rmse_vs_reference=round4(
                    float(np.mean([mine[k]["depth_rmse_m"] for k in shared])) / ref_rmse
                ),
                depth_rmse_diff_m=_metres(diff),
                depth_rmse_diff_ci95=None if interval is None else [_metres(v) for v in interval],
            )
        rows.append(row)
    return rows


def report(scenes: list[dict], reference: str | None, steps: int, out: Path, command=None):
    path = write_results(
        "reconstruction_speed",
        summary_rows(scenes, reference, steps),
        "NeRF reconstruction: seconds and depth RMSE at one and two threads",
        out,
        notes="train_s: mean over the scenes of the NerfTrainer's construction, add_views (with "
        "the prior maps) and the steps; `depth_rmse_diff_m`: the code's minus the reference's "
        "on the same scenes, with its 95 % interval (Student's t over the scenes); one line "
        f"per scene in {SCENES_FILE}.",
        command=command,
    )
    print(path.with_suffix(".md").read_text())


if __name__ == "__main__":
    main()
