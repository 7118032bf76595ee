"""Time the built-in grasp detector on synthetic clutter clouds of 10k to 100k points.

Each scene is a pile of random boxes, cylinders and spheres on the table of the default
workspace, sampled with 1.5 mm noise (as a fused depth or NeRF cloud would be). Every size is
detected `--repeats` times after one warm-up call; the table reports the median wall-clock and
process CPU time per call, so a shared machine's load shows as the gap between the two.

    python -m benchmarks.speed.grasp_detector_speed   # writes results/grasp_detector_speed.*
    python -m benchmarks.speed.grasp_detector_speed --repeats 3 --points 50000
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

from benchmarks.results_file import RESULTS_DIR
from rgbgrasp_agent.grasping import make_detector
from rgbgrasp_agent.grasping.synthetic import Primitive, sample_scene
from rgbgrasp_task.workspace import Workspace


def clutter_scene(num_objects: int, rng: np.random.Generator, workspace: Workspace) -> list:
    """`num_objects` primitives at least 7 cm apart inside the workspace's footprint."""
    lower = np.asarray(workspace.lower)
    shapes: list[Primitive] = []
    centres: list[np.ndarray] = []
    while len(shapes) < num_objects:
        xy = lower[:2] + 0.04 + rng.uniform(0, workspace.size - 0.08, 2)
        if any(np.linalg.norm(xy - c) < 0.07 for c in centres):
            continue
        kind = rng.choice(["box", "cylinder", "sphere"])
        if kind == "box":
            size = tuple(rng.uniform([0.025, 0.03, 0.03], [0.06, 0.10, 0.08]))
        elif kind == "cylinder":
            size = (rng.uniform(0.015, 0.035), rng.uniform(0.04, 0.12))
        else:
            size = (rng.uniform(0.02, 0.035),)
        shapes.append(
            Primitive(str(kind), size, (float(xy[0]), float(xy[1])), rng.uniform(0, np.pi))
        )
        centres.append(xy)
    return shapes


def machine() -> str:
    cpu = platform.processor() or "unknown CPU"
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    system = f"{platform.system()} {platform.machine()}"
    return f"{cpu}, {cores} cores available, {system}, numpy {np.__version__}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--points", type=int, nargs="+", default=[10000, 50000, 100000])
    parser.add_argument("--objects", type=int, default=8, help="primitives in the pile")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=RESULTS_DIR)
    args = parser.parse_args()

    workspace = Workspace()
    detector = make_detector("antipodal")
    rng = np.random.default_rng(args.seed)
    shapes = clutter_scene(args.objects, rng, workspace)
    rows = []
    for n in args.points:
        scene_rng = np.random.default_rng(args.seed + n)
        # Oversample: table points under the objects are dropped; then keep exactly n.
        cloud = sample_scene(shapes, int(1.2 * n), scene_rng, noise_std=0.0015)
        cloud = cloud[scene_rng.choice(len(cloud), size=min(n, len(cloud)), replace=False)]
        detector.detect_points(cloud, workspace)  # warm-up: imports, allocator
        wall, cpu = [], []
        for _ in range(args.repeats):
            w0, c0 = time.perf_counter(), time.process_time()
            grasps = detector.detect_points(cloud, workspace)
            wall.append(time.perf_counter() - w0)
            cpu.append(time.process_time() - c0)
        row = {
            "points": int(len(cloud)),
            "objects": args.objects,
            "repeats": args.repeats,
            "wall_s_median": round(float(np.median(wall)), 4),
            "wall_s_max": round(float(np.max(wall)), 4),
            "cpu_s_median": round(float(np.median(cpu)), 4),
            "grasps": len(grasps),
            "best_score": round(grasps[0].score, 3) if grasps else None,
            "load_avg_1min": round(os.getloadavg()[0], 2),
        }
        rows.append(row)
        print(
            f"{row['points']:>7d} points: wall {row['wall_s_median']:.3f} s (max "
            f"{row['wall_s_max']:.3f}), cpu {row['cpu_s_median']:.3f} s, {row['grasps']} grasps"
        )

    result = {
        "command": "python " + " ".join([Path(sys.argv[0]).as_posix(), *sys.argv[1:]]),
        "machine": machine(),
        "date": datetime.date.today().isoformat(),
        "rows": rows,
    }
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "grasp_detector_speed.json").write_text(json.dumps(result, indent=2) + "\n")
    lines = [
        "# Grasp detector speed (built-in `antipodal`)",
        "",
        f"Command: `{result['command']}`  ",
        f"Machine: {result['machine']}  ",
        f"Date: {result['date']}",
        "",
        "| points | objects | wall median (s) | wall max (s) | CPU median (s) | grasps | load |",
        "|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(
            f"| {r['points']} | {r['objects']} | {r['wall_s_median']:.3f} | {r['wall_s_max']:.3f} "
            f"| {r['cpu_s_median']:.3f} | {r['grasps']} | {r['load_avg_1min']} |"
        )
    (args.out / "grasp_detector_speed.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
