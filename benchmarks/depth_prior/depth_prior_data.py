"""Render the depth prior's RGB / true-depth pairs into npz shards (the format of
`rgbgrasp_agent.depth_prior.dataset`): environment scenes, or the agent's procedural scenes.

Two sources:
- `env`: scenes of the clutter-removal environment (`RGBGrasp/Pile-v1`, `RGBGrasp/Packed-v1`)
  with the objects of one split, every material, the wrist-camera views of the trajectory families,
  plus random camera poses around the workspace rendered with `render_views`. This is what the
  shipped prior is trained on (train split) and evaluated on (test split).
- `synthetic`: the procedural primitive scenes of `rgbgrasp_agent.depth_prior.synthetic`.

Shard k is rendered from seeds derived from (seed, k) alone, so a stopped generation resumes by
rerunning the command, and the same command gives the same data. It lives here, not in the agent,
because it drives the environment (only benchmarks and tests import both packages).

    python -m benchmarks.depth_prior.depth_prior_data --source env --object-set train \
        --out runs/depth_prior/data/train --num-shards 40
"""

from __future__ import annotations

import shlex
import sys
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np
import tyro

import rgbgrasp_env  # noqa: F401  (registers the ids)
from rgbgrasp_agent.depth_prior.dataset import generate_shards
from rgbgrasp_agent.depth_prior.synthetic import SyntheticSceneConfig, SyntheticSceneRenderer
from rgbgrasp_task.frames import look_at
from rgbgrasp_task.workspace import Workspace


@dataclass(frozen=True)
class DatasetConfig:
    """What `python -m benchmarks.depth_prior.depth_prior_data` renders."""

    out: str = "runs/depth_prior/data/train"
    """Directory the npz shards are written to (created; existing shards are kept)."""
    source: str = "env"
    """'env' (the clutter-removal environment) or 'synthetic' (procedural primitives)."""
    object_set: str = "train"
    """Object split of the environment: 'train' for training data, 'test' for evaluation."""
    num_shards: int = 40
    """Shards to have in `out` when done."""
    scenes_per_shard: int = 4
    """Scenes rendered into one shard."""
    random_views_per_scene: int = 6
    """Extra random camera poses per scene, besides the trajectory views (env source)."""
    trajectory_views_per_scene: int = 6
    """Trajectory views kept per scene, evenly spaced along it (env source); all when 0."""
    synthetic_views_per_scene: int = 8
    """Random views per scene (synthetic source)."""
    image_height: int = 240
    """Image height in pixels."""
    image_width: int = 320
    """Image width in pixels."""
    num_objects: tuple[int, ...] = (3, 5, 7)
    """Object counts, one drawn per shard (env source)."""
    materials: tuple[str, ...] = ("mixed", "diffuse", "specular", "transparent")
    """Material settings, cycled over the shards (env source) or scenes (synthetic source)."""
    scene_kinds: tuple[str, ...] = ("RGBGrasp/Pile-v1", "RGBGrasp/Packed-v1")
    """Environment ids, cycled over the shards (env source)."""
    trajectories: tuple[str, ...] = (
        "approach",
        "circular-90",
        "circular-180",
        "circular-270",
        "circular-360",
    )
    """Trajectory families, one drawn per shard (env source)."""
    robot: str = "flying"
    """The env's robot, 'flying' or 'panda'; views hide the robot, so this only changes speed."""
    seed: int = 0
    """Base seed; shard k uses seeds derived from (seed, k)."""
    worker: int = 0
    """This process renders the shards k with k % workers == worker (run one per core)."""
    workers: int = 1
    """Processes rendering into `out` together."""


def look_at_with_roll(eye: np.ndarray, target: np.ndarray, roll_rad: float = 0.0) -> np.ndarray:
    """Camera-to-world 4x4 (OpenCV: x right, y down, z forward) at `eye` looking at `target`.

    World z is up; `roll_rad` turns the camera about its optical axis.
    """
    forward = np.asarray(target, float) - np.asarray(eye, float)
    straight_down = abs(forward[2]) > 0.999 * np.linalg.norm(forward)
    # Looking straight down, world z gives no image "up": any horizontal one will do.
    T = look_at(eye, target, up=(1.0, 0.0, 0.0) if straight_down else (0.0, 0.0, 1.0))
    c, s = np.cos(roll_rad), np.sin(roll_rad)
    x, y = T[:3, 0].copy(), T[:3, 1].copy()
    T[:3, 0], T[:3, 1] = c * x + s * y, -s * x + c * y
    return T


def random_poses_around(
    rng: np.random.Generator,
    n: int,
    workspace: Workspace,
    anchors: np.ndarray | None = None,
) -> np.ndarray:
    """(n, 4, 4) camera-to-world OpenCV poses looking into the workspace.

    Half of them (when `anchors`, (M, 4, 4) trajectory poses, are given) jitter an anchor's
    position by about 5 cm and re-aim it; the rest lie on a hemisphere shell 0.3-0.7 m from the
    workspace centre at 20-88 degrees elevation. All aim at a random point of the lower workspace
    and get a small random roll.
    """
    poses = np.empty((n, 4, 4))
    centre = workspace.table_center
    for k in range(n):
        target = centre + np.array([*rng.uniform(-0.1, 0.1, 2), rng.uniform(0.0, 0.08)])
        if anchors is not None and len(anchors) and k % 2 == 0:
            eye = anchors[rng.integers(len(anchors)), :3, 3] + rng.normal(0.0, 0.05, 3)
            eye[2] = max(eye[2], 0.15)
        else:
            r = rng.uniform(0.3, 0.7)
            elev = np.deg2rad(rng.uniform(20.0, 88.0))
            az = rng.uniform(0.0, 2 * np.pi)
            eye = centre + r * np.array(
                [np.cos(elev) * np.cos(az), np.cos(elev) * np.sin(az), np.sin(elev)]
            )
        poses[k] = look_at_with_roll(eye, target, roll_rad=rng.normal(0.0, 0.1))
    return poses


def _scene_seed(seed: int, shard: int, scene: int) -> int:
    return int(np.random.SeedSequence([seed, shard, scene]).generate_state(1)[0] & 0x7FFFFFFF)


def _env_kwargs(cfg: DatasetConfig, shard: int) -> dict:
    """Environment id and arguments of shard `shard`: materials and scene kinds are balanced by
    cycling; trajectory family and object count are drawn from (seed, shard)."""
    rng = np.random.default_rng([cfg.seed, shard, 1])
    return {
        "id": cfg.scene_kinds[shard % len(cfg.scene_kinds)],
        "materials": cfg.materials[(shard // len(cfg.scene_kinds)) % len(cfg.materials)],
        "trajectory": str(rng.choice(cfg.trajectories)),
        "num_objects": int(rng.choice(cfg.num_objects)),
        "object_set": cfg.object_set,
        "image_size": (cfg.image_height, cfg.image_width),
        "robot": cfg.robot,
    }


def _render_env_shard(cfg: DatasetConfig, shard: int) -> dict[str, np.ndarray]:
    """Trajectory views and random views of `cfg.scenes_per_shard` environment scenes."""
    kwargs = _env_kwargs(cfg, shard)
    env = gym.make(kwargs.pop("id"), **kwargs)
    parts: dict[str, list[np.ndarray]] = {"rgb": [], "depth_m": [], "segmentation": []}
    try:
        for j in range(cfg.scenes_per_shard):
            seed = _scene_seed(cfg.seed, shard, j)
            obs, info = env.reset(seed=seed)
            rgb, depth, seg = obs["rgb"], info["gt_depth"], info["gt_segmentation"]
            n = cfg.trajectory_views_per_scene
            if n and len(rgb) > n:
                keep = np.linspace(0, len(rgb) - 1, n).round().astype(int)
                rgb, depth, seg = rgb[keep], depth[keep], seg[keep]
            parts["rgb"].append(rgb)
            parts["depth_m"].append(depth)
            parts["segmentation"].append(seg)
            if cfg.random_views_per_scene:
                rng = np.random.default_rng(seed)
                poses = random_poses_around(
                    rng, cfg.random_views_per_scene, Workspace(), obs["cam2world_cv"]
                )
                views = env.unwrapped.render_views(poses)
                parts["rgb"].append(views["rgb"])
                parts["depth_m"].append(views["gt_depth"])
                parts["segmentation"].append(views["gt_segmentation"])
    finally:
        env.close()
    out = {k: np.concatenate(v) for k, v in parts.items()}
    out["material"] = np.array([kwargs["materials"]] * len(out["rgb"]))
    return out


def _render_synthetic_shard(cfg: DatasetConfig, shard: int) -> dict[str, np.ndarray]:
    """`cfg.scenes_per_shard` procedural scenes, materials cycled over the scenes."""
    scenes = []
    for j in range(cfg.scenes_per_shard):
        material = cfg.materials[(shard * cfg.scenes_per_shard + j) % len(cfg.materials)]
        renderer = SyntheticSceneRenderer(
            Workspace(),
            (cfg.image_height, cfg.image_width),
            SyntheticSceneConfig(materials=material),
        )
        rgb, depth, seg = renderer.render_scene(
            _scene_seed(cfg.seed, shard, j), cfg.synthetic_views_per_scene
        )
        scenes.append((rgb, depth, seg, np.array([material] * len(rgb))))
    keys = ("rgb", "depth_m", "segmentation", "material")
    return {k: np.concatenate([s[i] for s in scenes]) for i, k in enumerate(keys)}


def generate(cfg: DatasetConfig, log: bool = True, command: str | None = None) -> list[Path]:
    """Render the missing shards of `cfg.out`; returns all shard paths.

    Writes `dataset.json` there (the config, the command, image count and rendering time) when
    every shard exists, which the weights' training record quotes.
    """
    render = {"env": _render_env_shard, "synthetic": _render_synthetic_shard}[cfg.source]
    return generate_shards(
        cfg.out,
        cfg.num_shards,
        lambda k: render(cfg, k),
        config=asdict(cfg),
        command=command,
        worker=cfg.worker,
        workers=cfg.workers,
        log=log,
    )


def main(argv: Sequence[str] | None = None) -> None:
    argv = list(sys.argv[1:] if argv is None else argv)
    cfg = tyro.cli(DatasetConfig, args=argv, description=__doc__)
    command = " ".join(
        ["python -m benchmarks.depth_prior.depth_prior_data", *map(shlex.quote, argv)]
    )
    paths = generate(cfg, command=command)
    print(f"[dataset] {len(paths)} shards in {cfg.out}")


if __name__ == "__main__":
    main()
