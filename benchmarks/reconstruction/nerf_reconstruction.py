"""Reconstruction benchmark of the NeRF presets: depth RMSE, point-cloud accuracy and training time.

For N seeded scenes per (scene kind, materials, trajectory) it trains every preset on the same
views with the same wall-clock budget and reports, per preset: training time, depth RMSE (m) over
workspace pixels of the training views (rendered at a pixel stride, against ground-truth z-depth;
the median depth of each ray by default, as the agent's cloud uses it: `--depth-estimate`),
Chamfer distance and the share of ground-truth surface points with a reconstructed point within
5 mm. Rows go to ``benchmarks/results/reconstruction.json`` (shared results shape) and a Markdown
table beside it. With ``--arm-speed`` the views arrive one at a time while the arm moves and
training runs in between (the paper's incremental setting); ``after_last_view_s`` is the time
from the last view's arrival to the finished reconstruction, what a robot waits for.

The depth prior of the rank loss is the shipped network (`--prior learned`, the default), or a
STAND-IN built from ground truth (`--prior stand-in`, for studying the loss apart from the
prior's errors): ground-truth depth through a monotone distortion (sqrt), times a smooth
image-scale random field of +-5% (like a monocular network's low-frequency errors) plus
per-pixel noise of 0.002 (about 0.3% of the prior's value); `--prior-weights` takes another
network's weights. Rows say which prior the rank loss used (the weights file's name,
"stand-in", or "none").

Each finished (preset, scene) is appended to ``<out>_scenes.jsonl`` at once, with the run's
setting (sizes, threads, prior, machine, the preset's config digest); ``--resume`` continues an
interrupted run from that file, skipping the scenes it holds, and refuses one made otherwise.

    python -m benchmarks.reconstruction.nerf_reconstruction --source env --scenes 2 --budget 30 \
        --out runs/rec.json
    python -m benchmarks.reconstruction.nerf_reconstruction --source synthetic --scenes 2 \
        --budget 30 --out runs/rec_synthetic.json
    python -m benchmarks.reconstruction.nerf_reconstruction --budget 1000 --max-steps 300 \
        --arm-speed 0.1 --out runs/rec_online.json
    python -m benchmarks.reconstruction.nerf_reconstruction --source env --scenes 4 --budget 30 \
        --out runs/rec.json --resume  # two more scenes per row beside the first command's
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import numpy as np
import torch

from benchmarks.results_file import RESULTS_DIR, write_results
from rgbgrasp_agent.depth_prior import load_depth_prior
from rgbgrasp_agent.nerf import NerfTrainer, Views, preset
from rgbgrasp_agent.nerf.kernels import warm_kernels
from rgbgrasp_agent.nerf.model import DEPTH_ESTIMATES
from rgbgrasp_agent.nerf.views import Box
from rgbgrasp_agent.reconstruction.nerf import (
    NerfReconstruction,
    load_shipped_prior,
    shipped_prior_path,
)
from rgbgrasp_env.protocol.records import machine_description, read_jsonl, reopen_jsonl
from rgbgrasp_task.config_record import config_record, record_sha256
from rgbgrasp_task.depth_metrics import chamfer, workspace_pixels
from rgbgrasp_task.frames import backproject
from rgbgrasp_task.options import parse_options, replace_nested
from rgbgrasp_task.point_cloud import PointCloudConfig, crop, voxel_downsample
from rgbgrasp_task.workspace import Workspace

CROP_TOLERANCE_M = 0.005
"""Growth of the workspace when the clouds are compared (see `evaluate`)."""

SCENE_KEY = ("preset", "scene", "materials", "trajectory", "seed")
"""The fields that name one line of ``<out>_scenes.jsonl``: one preset trained on one scene."""

MEASURES = (
    "depth_rmse_m",
    "train_s",
    "after_last_view_s",
    "steps",
    "chamfer_m",
    "within_5mm",
    "objects_within_5mm",
)
"""The per-scene figures a row averages (a figure a scene line lacks, written before the figure
existed, is averaged over the lines that have it)."""

OBJECT_MIN_HEIGHT_M = 0.005
"""Ground-truth points higher than this above the table top count as objects'
(`objects_within_5mm`)."""


def stand_in_prior(depth_by_image: dict[bytes, np.ndarray], seed: int):
    """A prior callable from ground-truth depth (see the module docstring): not a learned prior."""
    rng = np.random.default_rng(seed)

    def prior(rgb: np.ndarray) -> np.ndarray:
        d = depth_by_image[rgb.tobytes()]
        h, w = d.shape
        d = np.where(d > 0, d, d[d > 0].max() if (d > 0).any() else 1.0)
        coarse = rng.standard_normal((2, 2))
        smooth = np.kron(coarse, np.ones((h // 2 + 1, w // 2 + 1)))[:h, :w]
        from scipy.ndimage import gaussian_filter

        smooth = gaussian_filter(smooth, sigma=(h / 3, w / 3))
        smooth = smooth / (np.abs(smooth).max() + 1e-9)
        noisy = np.sqrt(d) * (1 + 0.05 * smooth) + 0.002 * rng.standard_normal(d.shape)
        return noisy.astype(np.float32)

    return prior


def synthetic_scene(seed: int, trajectory: str, size: tuple[int, int]):
    from rgbgrasp_agent.nerf import synthetic

    h, w = size
    k = synthetic.intrinsics(
        w, h, fov_y_deg=2 * np.degrees(np.arctan(np.tan(np.radians(65) / 2) * h / w))
    )
    c = np.array([0.45, 0.0, 0.0])
    if trajectory == "approach":
        poses = synthetic.approach_arc(c, 12)
    else:
        poses = synthetic.circle(c, 12, float(trajectory.split("-")[1]))
    scene = synthetic.random_scene(seed, 6)
    views, depth = synthetic.render_views(scene, poses, k, h, w)
    return views, depth, Workspace()


def env_scene(env_id: str, seed: int, trajectory: str, materials: str, size: tuple[int, int]):
    import gymnasium as gym

    import rgbgrasp_env  # noqa: F401 - registers the ids

    env = gym.make(env_id, trajectory=trajectory, materials=materials, image_size=size)
    obs, info = env.reset(seed=seed)
    ws = env.unwrapped.workspace
    env.close()
    return Views.from_obs(obs), np.asarray(info["gt_depth"]), ws


def train_online(trainer: NerfTrainer, views: Views, max_steps: int, arm_speed: float) -> float:
    """Feed the views one at a time as the arm would deliver them, training in between, and
    return the `time.perf_counter()` at which the last view arrived.

    Between views i and i + 1 the camera travels |c_i+1 - c_i| metres at `arm_speed` m/s, and
    the trainer trains for that long (at most `max_steps` steps in all). `arm_speed` 0 gives all
    views at once (offline training)."""
    if arm_speed <= 0:
        trainer.add_views(views)
        return time.perf_counter()
    centres = views.cam2world_cv[:, :3, 3]
    for i in range(views.num_views):
        trainer.add_views(views.subset(i))
        if i + 1 < views.num_views and trainer.step < max_steps:
            travel_s = float(np.linalg.norm(centres[i + 1] - centres[i])) / arm_speed
            trainer.train(max_steps - trainer.step, time_budget_s=travel_s)
    return time.perf_counter()


def evaluate(
    model, views: Views, depth: np.ndarray, workspace, stride: int, estimate: str = "median"
) -> dict:
    """Depth RMSE over workspace pixels and the cloud's Chamfer / within-5 mm against the
    ground-truth surface points, both from the `estimate` depth of the rays, and the
    within-5 mm share of the objects' points alone (`objects_within_5mm`: the points higher
    than `OBJECT_MIN_HEIGHT_M` above the table, the rims and walls a hand can graze, which the
    table's many points hide in `within_5mm`). The cloud is the
    agent's (`NerfReconstruction.point_cloud`, the clean-up every method shares) at pixel stride
    `stride`, cropped like the ground truth to the workspace grown by `CROP_TOLERANCE_M`: the
    rendered table top lies a fraction of a millimetre below z = 0, and an exact crop would
    throw the table away."""
    errs, masks, gt_pts = [], [], []
    for i in range(views.num_views):
        pose = views.cam2world_cv[i]
        pred = model.render_depth(
            pose, views.intrinsic_cv, views.height, views.width, stride, 0.0, estimate
        )
        gt = depth[i][::stride, ::stride]
        m = workspace_pixels(gt, pose, views.intrinsic_cv, workspace, stride)
        errs.append(np.where(m, pred - gt, 0.0))
        masks.append(m)
        gt_pts.append(backproject(np.where(m, gt, 0), pose, views.intrinsic_cv, stride))
    err = np.stack(errs)
    mask = np.stack(masks)
    cloud = NerfReconstruction(
        model,
        views.cam2world_cv,
        views.intrinsic_cv,
        views.height,
        views.width,
        cloud_stride=stride,
        config=PointCloudConfig(crop_margin_m=CROP_TOLERANCE_M),
        depth_estimate=estimate,
    ).point_cloud(workspace)
    gt_cloud = crop(np.concatenate(gt_pts), workspace, margin=CROP_TOLERANCE_M)
    gt_cloud, _ = voxel_downsample(gt_cloud, 0.002)
    pc = chamfer(cloud, gt_cloud)
    objects = gt_cloud[gt_cloud[:, 2] > Workspace.coerce(workspace).lower[2] + OBJECT_MIN_HEIGHT_M]
    on_objects = chamfer(cloud, objects)["within_5mm"] if len(objects) else float("nan")
    rmse = float(np.sqrt(np.mean(err[mask] ** 2)))
    return {
        "depth_rmse_m": rmse,
        "points": int(len(cloud)),
        **pc,
        "objects_within_5mm": on_objects,
    }


def scene_key(line: dict) -> tuple:
    """The `SCENE_KEY` values of a scene line: which preset trained on which scene."""
    return tuple(line[k] for k in SCENE_KEY)


def held_scenes(
    path: Path, resume: bool, setting: dict, digests: dict[str, str]
) -> dict[tuple, dict]:
    """The lines of `path` by `SCENE_KEY`, to be skipped (with `resume`); SystemExit when it
    holds lines and `resume` is off, or lines made in another setting or, for a preset of this
    run, with another config (they would be averaged with this run's)."""
    lines = read_jsonl(path)
    if not lines:
        reopen_jsonl(path)  # only a torn line, if any: dropped, so the first append stands alone
        return {}
    if not resume:
        raise SystemExit(
            f"{path} already holds {len(lines)} scenes: add --resume to continue them, or name "
            "another --out"
        )
    for line in lines:
        old = line.get("setting", {})
        differ = [f"{k}: {old.get(k)!r} -> {v!r}" for k, v in setting.items() if old.get(k) != v]
        if differ:
            raise SystemExit(
                f"{path} was made in another setting ({'; '.join(differ)}); --resume refused: "
                "name another --out"
            )
        if line["preset"] in digests and line.get("config_sha256") != digests[line["preset"]]:
            raise SystemExit(
                f"{path}: preset {line['preset']} was built otherwise (its config digest "
                "differs: changed code or --nerf/--budget); --resume refused: name another --out"
            )
    reopen_jsonl(path)  # accepted: a line a crash tore is dropped and its scene trained again
    return {scene_key(line): line for line in lines}


def summary_rows(held: dict[tuple, dict], args: argparse.Namespace) -> list[dict]:
    """One row per (preset, scene kind, materials, trajectory) of this run: the means of its
    scenes' figures (`MEASURES`) over the seeds below `args.scenes`."""
    rows = []
    for kind in args.kinds.split(","):
        for materials in args.materials.split(","):
            for traj in args.trajectories.split(","):
                for name in args.presets.split(","):
                    ms = [
                        held[key]
                        for seed in range(args.scenes)
                        if (key := (name, kind, materials, traj, seed)) in held
                    ]
                    means = {
                        m: float(np.mean(values))
                        if (values := [x[m] for x in ms if m in x])
                        else None
                        for m in MEASURES
                    }
                    rows.append(
                        {
                            "preset": name,
                            "scene": kind,
                            "materials": materials,
                            "trajectory": traj,
                            "scenes": len(ms),
                            "source": args.source,
                            "depth_rmse_m": means["depth_rmse_m"],
                            "train_s": means["train_s"],
                            "after_last_view_s": means["after_last_view_s"],
                            "arm_speed_m_s": args.arm_speed,
                            "steps": means["steps"],
                            "chamfer_m": means["chamfer_m"],
                            "within_5mm": means["within_5mm"],
                            "objects_within_5mm": means["objects_within_5mm"],
                            "prior": ms[0]["prior"],
                            "depth_estimate": args.depth_estimate,
                        }
                    )
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--source", choices=["env", "synthetic"], default="env")
    ap.add_argument("--scenes", type=int, default=2, help="seeded scenes per combination")
    ap.add_argument("--kinds", default="pile", help="comma list: pile,packed")
    ap.add_argument("--materials", default="diffuse", help="comma list: diffuse,mixed,...")
    ap.add_argument(
        "--trajectories", default="approach", help="approach,circular-90,circular-180,circular-360"
    )
    ap.add_argument("--presets", default="rgbgrasp,rgbgrasp-no-rank,instant-ngp")
    ap.add_argument(
        "--budget", type=float, default=30.0, help="training seconds per scene and preset"
    )
    ap.add_argument("--max-steps", type=int, default=2000)
    ap.add_argument("--height", type=int, default=240)
    ap.add_argument("--width", type=int, default=320)
    ap.add_argument("--stride", type=int, default=4, help="pixel stride of the evaluation renders")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument(
        "--depth-estimate",
        choices=DEPTH_ESTIMATES,
        default="median",
        help="the rays' depth that RMSE and cloud measure (the agent's cloud uses the median)",
    )
    ap.add_argument(
        "--arm-speed",
        type=float,
        default=0.0,
        help="camera speed along the trajectory (m/s): views arrive one at a time and training "
        "runs while the arm moves (the paper's incremental setting); 0: all views at once",
    )
    ap.add_argument(
        "--nerf",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a NerfConfig field by dotted key, applied to every preset (repeatable), e.g. "
        "loss.rank_weight=0.05 or trainer.lr=0.01",
    )
    ap.add_argument(
        "--prior",
        choices=["learned", "stand-in"],
        default="learned",
        help="the rank loss's prior: the shipped network, or the ground-truth stand-in",
    )
    ap.add_argument(
        "--prior-weights",
        default=None,
        help="with --prior learned: weights of another built-in-prior network (e.g. one exported "
        "by rgbgrasp_agent.depth_prior.export) instead of the shipped ones",
    )
    ap.add_argument("--out", default=str(RESULTS_DIR / "reconstruction.json"))
    ap.add_argument(
        "--resume",
        action="store_true",
        help="continue the run whose scenes <out>_scenes.jsonl holds, skipping them",
    )
    args = ap.parse_args()
    if args.prior_weights is not None and args.prior != "learned":
        ap.error("--prior-weights is the learned prior's; drop it with --prior stand-in")
    try:
        overrides = parse_options(args.nerf)
        for name in args.presets.split(","):
            replace_nested(preset(name), overrides)
    except ValueError as error:
        ap.error(f"--nerf: {error}")
    torch.set_num_threads(args.threads)
    # Build or load the C++ kernels now: their one-time build (tens of seconds in a fresh
    # checkout) is no part of any fit and stayed inside the first scene's train_s before.
    warm_kernels()
    learned, prior_label = None, args.prior
    if args.prior == "learned":
        # Rows name the weights file, so figures made with different priors are told apart.
        prior_label = Path(args.prior_weights or shipped_prior_path() or "none").name
        learned = (
            load_shipped_prior()
            if args.prior_weights is None
            else load_depth_prior(args.prior_weights)
        )

    setting = {
        "source": args.source,
        "height": args.height,
        "width": args.width,
        "stride": args.stride,
        "threads": args.threads,
        "depth_estimate": args.depth_estimate,
        "arm_speed_m_s": args.arm_speed,
        "max_steps": args.max_steps,
        "prior": prior_label,
        "torch": torch.__version__,
        "machine": machine_description(),
    }
    configs = {}
    for name in args.presets.split(","):
        cfg = preset(name)
        cfg = dataclasses.replace(
            cfg, trainer=dataclasses.replace(cfg.trainer, time_budget_s=args.budget)
        )
        configs[name] = replace_nested(cfg, overrides)
    digests = {name: record_sha256(config_record(cfg)) for name, cfg in configs.items()}
    scenes_path = Path(args.out).with_name(Path(args.out).stem + "_scenes.jsonl")
    held = held_scenes(scenes_path, args.resume, setting, digests)
    if held:
        print(f"{scenes_path}: {len(held)} scenes held, resuming", flush=True)

    for kind in args.kinds.split(","):
        for materials in args.materials.split(","):
            for traj in args.trajectories.split(","):
                for seed in range(args.scenes):
                    todo = [
                        name for name in configs if (name, kind, materials, traj, seed) not in held
                    ]
                    if not todo:
                        continue
                    if args.source == "env":
                        env_id = "RGBGrasp/Pile-v1" if kind == "pile" else "RGBGrasp/Packed-v1"
                        views, depth, ws = env_scene(
                            env_id, seed, traj, materials, (args.height, args.width)
                        )
                    else:
                        views, depth, ws = synthetic_scene(seed, traj, (args.height, args.width))
                    lut = {views.rgb[i].tobytes(): depth[i] for i in range(views.num_views)}
                    for name in todo:
                        cfg = configs[name]
                        box = Box.around(ws, cfg.box_margin_m, cfg.box_below_m)
                        prior = None
                        if cfg.loss.rank_weight > 0 and args.prior == "learned":
                            prior = learned
                        elif cfg.loss.rank_weight > 0:
                            prior = stand_in_prior(lut, seed)
                        t0 = time.perf_counter()
                        tr = NerfTrainer(cfg, box, prior)
                        last_view_at = train_online(tr, views, args.max_steps, args.arm_speed)
                        left_s = args.budget - (time.perf_counter() - t0)
                        if left_s > 0 and tr.step < args.max_steps:
                            tr.train(args.max_steps - tr.step, time_budget_s=left_s)
                        end = time.perf_counter()
                        m = evaluate(tr.model, views, depth, ws, args.stride, args.depth_estimate)
                        m.update(
                            train_s=end - t0, after_last_view_s=end - last_view_at, steps=tr.step
                        )
                        line = {
                            "preset": name,
                            "scene": kind,
                            "materials": materials,
                            "trajectory": traj,
                            "seed": seed,
                            **m,
                            "prior": prior_label if cfg.loss.rank_weight > 0 else "none",
                            "setting": setting,
                            "config_sha256": digests[name],
                        }
                        with open(scenes_path, "a") as f:
                            f.write(json.dumps(line) + "\n")
                        held[scene_key(line)] = line
                        shown = {k: v for k, v in line.items() if k != "setting"}
                        print(json.dumps(shown), flush=True)

    rows = summary_rows(held, args)
    ingp = {
        (r["scene"], r["materials"], r["trajectory"]): r
        for r in rows
        if r["preset"] == "instant-ngp"
    }
    for r in rows:
        base = ingp.get((r["scene"], r["materials"], r["trajectory"]))
        if base is not None:
            r["depth_rmse_vs_instant_ngp"] = r["depth_rmse_m"] / max(base["depth_rmse_m"], 1e-12)
    out = Path(args.out)
    path = write_results(
        out.stem,
        rows,
        "NeRF presets: depth RMSE, point-cloud accuracy and training time",
        out.parent,
        notes=f"torch {torch.__version__}, {args.threads} threads; one line per scene in "
        f"{out.stem}_scenes.jsonl.",
    )
    print(path.with_suffix(".md").read_text())


if __name__ == "__main__":
    main()
