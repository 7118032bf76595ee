"""RGB / true-depth pairs for the depth prior: render once, cache as npz shards, read for training.

A shard `shard_<k>.npz` holds `rgb` (N, H, W, 3) uint8, `depth_m` (N, H, W) float32 z-depth in
metres (0 = invalid, transparent objects solid), `segmentation` (N, H, W) int16 (0 = not an
object), and `material` (N,) str. Shard k is rendered from seeds derived from (seed, k) alone, so
an interrupted generation resumes by skipping the shards that exist, and the same command gives
the same data.

Two sources:
- `env`: scenes of the clutter-removal environment (`RGBGrasp/Pile-v0`, `RGBGrasp/Packed-v0`)
  with the objects of one split, every material, the wrist-camera views of the trajectory families,
  plus random camera poses around the workspace rendered with `render_views`. This is what the
  shipped prior is trained on (train split) and evaluated on (test split).
- `synthetic`: the procedural primitive scenes of `synthetic.py` (no environment needed).

    python -m rgbgrasp_agent.depth_prior.dataset --source env --object-set train \
        --out runs/depth_prior/data/train --num-shards 40
"""

from __future__ import annotations

import json
import os
import shlex
import sys
import time
from collections.abc import Iterator, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import Dataset

from rgbgrasp_agent.depth_prior.config_cli import parse_config
from rgbgrasp_env.camera import look_at
from rgbgrasp_env.workspace import Workspace

MATERIALS = ("diffuse", "specular", "transparent")
"""The environment's pure materials; every scene is rendered with one of them or 'mixed'."""


@dataclass(frozen=True)
class DatasetConfig:
    """What `python -m rgbgrasp_agent.depth_prior.dataset` renders."""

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
    scene_kinds: tuple[str, ...] = ("RGBGrasp/Pile-v0", "RGBGrasp/Packed-v0")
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


def look_at_cv(eye: np.ndarray, target: np.ndarray, roll_rad: float = 0.0) -> np.ndarray:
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
        poses[k] = look_at_cv(eye, target, roll_rad=rng.normal(0.0, 0.1))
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
    import gymnasium as gym

    import rgbgrasp_env  # noqa: F401  (registers the ids)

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
    from rgbgrasp_agent.depth_prior.synthetic import SyntheticSceneConfig, SyntheticSceneRenderer

    scenes = []
    for j in range(cfg.scenes_per_shard):
        material = cfg.materials[(shard * cfg.scenes_per_shard + j) % len(cfg.materials)]
        renderer = SyntheticSceneRenderer(
            (cfg.image_height, cfg.image_width), SyntheticSceneConfig(materials=material)
        )
        rgb, depth, seg = renderer.render_scene(
            _scene_seed(cfg.seed, shard, j), cfg.synthetic_views_per_scene
        )
        scenes.append((rgb, depth, seg, np.array([material] * len(rgb))))
    keys = ("rgb", "depth_m", "segmentation", "material")
    return {k: np.concatenate([s[i] for s in scenes]) for i, k in enumerate(keys)}


def write_shard(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """Write one shard atomically (a crash never leaves a half-written shard behind)."""
    tmp = path.with_suffix(".tmp.npz")
    np.savez_compressed(
        tmp,
        rgb=arrays["rgb"].astype(np.uint8),
        depth_m=arrays["depth_m"].astype(np.float32),
        segmentation=arrays["segmentation"].astype(np.int16),
        material=arrays["material"].astype(str),
    )
    os.replace(tmp, path)


def generate(cfg: DatasetConfig, log: bool = True, command: str | None = None) -> list[Path]:
    """Render the missing shards of `cfg.out`; returns all shard paths.

    Writes `dataset.json` there (the config, the command, image count and rendering time) when
    done, which the weights' training record quotes.
    """
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    render = {"env": _render_env_shard, "synthetic": _render_synthetic_shard}[cfg.source]
    paths = []
    t0 = time.time()
    for k in range(cfg.num_shards):
        path = out / f"shard_{k:05d}.npz"
        paths.append(path)
        if path.exists() or k % cfg.workers != cfg.worker:
            continue
        arrays = render(cfg, k)
        write_shard(path, arrays)
        if log:
            print(
                f"[dataset] shard {k + 1}/{cfg.num_shards}: {len(arrays['rgb'])} images, "
                f"{time.time() - t0:.0f} s",
                flush=True,
            )
    if cfg.workers > 1 and not all(p.exists() for p in paths):
        return paths  # the last worker to finish writes dataset.json
    meta_path = out / "dataset.json"
    meta = json.loads(meta_path.read_text()) if meta_path.exists() else {"render_seconds": 0.0}
    images = sum(len(np.load(p, mmap_mode="r")["material"]) for p in paths)
    meta.update(
        config=asdict(cfg),
        command=command or meta.get("command"),
        shards=len(paths),
        images=images,
        render_seconds=round(meta["render_seconds"] + time.time() - t0, 1),
    )
    meta_path.write_text(json.dumps(meta, indent=2))
    return paths


def shard_paths(dirs: Sequence[str | Path]) -> list[Path]:
    """Shard files: each entry is a shard file itself or a directory of them (sorted)."""
    out: list[Path] = []
    for d in map(Path, dirs):
        if d.is_file():
            out.append(d)
        else:
            out += sorted(p for p in d.glob("shard_*.npz") if ".tmp" not in p.name)
    return out


def iter_shards(dirs: Sequence[str | Path]) -> Iterator[dict[str, np.ndarray]]:
    """The shards of `dirs` (shard files or directories), one dict of arrays at a time."""
    for p in shard_paths(dirs):
        with np.load(p) as z:
            yield {k: z[k] for k in z.files}


class DepthPairs(Dataset):
    """Training pairs held in memory, with random crops, horizontal flips and colour jitter.

    Each item is (rgb (h, w, 3) uint8, depth_m (h, w) float32, objects (h, w) bool: pixels of a
    scene object) tensors with (h, w) = `crop`. Depth is kept as float16 in memory (0.25 mm steps
    at 0.5 m) to halve its footprint.
    Augmentation draws from a generator seeded by (seed, epoch, index), so an epoch is
    reproducible whatever the worker layout; call `set_epoch` before each epoch.
    """

    def __init__(
        self,
        dirs: Sequence[str | Path],
        crop: tuple[int, int] | None = (192, 256),
        augment: bool = True,
        seed: int = 0,
        max_images: int | None = None,
    ) -> None:
        rgbs, depths, objects = [], [], []
        for shard in iter_shards(dirs):
            rgbs.append(shard["rgb"])
            depths.append(shard["depth_m"].astype(np.float16))
            objects.append(shard["segmentation"] > 0)
        if not rgbs:
            raise FileNotFoundError(f"no shard_*.npz in {list(map(str, dirs))}")
        self.rgb = np.concatenate(rgbs)[:max_images]
        self.depth = np.concatenate(depths)[:max_images]
        self.objects = np.concatenate(objects)[:max_images]
        self.crop = crop
        self.augment = augment
        self.seed = seed
        self.epoch = 0

    def set_epoch(self, epoch: int) -> None:
        self.epoch = epoch

    def __len__(self) -> int:
        return len(self.rgb)

    def __getitem__(self, i: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        rgb, depth, obj = self.rgb[i], self.depth[i].astype(np.float32), self.objects[i]
        rng = np.random.default_rng([self.seed, self.epoch, i])
        if self.crop is not None:
            h, w = self.crop
            y = int(rng.integers(0, rgb.shape[0] - h + 1)) if self.augment else 0
            x = int(rng.integers(0, rgb.shape[1] - w + 1)) if self.augment else 0
            rgb, depth = rgb[y : y + h, x : x + w], depth[y : y + h, x : x + w]
            obj = obj[y : y + h, x : x + w]
        if self.augment:
            if rng.random() < 0.5:
                rgb, depth, obj = rgb[:, ::-1], depth[:, ::-1], obj[:, ::-1]
            gain = rng.uniform(0.75, 1.25, 3) * rng.uniform(0.8, 1.2)
            bias = rng.uniform(-20.0, 20.0)
            rgb = np.clip(rgb.astype(np.float32) * gain + bias, 0, 255).astype(np.uint8)
        return tuple(torch.from_numpy(np.ascontiguousarray(a)) for a in (rgb, depth, obj))


def main(argv: Sequence[str] | None = None) -> None:
    argv = list(sys.argv[1:] if argv is None else argv)
    cfg = parse_config(DatasetConfig, argv, description=__doc__)
    os.environ.setdefault("MUJOCO_GL", "egl")
    command = " ".join(["python -m rgbgrasp_agent.depth_prior.dataset", *map(shlex.quote, argv)])
    paths = generate(cfg, command=command)
    print(f"[dataset] {len(paths)} shards in {cfg.out}")


if __name__ == "__main__":
    main()
