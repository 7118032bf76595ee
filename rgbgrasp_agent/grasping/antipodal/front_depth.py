"""Front-depth maps: for each approach direction, the first material the hand meets there.

A map is an orthographic image over a square grid on the plane orthogonal to its direction; a
cell holds the smallest coordinate along the direction of the object points in its column
(metres, +inf where empty). Because it stores the first material along the approach, a check
on it covers the whole straight-line path in, not only the final pose. A coarser boolean grid
says which columns hold any point at all (object or table): the cameras saw them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rgbgrasp_agent.grasping.antipodal.config import AntipodalDetectorConfig
from rgbgrasp_task.hand import HandGeometry


def plane_bases(directions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors (D, 3) each, orthogonal to each direction and to each other."""
    helper = np.where(
        np.abs(directions[:, :1]) < 0.9, np.array([[1.0, 0.0, 0.0]]), np.array([[0.0, 1.0, 0.0]])
    )
    e1 = np.cross(directions, helper)
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    e2 = np.cross(directions, e1)
    return e1, e2


@dataclass
class FrontDepthMaps:
    """Orthographic front-depth maps, one per approach direction, over a common square grid."""

    directions: np.ndarray  # (D, 3)
    e1: np.ndarray  # (D, 3)
    e2: np.ndarray  # (D, 3)
    center: np.ndarray  # (3,)
    pixel: float
    depth: np.ndarray  # (D, H, H) float32, +inf where empty
    pooled: np.ndarray  # (D, H / pool, H / pool)
    pool: int
    seen: np.ndarray  # (D, S, S) bool: some point (object or table) lies in the column
    seen_cell: float

    @classmethod
    def build(
        cls,
        points: np.ndarray,
        directions: np.ndarray,
        center: np.ndarray,
        half_extent: float,
        pixel: float,
        pool: int,
        background: np.ndarray,
        seen_cell: float,
        observed: tuple[np.ndarray, np.ndarray],
    ) -> FrontDepthMaps:
        """Maps of the object `points`; `background` (the table's points) only marks columns
        as seen; `observed` is the (lower, upper) box the cloud covers."""
        e1, e2 = plane_bases(directions)
        size = int(np.ceil(2.0 * half_extent / (pixel * pool))) * pool
        depth = _front_depth(points, directions, e1, e2, center, pixel, size)
        pooled = depth.reshape(len(directions), size // pool, pool, size // pool, pool).min(
            axis=(2, 4)
        )
        # Seen columns on a coarser grid: sparse sampling leaves no empty cell there, a hole
        # in the cloud as large as a cup's inside does.
        seen_size = int(np.ceil(2.0 * half_extent / seen_cell))
        seen = _seen_columns(
            (points, background), directions, e1, e2, center, seen_cell, seen_size, observed
        )
        return cls(directions, e1, e2, center, pixel, depth, pooled, pool, seen, seen_cell)

    @classmethod
    def over_workspace(
        cls,
        points: np.ndarray,
        table_points: np.ndarray,
        directions: np.ndarray,
        lower: np.ndarray,
        upper: np.ndarray,
        hand: HandGeometry,
        config: AntipodalDetectorConfig,
    ) -> FrontDepthMaps:
        """Maps of the object `points` on a grid centred on the workspace box `lower`..`upper`,
        wide enough for the hand's casing over anything within the crop margin."""
        cfg = config
        center = 0.5 * (lower + upper)
        half_extent = 0.5 * float(np.linalg.norm(upper - lower)) + cfg.crop_margin
        half_extent += 0.5 * hand.palm_width + 0.01
        return cls.build(
            points,
            directions,
            center,
            half_extent,
            cfg.pixel_size,
            cfg.palm_pool,
            table_points,
            cfg.seen_cell,
            (lower - cfg.observed_margin, upper + cfg.observed_margin),
        )

    def lookup(
        self,
        k: np.ndarray,
        u: np.ndarray,
        v: np.ndarray,
        pooled: bool = False,
        seen: bool = False,
    ) -> np.ndarray:
        """Front depth (metres along the approach) at plane coordinates `u`, `v` of maps `k`,
        or with `seen` whether any point lies in those columns.

        `u`, `v` are in cells of the chosen grid, measured from `center`; `k` broadcasts
        against them. The grid's border cells are empty and off-grid reads land there.
        """
        grid = self.pooled if pooled else self.depth
        if seen:
            grid = self.seen
            scale = np.float32(self.pixel / self.seen_cell)
            u, v = u * scale, v * scale
        size = grid.shape[1]
        half = np.float32(size / 2)
        i = np.clip(np.floor(u + half).astype(np.int32), 0, size - 1)
        j = np.clip(np.floor(v + half).astype(np.int32), 0, size - 1)
        flat = (np.asarray(k, dtype=np.int32) * size + i) * size + j
        return np.take(grid.reshape(-1), flat)


def _plane_cells(
    points: np.ndarray, e1: np.ndarray, e2: np.ndarray, center: np.ndarray, cell: float, size: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(N, D) grid cells u, v of `points` on every direction's plane, the direction index of
    each, and whether they fall on the `size` x `size` grid of `cell` edge around `center`."""
    rel = points - center
    u = np.floor((rel @ e1.T) / cell + size / 2).astype(np.int64)  # (N, D)
    v = np.floor((rel @ e2.T) / cell + size / 2).astype(np.int64)
    inside = (u >= 0) & (u < size) & (v >= 0) & (v < size)
    k = np.broadcast_to(np.arange(len(e1)), u.shape)
    return u, v, k, inside


def _front_depth(
    points: np.ndarray,
    directions: np.ndarray,
    e1: np.ndarray,
    e2: np.ndarray,
    center: np.ndarray,
    pixel: float,
    size: int,
) -> np.ndarray:
    """(D, size, size) float32 front depth of `points`, +inf where empty and on the border
    (off-grid reads are clipped onto it)."""
    u, v, k, inside = _plane_cells(points, e1, e2, center, pixel, size)
    flat = (k[inside] * size + u[inside]) * size + v[inside]
    along = (points @ directions.T).astype(np.float32)
    depth = np.full(len(directions) * size * size, np.inf, dtype=np.float32)
    np.minimum.at(depth, flat, along[inside])
    depth = depth.reshape(len(directions), size, size)
    _clear_border(depth)
    return depth


def _clear_border(depth: np.ndarray) -> None:
    """Empty the border cells of (D, size, size) maps in place: off-grid reads land there."""
    for border in (np.s_[:, 0, :], np.s_[:, -1, :], np.s_[:, :, 0], np.s_[:, :, -1]):
        depth[border] = np.inf


def _seen_columns(
    clouds: tuple[np.ndarray, ...],
    directions: np.ndarray,
    e1: np.ndarray,
    e2: np.ndarray,
    center: np.ndarray,
    cell: float,
    size: int,
    observed: tuple[np.ndarray, np.ndarray],
) -> np.ndarray:
    """(D, size, size) bool: some point of `clouds` lies in the column, or the column's line
    misses the `observed` (lower, upper) box."""
    seen = np.zeros((len(directions), size, size), dtype=bool)
    for p in clouds:
        u, v, k, inside = _plane_cells(p, e1, e2, center, cell, size)
        seen[k[inside], u[inside], v[inside]] = True
    # Only the observed box can hold unseen columns: a column whose line misses it lies where
    # the cloud was cropped away, and there nothing is known either way.
    lo, hi = observed
    idx = (np.arange(size) + 0.5 - size / 2) * cell
    gu, gv = np.meshgrid(idx, idx, indexing="ij")
    origin = (
        center
        + gu[None, ..., None] * e1[:, None, None, :]
        + gv[None, ..., None] * e2[:, None, None, :]
    )  # (D, S, S, 3), on the plane through `center`
    d = directions[:, None, None, :]
    with np.errstate(divide="ignore", invalid="ignore"):
        t0, t1 = (lo - origin) / d, (hi - origin) / d
    near = np.nanmax(np.where(np.isnan(t0), -np.inf, np.minimum(t0, t1)), axis=-1)
    far = np.nanmin(np.where(np.isnan(t1), np.inf, np.maximum(t0, t1)), axis=-1)
    seen |= near > far
    return seen
