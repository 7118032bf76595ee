"""Convex decomposition of concave solids for collision: CoACD cuts with quick settings
(`COACD_PARAMS`), then a greedy merge of the hulls down to `MAX_CONVEX_PARTS` pieces. Results
are cached on disk (`cache_dir()`: `$RGBGRASP_CACHE`, default `~/.cache/rgbgrasp`), keyed by a
hash of the mesh, the settings and the CoACD version, because one decomposition takes seconds.
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import os
from pathlib import Path

import coacd
import numpy as np
import trimesh
from scipy.spatial import ConvexHull

from rgbgrasp_env.objects.geometry import _hull

COACD_PARAMS: dict[str, object] = {
    "threshold": 0.1,
    "resolution": 300,
    "mcts_iterations": 15,
    "mcts_nodes": 5,
    "mcts_max_depth": 1,
    "merge": False,
    "seed": 0,
}
"""Quick CoACD cutting settings: concavity threshold 0.1, coarse sampling, a shallow cutting-plane
search, fixed seed. CoACD's own merge stage is off: `_merge_hulls` merges the pieces instead
(to the same volume, in less time)."""

REPAIR_RESOLUTION = 30
"""Voxels along the longest side when CoACD remeshes a non-manifold mesh (coarser than its
default 50, to save time; 1.7 mm voxels on a 5 cm object)."""

MAX_CONVEX_PARTS = 8
"""At most this many convex pieces per decomposed object."""


def cache_dir() -> Path:
    """Directory of the decomposition cache: `$RGBGRASP_CACHE`, else `~/.cache/rgbgrasp`."""
    return Path(os.environ.get("RGBGRASP_CACHE", Path.home() / ".cache" / "rgbgrasp"))


def _mesh_key(mesh: trimesh.Trimesh, preprocess: str) -> str:
    h = hashlib.sha256()
    h.update(np.round(np.asarray(mesh.vertices, dtype=np.float64), 9).tobytes())
    h.update(np.asarray(mesh.faces, dtype=np.int64).tobytes())
    h.update(repr((sorted(COACD_PARAMS.items()), MAX_CONVEX_PARTS, "greedy-volume-merge")).encode())
    h.update(preprocess.encode())
    h.update(importlib.metadata.version("coacd").encode())
    return h.hexdigest()[:32]


def _cloud_volume(points: np.ndarray) -> float:
    """Volume of the convex hull of (N, 3) points, 0 for a flat or tiny set."""
    if len(points) < 4:
        return 0.0
    try:
        return float(ConvexHull(points).volume)
    except Exception:  # qhull refuses coplanar points
        return 0.0


def _merge_hulls(clouds: list[np.ndarray], max_parts: int) -> list[np.ndarray]:
    """Greedily merge convex pieces (vertex clouds) until at most `max_parts` remain.

    Each step joins the pair whose joint hull adds the least volume beyond the two pieces, the
    hull-volume error that decomposition merges minimise: neighbouring wall pieces of a cup join
    at the cost of a thin sliver, opposite walls never, so the cavity stays open.
    """
    clouds = [np.asarray(c, dtype=float) for c in clouds]
    volumes = [ConvexHull(c).volume for c in clouds]

    def added_volume(i: int, j: int) -> float:
        return ConvexHull(np.vstack([clouds[i], clouds[j]])).volume - volumes[i] - volumes[j]

    n = len(clouds)
    cost = np.full((n, n), np.inf)
    for i in range(n):
        for j in range(i + 1, n):
            cost[i, j] = added_volume(i, j)
    alive = list(range(n))
    while len(alive) > max_parts:
        i, j = np.unravel_index(int(np.argmin(cost)), cost.shape)
        joined = np.vstack([clouds[i], clouds[j]])
        hull = ConvexHull(joined)
        clouds[i], volumes[i] = joined[hull.vertices], hull.volume
        alive.remove(j)
        cost[j, :] = cost[:, j] = np.inf
        for k in alive:
            if k != i:
                cost[min(i, k), max(i, k)] = added_volume(i, k)
    return [clouds[i] for i in alive]


def convex_decomposition(
    mesh: trimesh.Trimesh, manifold: bool = True, cache: Path | None = None
) -> list[trimesh.Trimesh]:
    """At most `MAX_CONVEX_PARTS` convex pieces of `mesh`: CoACD cuts (`COACD_PARAMS`), then
    `_merge_hulls` merges; the result is cached on disk by a hash of the mesh and the settings.

    `manifold=False` lets CoACD repair the mesh first (needed for non-watertight user meshes).
    Pieces are returned as convex hulls in the mesh's frame. The cache write is atomic, so
    parallel workers that decompose the same mesh do not corrupt it.
    """
    preprocess = "off" if manifold else f"auto-{REPAIR_RESOLUTION}"
    folder = cache_dir() if cache is None else Path(cache)
    path = folder / "coacd" / f"{_mesh_key(mesh, preprocess)}.npz"
    if path.exists():
        with np.load(path) as data:
            count = int(data["count"])
            return [_hull(data[f"v{i}"]) for i in range(count)]
    coacd.set_log_level("error")
    result = coacd.run_coacd(
        coacd.Mesh(np.asarray(mesh.vertices), np.asarray(mesh.faces)),
        preprocess_mode="off" if manifold else "auto",
        preprocess_resolution=REPAIR_RESOLUTION,
        **COACD_PARAMS,
    )
    clouds = [np.asarray(v) for v, _ in result]
    clouds = [c for c in clouds if _cloud_volume(c) > 1e-10] or clouds
    parts = [_hull(c) for c in _merge_hulls(clouds, MAX_CONVEX_PARTS)]
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f"{path.stem}.{os.getpid()}.tmp.npz")
    np.savez(tmp, count=len(parts), **{f"v{i}": p.vertices for i, p in enumerate(parts)})
    os.replace(tmp, path)
    return parts
