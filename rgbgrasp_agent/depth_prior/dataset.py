"""RGB / true-depth pairs for the depth prior: the shard format, its writer and its reader.

A shard `shard_<k>.npz` holds `rgb` (N, H, W, 3) uint8, `depth_m` (N, H, W) float32 z-depth in
metres (0 = invalid, transparent objects solid), `segmentation` (N, H, W) int16 (0 = not an
object), and `material` (N,) str. `generate_shards` writes the missing shards of a directory
from a function of the shard index alone, so an interrupted generation resumes by skipping the
shards that exist, and the same command gives the same data.

Rendering the pairs needs the environment, which the agent does not import: the renderer and
its command line live in `benchmarks/depth_prior/depth_prior_data.py` (environment scenes of one
object split, and the procedural scenes of `synthetic.py`).
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import Dataset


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


def generate_shards(
    out: str | Path,
    num_shards: int,
    render_shard: Callable[[int], dict[str, np.ndarray]],
    *,
    config: dict,
    command: str | None = None,
    worker: int = 0,
    workers: int = 1,
    log: bool = True,
) -> list[Path]:
    """Render the missing shards k < `num_shards` of `out` with `render_shard(k)`; returns all
    shard paths.

    `render_shard` must depend on k alone (with its fixed settings) for resume to be exact. With
    `workers` > 1, this process renders the shards with k % workers == worker. The process that
    finds every shard present writes `dataset.json` (`config`, `command`, shard and image counts,
    rendering seconds summed over calls), which the weights' training record quotes.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    t0 = time.time()
    for k in range(num_shards):
        path = out / f"shard_{k:05d}.npz"
        paths.append(path)
        if path.exists() or k % workers != worker:
            continue
        arrays = render_shard(k)
        write_shard(path, arrays)
        if log:
            print(
                f"[dataset] shard {k + 1}/{num_shards}: {len(arrays['rgb'])} images, "
                f"{time.time() - t0:.0f} s",
                flush=True,
            )
    if workers > 1 and not all(p.exists() for p in paths):
        return paths  # the last worker to finish writes dataset.json
    meta_path = out / "dataset.json"
    meta = json.loads(meta_path.read_text()) if meta_path.exists() else {"render_seconds": 0.0}
    images = sum(len(np.load(p, mmap_mode="r")["material"]) for p in paths)
    meta.update(
        config=config,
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
