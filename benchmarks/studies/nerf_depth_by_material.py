"""Where each depth readout of a NeRF variant's fits lies against the true surfaces, by the
material of the surface a pixel sees: on the decision benchmark's frozen states.

    python -m benchmarks.studies.nerf_depth_by_material --variants rgbgrasp-rerun rgbgrasp-seed-2
    python -m benchmarks.studies.nerf_depth_by_material --variants rgbgrasp --cells pile:mixed \
        --states 2 --out /tmp/dm

For each state of each `--cells` cell (the first `--states` of the pool's order), the state is
restored in an environment of the decision run's own settings (`decision_states.restore`), the
variant's policy (its spec in the run's `variants.json`, built as the benchmark builds it)
reconstructs the views, and every view is rendered at the cloud's pixel stride
(`NerfReconstruction.cloud_renders`). With a `fit_cache` in the variant's options the fits the
benchmark trained are loaded, not trained again (a fit that is not there is trained, and takes
a NeRF's time).

Each pixel whose true ray (`gt_depth`, `gt_segmentation`) ends on an object, or on the table
inside the workspace, is counted under that surface's material (`table`, `diffuse`, `specular`,
`transparent`) for each readout: the ray's `median`, `expected` and `first-opaque` depth
(`nerf.model.DEPTH_KEYS`; a ray less opaque than `DEPTH_MIN_ACCUMULATION` has none), and
`cloud`, the depth the variant's cloud is made of (its own readout and opacity floor:
`NerfReconstruction.cloud_depth`). Rows per (variant, scene, materials, surface, readout), and
over all cells: `pixels`, `no_depth` (share with no depth), `mae_m` (mean absolute error of the
others, metres), `behind_share` / `front_share` (share more than `OFF_M` = 1 cm behind the true
surface, as a ray that sees through glass to the table, or in front of it, as a floater or a
silhouette that spreads). Per-state sums go to `<--out>/nerf_depth_by_material_states.jsonl` as
each state finishes; a rerun skips the (variant, state) pairs there.
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.decision.run_dir import (
    RUN_DIR,
    STATES_FILE,
    load_run_config,
    read_variant_specs,
)
from benchmarks.results_file import RESULTS_DIR, write_results
from rgbgrasp_env.protocol import PolicySpec, RoundRunner, read_jsonl
from rgbgrasp_env.protocol.decision_states import ALL, DecisionState, read_states, restore
from rgbgrasp_env.protocol.executors import share_cores
from rgbgrasp_env.protocol.records import machine_description, reopen_jsonl
from rgbgrasp_env.protocol.statistics import round4
from rgbgrasp_task.frames import backproject

NAME = "nerf_depth_by_material"
STATES_LOG = f"{NAME}_states.jsonl"
OFF_M = 0.01
"""A depth more than this (metres) behind or in front of the true surface is "off"."""
RAW_READOUTS = ("median", "expected", "first-opaque")
READOUTS = (*RAW_READOUTS, "cloud")
SURFACES = ("table", "diffuse", "specular", "transparent")
SUMS = ("pixels", "depth", "abs_error", "behind", "front")
"""Per (surface, readout) of a state: pixels, those with a depth, their summed absolute error
(m), those more than `OFF_M` behind and in front."""


def surface_of_pixels(seg: np.ndarray, materials: Sequence[str]) -> np.ndarray:
    """(h, w) surface names of a segmentation map (0: the table, 1 + i: object i)."""
    names = np.array(["table", *materials], dtype=object)
    return names[seg]


def state_sums(reconstruction: Any, info: Mapping[str, Any], workspace: Any) -> dict:
    """{surface: {readout: SUMS}} of one reconstruction against the true depth of its views."""
    from rgbgrasp_agent.nerf.model import DEPTH_KEYS, DEPTH_MIN_ACCUMULATION

    stride = reconstruction.cloud_stride
    sums = {s: {r: [0, 0, 0.0, 0, 0] for r in READOUTS} for s in SURFACES}
    renders = reconstruction.cloud_renders()
    for i, (render, pose) in enumerate(zip(renders, reconstruction.cam2world_cv, strict=True)):
        true = np.asarray(info["gt_depth"][i])[::stride, ::stride]
        surface = surface_of_pixels(
            np.asarray(info["gt_segmentation"][i])[::stride, ::stride], info["object_materials"]
        )
        seen = true > 0
        inside = np.zeros_like(seen)
        # the table top lies at the workspace's floor: a few millimetres of slack
        points = backproject(true, pose, reconstruction.intrinsic_cv, stride)
        inside[seen] = workspace.contains(points, margin=0.005)
        keep = seen & ((surface != "table") | inside)
        readouts = {
            r: np.where(
                render["accumulation"] >= DEPTH_MIN_ACCUMULATION, render[DEPTH_KEYS[r]], 0.0
            )
            for r in RAW_READOUTS
        }
        readouts["cloud"] = reconstruction.cloud_depth(render, pose)
        for name in SURFACES:
            mask = keep & (surface == name)
            if not mask.any():
                continue
            for r, depth in readouts.items():
                d, t = depth[mask], true[mask]
                has = d > 0
                error = d[has] - t[has]
                row = sums[name][r]
                row[0] += int(mask.sum())
                row[1] += int(has.sum())
                row[2] += float(np.abs(error).sum())
                row[3] += int((error > OFF_M).sum())
                row[4] += int((error < -OFF_M).sum())
    return sums


def measure(
    specs: Mapping[str, PolicySpec],
    todo: Sequence[tuple[str, DecisionState]],
    config: Any,
    log: Path,
    threads: int,
) -> None:
    """Append a line per (variant, state) of `todo` to `log` as each finishes."""
    share_cores(threads)
    runner = RoundRunner(config)
    policies: dict[str, Any] = {}
    try:
        with open(log, "a") as f:
            for count, (name, state) in enumerate(todo, 1):
                start = time.perf_counter()
                env = runner.env(*state.cell)
                if name not in policies:
                    policies[name] = specs[name].build(env.unwrapped.workspace, env.unwrapped.hand)
                reconstructor = getattr(policies[name], "reconstructor", None)
                if not callable(getattr(reconstructor, "reconstruct", None)):
                    raise SystemExit(f"variant {name!r} has no reconstructor to study")
                obs, info = restore(env, state)
                reconstruction = reconstructor.reconstruct(obs)
                if not callable(getattr(reconstruction, "cloud_renders", None)):
                    raise SystemExit(f"variant {name!r} does not reconstruct a NeRF")
                line = {
                    "variant": name,
                    "state": state.id,
                    "scene": state.scene,
                    "materials": state.materials,
                    "reused": bool(getattr(reconstruction, "reused", False)),
                    "sums": state_sums(reconstruction, info, env.unwrapped.workspace),
                    "wall_s": round(time.perf_counter() - start, 2),
                    "machine": machine_description(),
                }
                f.write(json.dumps(line) + "\n")
                f.flush()
                loaded = "fit loaded" if line["reused"] else "fit trained"
                print(f"[{count}/{len(todo)}] {name} {state.id}: {loaded}, "
                      f"{line['wall_s']:.1f} s", flush=True)  # fmt: skip
    finally:
        runner.close()


def rows_of(lines: Sequence[Mapping[str, Any]]) -> list[dict]:
    """Per (variant, cell, surface, readout) and over all cells: the figures of the sums."""
    variants = list(dict.fromkeys(x["variant"] for x in lines))
    cells = [*dict.fromkeys((x["scene"], x["materials"]) for x in lines), (ALL, ALL)]
    rows = []
    for variant in variants:
        for scene, materials in cells:
            group = [
                x
                for x in lines
                if x["variant"] == variant
                and (scene, materials) in ((ALL, ALL), (x["scene"], x["materials"]))
            ]
            if not group:
                continue
            for surface in SURFACES:
                for readout in READOUTS:
                    total = np.sum([x["sums"][surface][readout] for x in group], axis=0)
                    pixels, depth, abs_error, behind, front = total
                    if pixels == 0:
                        continue
                    rows.append(
                        {
                            "variant": variant,
                            "scene": scene,
                            "materials": materials,
                            "states": len(group),
                            "surface": surface,
                            "readout": readout,
                            "pixels": int(pixels),
                            "no_depth": round4(1.0 - depth / pixels),
                            "mae_m": round(abs_error / depth, 5) if depth else None,
                            "behind_share": round4(behind / pixels),
                            "front_share": round4(front / pixels),
                        }
                    )
    return rows


NOTES = (
    "Per pixel of the cloud's stride whose true ray ends on an object or on the table inside "
    "the workspace, by that surface's material: `no_depth` (share of pixels the readout gives "
    "no depth), `mae_m` (mean absolute error of the others, m), `behind_share` / `front_share` "
    f"(share of pixels more than {OFF_M:g} m behind / in front of the true surface). Readouts: "
    "the ray's median, expected and first-opaque depth (no depth below the opacity "
    "`DEPTH_MIN_ACCUMULATION`), and `cloud`, what the variant's cloud is made of. "
    "See `benchmarks/studies/nerf_depth_by_material.py`."
)


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.studies.nerf_depth_by_material",
        description=__doc__.split("\n\n")[0],
    )
    parser.add_argument("--variants", nargs="+", required=True, help="NeRF variants of --run")
    parser.add_argument("--run", type=Path, default=RUN_DIR, help="decision run (%(default)s)")
    parser.add_argument("--states-file", type=Path, default=STATES_FILE, help="(%(default)s)")
    parser.add_argument(
        "--cells",
        nargs="+",
        default=["pile:diffuse", "pile:mixed", "packed:diffuse", "packed:mixed"],
        help="SCENE:MATERIALS cells (%(default)s)",
    )
    parser.add_argument("--states", type=int, default=9, help="states per cell (%(default)s)")
    parser.add_argument("--threads", type=int, default=1, help="torch threads (%(default)s)")
    parser.add_argument("--out", type=Path, default=RESULTS_DIR, help="(%(default)s)")
    return parser.parse_args(argv)


def main(argv: Sequence[str] | None = None) -> None:
    args = parse_args(argv)
    stored = read_variant_specs(args.run)
    unknown = [v for v in args.variants if v not in stored]
    if unknown:
        raise SystemExit(f"{args.run} holds no variant {unknown}")
    specs = {v: PolicySpec(**stored[v]) for v in args.variants}
    cells = []
    for text in args.cells:
        scene, sep, materials = text.partition(":")
        if not sep:
            raise SystemExit(f"--cells {text!r} is not SCENE:MATERIALS")
        cells.append((scene, materials))
    pool = read_states(args.states_file)
    chosen = [
        s
        for cell in cells
        for s in [s for s in pool if (s.scene, s.materials) == cell][: args.states]
    ]
    if not chosen:
        raise SystemExit(f"no state of {args.states_file} is in {args.cells}")
    log = args.out / STATES_LOG
    args.out.mkdir(parents=True, exist_ok=True)
    lines = reopen_jsonl(log)
    done = {(x["variant"], x["state"]) for x in lines}
    todo = [(v, s) for v in args.variants for s in chosen if (v, s.id) not in done]
    print(f"{log}: {len(done)} held, {len(todo)} to measure", flush=True)
    if todo:
        measure(specs, todo, load_run_config(args.run), log, args.threads)
    wanted = {(v, s.id) for v in args.variants for s in chosen}
    lines = [x for x in read_jsonl(log) if (x["variant"], x["state"]) in wanted]
    machines = "; ".join(sorted({x["machine"] for x in lines}))
    title = "NeRF depth readouts against the true surfaces, by material"
    path = write_results(NAME, rows_of(lines), title, args.out, NOTES, machine=machines)
    print(path.with_suffix(".md").read_text())


if __name__ == "__main__":
    main()
