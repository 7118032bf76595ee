"""The built-in detector: antipodal grasp sampling on a point cloud, checked by depth maps.

How it works, in the world frame (metres):

1. Crop the cloud to the workspace, split off the table (points in a layer above the
   workspace's lower z as thick as the table points' noise, `table_layer`; the table is then a
   plane the hand stays above), thin it to voxels and drop floaters.
2. Estimate normals by PCA (unless given).
3. Approach directions come from a fixed set: straight down and rings tilted from it (the
   top-down cone). For every direction, render the object points into an orthographic
   *front-depth map*: per pixel, the smallest coordinate along the approach, i.e. the first
   material the hand meets when it moves in along that direction.
4. Sample contact points on the cloud. Each gets approaches (straight down, the set's direction
   closest to its inward normal, one random direction of the cone), closing directions (its
   normal projected across the approach, the antipodal choice, plus evenly turned ones), and
   several depths of the TCP behind the contact.
5. For every candidate, read the front-depth map along the closing axis under the pads (every
   cell across their breadth). The run of occupied cells through the contact is the object
   between the fingers: it sets the opening width and re-centres the TCP. The candidate is
   dropped when the run is wider than the hand or the fingertips reach less than `min_depth`
   past its first material, when the columns the fingers sweep through on the way in hold
   material in front of the fingertips, when any corner of the hand goes below the table, when
   the hand casing's footprint holds material in front of its face, or when the surface normals
   where the pads meet the run's ends fall outside the friction cone.
6. Score antipodality, support (how much of the pads' length the material between them fills),
   and approach (straight down is best), suppress near-duplicates, keep the best `top_k`, and
   tighten their widths to the points between the pads (the maps' cells overstate them).

Because a front-depth map stores the first material along the approach, the finger and casing
checks cover the whole straight-line path in, not only the final pose. Isolated holes in a
noisy cloud are bridged by a gap tolerance along the closing axis; a hole that hides the
material a finger would land on cannot be told from free space.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from rgbgrasp_agent.grasping.detector import WorkspaceLike, validate_point_cloud, workspace_bounds
from rgbgrasp_agent.grasping.grasp import Grasp
from rgbgrasp_agent.grasping.hand import PANDA_HAND, HandGeometry
from rgbgrasp_agent.grasping.nms import grasp_nms
from rgbgrasp_agent.grasping.point_cloud import (
    estimate_normals,
    radius_inlier_mask,
    voxel_downsample,
)


@dataclass(frozen=True)
class AntipodalDetectorConfig:
    """Settings of `AntipodalGraspDetector`. Lengths in metres, angles in degrees."""

    hand: HandGeometry = field(default_factory=lambda: PANDA_HAND)
    """The hand whose grasps are detected and checked for collision."""
    top_k: int = 32
    """How many grasps to return at most, after suppression."""
    seed: int = 0
    """Seed of the contact and direction sampling when `detect` gets none."""
    voxel_size: float = 0.003
    """Voxel edge for thinning the cloud; bounds the cost on dense clouds."""
    crop_margin: float = 0.05
    """Points this far outside the workspace still count as obstacles (never as contacts): a
    pile spills over the workspace's edges, and a finger that lands on the spilled part of an
    object fails the grasp as surely as one inside."""
    table_margin: float = 0.008
    """At most this thick a layer above the table top counts as table (a noisy cloud's table
    points scatter this far); see `table_margin_min`."""
    table_margin_min: float = 0.002
    """At least this thick a layer counts as table. Between the two, the layer is the table
    points' own spread (4 robust standard deviations above this minimum): an object's lowest
    part inside the layer is invisible to the collision checks, so the layer is kept as thin as
    the cloud allows and the hand never goes into it."""
    table_clearance: float = 0.003
    """Lowest allowed height of any hand corner above the table top (and never lower than the
    table layer)."""
    outlier_radius: float = 0.01
    """Radius of the floater test."""
    outlier_min_neighbors: int = 4
    """Points with fewer neighbours within `outlier_radius` are dropped as floaters."""
    normal_neighbors: int = 30
    """Neighbours in the PCA normal estimate; many, so that millimetre noise barely tilts them."""
    num_contacts: int = 256
    """Contact points sampled on the cloud."""
    cone_tilts: tuple[float, ...] = (0.0, 25.0, 50.0)
    """Tilts from straight down of the approach-direction rings; the last is the cone's edge."""
    cone_azimuths: int = 8
    """Directions per tilted ring."""
    closing_angles: int = 3
    """Evenly turned closing directions per approach, besides the antipodal one."""
    depths: tuple[float, ...] | None = None
    """TCP offsets (metres) behind the sampled contact along the approach; negative puts the
    TCP in front of it. None: five from the fingertips just past the contact to the casing
    just short of it (`candidate_depths`). One more per candidate puts the fingertips just
    above the table."""
    pixel_size: float = 0.0025
    """Cell of the front-depth maps and of the closing-axis profile."""
    palm_pool: int = 3
    """The casing check reads maps min-pooled by this factor (coarser but conservative)."""
    finger_clearance: float = 0.0075
    """Free gap left between the object and each open finger; part of the width. Generous, as
    the cloud's surface may lie inside the true one (noise, a simulator's convex hulls)."""
    min_finger_clearance: float = 0.004
    """The clearance shrinks to this for objects nearly as wide as the hand's opening."""
    gap_tolerance: float = 0.005
    """Holes up to this long along the closing axis are bridged (noise, missing points)."""
    palm_margin: float = 0.004
    """Material this close in front of the casing face counts as a collision."""
    min_chord: float = 0.004
    """Thinnest object extent between the fingers worth grasping."""
    min_depth: float = 0.01
    """Least reach of the fingertips past the first material between them: a pinch of a rim's
    top few millimetres slips."""
    friction_cone: float = 35.0
    """Largest angle between a contact normal and the closing axis (friction coefficient 0.7)."""
    min_antipodal: float = 0.3
    """Smallest antipodal quality (mean over both contacts, in [0, 1]) of a returned grasp."""
    contact_radius: float = 0.006
    """Radius around a finger contact whose normals judge antipodality."""
    unseen_blocks_fingers: bool = True
    """Finger columns with no point at all (not even the table) count as blocked."""
    seen_cell: float = 0.01
    """Cell of the seen-columns grid: holes in the cloud smaller than this are not unseen."""
    observed_margin: float = 0.045
    """The cloud is taken to cover the workspace grown by this; only columns through that box
    can be unseen (beyond it the cloud was cropped, and nothing is known either way)."""
    min_table_points: int = 200
    """Below this many table points the cloud is taken to be cropped above the table, and
    `unseen_blocks_fingers` is not applied."""
    edge_window: int = 8
    """Cells inwards from each end of the run searched for the outline across the pad."""
    unknown_contact_quality: float = 0.25
    """Antipodal quality of a contact with no points within `contact_radius` (a hole, an unseen
    face), averaged with what the silhouette says there."""
    nms_distance: float = 0.02
    """TCPs closer than this may be duplicates."""
    nms_angle: float = 30.0
    """Axes closer than this may be duplicates."""
    weight_antipodal: float = 0.4
    """Score weight of antipodality."""
    weight_support: float = 0.35
    """Score weight of support."""
    weight_approach: float = 0.25
    """Score weight of approach verticality."""
    hand_x_hint: tuple[float, float, float] = (1.0, 0.0, 0.0)
    """World direction the TCP x axis should lean towards, of the two equivalent finger orders:
    the hand's x at rest. For a Panda at the world origin reaching along +x (this project's
    layout), +x keeps the last wrist joint near the middle of its range."""
    batch_size: int = 4096
    """Candidates evaluated per vectorised batch (bounds memory)."""


def table_layer(heights: np.ndarray, thinnest: float, thickest: float) -> float:
    """Thickness (m) of the layer above the table top that counts as table.

    `heights` are the cloud's heights above the table top (m). The table points' noise is
    estimated from those within `thickest` of the top (median absolute height, scaled to a
    standard deviation); the layer is 4 of those above `thinnest`, at most `thickest`. A cloud
    with too few points near the table gets the thickest layer."""
    near = np.abs(heights[np.abs(heights) < thickest])
    if len(near) < 50:
        return thickest
    sigma = 1.4826 * float(np.median(near))
    return float(np.clip(thinnest + 4.0 * sigma, thinnest, thickest))


def candidate_depths(hand: HandGeometry, count: int = 5, margin: float = 0.006) -> np.ndarray:
    """TCP offsets behind a contact that put it between `margin` beyond the fingertips' plane
    and `margin` short of the casing: every depth at which the pads can hold it."""
    return np.linspace(-(hand.tip_z - margin), -hand.palm_z - margin, count)


def approach_directions(tilts_deg: tuple[float, ...], azimuths: int) -> np.ndarray:
    """(D, 3) unit approach directions: straight down (0, 0, -1) and rings tilted from it."""
    directions = []
    for tilt in tilts_deg:
        t = np.deg2rad(tilt)
        if t < 1e-9:
            directions.append([0.0, 0.0, -1.0])
            continue
        for a in np.arange(azimuths) * (2.0 * np.pi / azimuths):
            directions.append([np.sin(t) * np.cos(a), np.sin(t) * np.sin(a), -np.cos(t)])
    return np.asarray(directions)


def _plane_bases(directions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors (D, 3) each, orthogonal to each direction and to each other."""
    helper = np.where(
        np.abs(directions[:, :1]) < 0.9, np.array([[1.0, 0.0, 0.0]]), np.array([[0.0, 1.0, 0.0]])
    )
    e1 = np.cross(directions, helper)
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    e2 = np.cross(directions, e1)
    return e1, e2


@dataclass
class _FrontDepthMaps:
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
    ) -> _FrontDepthMaps:
        """Maps of the object `points`; `background` (the table's points) only marks columns
        as seen; `observed` is the (lower, upper) box the cloud covers."""
        e1, e2 = _plane_bases(directions)
        size = int(np.ceil(2.0 * half_extent / (pixel * pool))) * pool

        def cells(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            rel = p - center
            u = np.floor((rel @ e1.T) / pixel + size / 2).astype(np.int64)  # (N, D)
            v = np.floor((rel @ e2.T) / pixel + size / 2).astype(np.int64)
            inside = (u >= 0) & (u < size) & (v >= 0) & (v < size)
            k = np.broadcast_to(np.arange(len(directions)), u.shape)
            return (k[inside] * size + u[inside]) * size + v[inside], inside

        flat, inside = cells(points)
        along = (points @ directions.T).astype(np.float32)
        depth = np.full(len(directions) * size * size, np.inf, dtype=np.float32)
        np.minimum.at(depth, flat, along[inside])
        # Seen columns on a coarser grid: sparse sampling leaves no empty cell there, a hole
        # in the cloud as large as a cup's inside does.
        seen_size = int(np.ceil(2.0 * half_extent / seen_cell))
        seen = np.zeros((len(directions), seen_size, seen_size), dtype=bool)
        for p in (points, background):
            rel = p - center
            su = np.floor((rel @ e1.T) / seen_cell + seen_size / 2).astype(np.int64)
            sv = np.floor((rel @ e2.T) / seen_cell + seen_size / 2).astype(np.int64)
            inside = (su >= 0) & (su < seen_size) & (sv >= 0) & (sv < seen_size)
            k = np.broadcast_to(np.arange(len(directions)), su.shape)
            seen[k[inside], su[inside], sv[inside]] = True
        # Only the observed box can hold unseen columns: a column whose line misses it lies
        # where the cloud was cropped away, and there nothing is known either way.
        lo, hi = observed
        idx = (np.arange(seen_size) + 0.5 - seen_size / 2) * seen_cell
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
        depth = depth.reshape(len(directions), size, size)
        for border in (np.s_[:, 0, :], np.s_[:, -1, :], np.s_[:, :, 0], np.s_[:, :, -1]):
            depth[border] = np.inf
        pooled = depth.reshape(len(directions), size // pool, pool, size // pool, pool).min(
            axis=(2, 4)
        )
        return cls(directions, e1, e2, center, pixel, depth, pooled, pool, seen, seen_cell)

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


class AntipodalGraspDetector:
    """Antipodal sampling detector for a parallel-jaw hand; see the module docstring.

    Keyword arguments override fields of `AntipodalDetectorConfig`, so
    `make_detector("antipodal", top_k=8)` works; or pass a whole `config`.
    """

    def __init__(self, config: AntipodalDetectorConfig | None = None, **overrides: object):
        base = config if config is not None else AntipodalDetectorConfig()
        if overrides:
            base = AntipodalDetectorConfig(**{**base.__dict__, **overrides})
        self.config = base
        self._directions = approach_directions(base.cone_tilts, base.cone_azimuths)
        self.last_counts: dict[str, int] = {}
        """Candidates left after each check in the last `detect` call (diagnostics)."""

    def _count(self, stage: str, survivors: np.ndarray) -> None:
        n = int(survivors.sum()) if survivors.dtype == bool else len(survivors)
        self.last_counts[stage] = self.last_counts.get(stage, 0) + n

    def detect(
        self,
        points: np.ndarray,
        workspace: WorkspaceLike,
        *,
        normals: np.ndarray | None = None,
        colors: np.ndarray | None = None,
        seed: int | None = None,
    ) -> list[Grasp]:
        """Grasps on the cloud, best first (see `GraspDetector.detect`); colours are unused."""
        points, normals, _ = validate_point_cloud(points, normals, colors)
        lower, upper = workspace_bounds(workspace)
        cfg = self.config
        hand = cfg.hand
        rng = np.random.default_rng(cfg.seed if seed is None else seed)
        table_z = lower[2]

        near = np.all(
            (points >= lower - cfg.crop_margin) & (points <= upper + cfg.crop_margin), axis=1
        )
        layer = table_layer(points[near, 2] - table_z, cfg.table_margin_min, cfg.table_margin)
        above = points[:, 2] > table_z + layer
        floor_z = table_z + max(cfg.table_clearance, layer)  # lowest any part of the hand goes
        keep = near & above
        obj = points[keep]
        obj_normals = normals[keep] if normals is not None else None
        if len(obj) < cfg.outlier_min_neighbors + 1:
            return []
        obj, obj_normals = voxel_downsample(obj, cfg.voxel_size, obj_normals)
        tree = cKDTree(obj)
        inliers = radius_inlier_mask(obj, cfg.outlier_radius, cfg.outlier_min_neighbors, tree)
        obj = obj[inliers]
        if len(obj) < cfg.outlier_min_neighbors + 1:
            return []
        tree = cKDTree(obj)
        normals_of = _LazyNormals(
            obj, tree, cfg.normal_neighbors, None if obj_normals is None else obj_normals[inliers]
        )

        contact_ok = np.all((obj >= lower) & (obj <= upper), axis=1)
        contact_pool = np.flatnonzero(contact_ok)
        if len(contact_pool) == 0:
            return []

        center = 0.5 * (lower + upper)
        half_extent = 0.5 * float(np.linalg.norm(upper - lower)) + cfg.crop_margin
        half_extent += 0.5 * hand.palm_width + 0.01
        # The table's points only say which columns the cameras saw; without enough of them
        # (a cloud cropped above the table) no column can be judged unseen.
        table_points, _ = voxel_downsample(points[near & ~above], cfg.voxel_size)
        judge_unseen = cfg.unseen_blocks_fingers and len(table_points) >= cfg.min_table_points
        maps = _FrontDepthMaps.build(
            obj,
            self._directions,
            center,
            half_extent,
            cfg.pixel_size,
            cfg.palm_pool,
            table_points,
            cfg.seen_cell,
            (lower - cfg.observed_margin, upper + cfg.observed_margin),
        )

        ci, di, closing = self._candidates(normals_of, contact_pool, rng)
        self.last_counts = {"rays": len(ci)}
        results = [
            self._evaluate(
                obj[ci[s]], di[s], closing[s], maps, tree, normals_of, floor_z, judge_unseen
            )
            for s in _batches(len(ci), cfg.batch_size)
        ]
        fields = {name: np.concatenate([r[name] for r in results]) for name in results[0]}
        if len(fields["score"]) == 0:
            self.last_counts["kept"] = 0
            return []
        kept = grasp_nms(
            fields["position"],
            fields["approach"],
            fields["closing"],
            fields["score"],
            cfg.nms_distance,
            np.deg2rad(cfg.nms_angle),
            cfg.top_k,
        )
        fields = {name: value[kept] for name, value in fields.items()}
        self.last_counts["kept"] = len(kept)
        self._refine_width(fields, obj, tree)
        return [self._to_grasp(fields, i) for i in range(len(kept))]

    def _refine_width(self, fields: dict[str, np.ndarray], obj: np.ndarray, tree: cKDTree) -> None:
        """Tighten the opening of the kept grasps to the points between the pads, in place.

        The maps' cells put each run's ends up to a cell's diagonal too far out; the points
        themselves say where the material ends. Only shrinking is allowed, and the fingers then
        lie inside the space the map checks cleared, so no check is invalidated.
        """
        cfg = self.config
        hand = cfg.hand
        for i in range(len(fields["score"])):
            p, y, z = fields["position"][i], fields["closing"][i], fields["approach"][i]
            x = np.cross(y, z)
            half_chord = 0.5 * fields["width"][i] - fields["clearance"][i]
            near = tree.query_ball_point(p, r=half_chord + hand.finger_width + hand.finger_length)
            local = (obj[near] - p) @ np.column_stack([x, y, z])
            between = (
                (np.abs(local[:, 0]) <= 0.5 * hand.finger_width)
                & (local[:, 2] <= hand.tip_z)
                & (np.abs(local[:, 1]) <= half_chord)
            )
            if between.sum() < 2:
                continue
            lo, hi = local[between, 1].min(), local[between, 1].max()
            fields["position"][i] = p + 0.5 * (lo + hi) * y
            fields["width"][i] = min(hi - lo + 2.0 * cfg.finger_clearance, fields["width"][i])

    def _candidates(
        self,
        normals_of: _LazyNormals,
        contact_pool: np.ndarray,
        rng: np.random.Generator,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Candidate rays: (contact index, approach direction index, closing axis (3,)) arrays.

        Each ray is tried at every TCP depth of the config in `_evaluate`.
        """
        cfg = self.config
        dirs = self._directions
        count = cfg.num_contacts
        contacts = rng.choice(contact_pool, size=count, replace=len(contact_pool) < count)
        n = normals_of(contacts)

        # Approaches: straight down; the cone direction nearest to the inward normal (upward
        # normals only, so the hand never comes from below); one random cone direction.
        inward = dirs @ (-n).T  # (D, M)
        nearest = np.argmax(inward, axis=0)
        max_tilt = np.deg2rad(max(cfg.cone_tilts))
        facing_up = n[:, 2] > np.cos(max_tilt + np.deg2rad(10.0))
        normal_dir = np.where(facing_up, nearest, rng.integers(0, len(dirs), size=count))
        random_dir = rng.integers(0, len(dirs), size=count)
        approach_idx = np.stack([np.zeros(count, dtype=int), normal_dir, random_dir], axis=1)

        m_idx = np.repeat(np.arange(count), approach_idx.shape[1])
        d_idx = approach_idx.reshape(-1)
        z = dirs[d_idx]
        e1, e2 = _plane_bases(dirs)
        e1, e2 = e1[d_idx], e2[d_idx]

        # Closing axes: the normal across the approach (antipodal) when it is mostly across it,
        # else a random one; then evenly turned ones.
        nn = n[m_idx]
        across = nn - np.einsum("ij,ij->i", nn, z)[:, None] * z
        across_len = np.linalg.norm(across, axis=1)
        theta0 = rng.uniform(0.0, np.pi, size=len(m_idx))
        random_axis = np.cos(theta0)[:, None] * e1 + np.sin(theta0)[:, None] * e2
        antipodal = np.where(
            (across_len > 0.5)[:, None], across / np.maximum(across_len, 1e-9)[:, None], random_axis
        )
        axes = [antipodal]
        base = np.arctan2(
            np.einsum("ij,ij->i", antipodal, e2), np.einsum("ij,ij->i", antipodal, e1)
        )
        for j in range(1, cfg.closing_angles + 1):
            t = base + j * np.pi / (cfg.closing_angles + 1)
            axes.append(np.cos(t)[:, None] * e1 + np.sin(t)[:, None] * e2)
        axes = np.stack(axes, axis=1)  # (M * A, C, 3)

        n_axes = axes.shape[1]
        ci = np.repeat(contacts[m_idx], n_axes)
        di = np.repeat(d_idx, n_axes)
        return ci, di, axes.reshape(-1, 3)

    def _evaluate(
        self,
        contact: np.ndarray,
        di: np.ndarray,
        closing: np.ndarray,
        maps: _FrontDepthMaps,
        tree: cKDTree,
        normals_of: _LazyNormals,
        floor_z: float,
        judge_unseen: bool,
    ) -> dict[str, np.ndarray]:
        """Width, collision checks and score of a batch of rays at every TCP depth.

        Only the candidates that pass every check are returned; no corner of the hand goes
        below `floor_z` (m, world). With `judge_unseen`, finger columns where the cloud shows
        nothing are blocked.
        """
        cfg = self.config
        hand = cfg.hand
        pix = cfg.pixel_size
        z = maps.directions[di]
        y = closing
        x = np.cross(y, z)
        rel = contact - maps.center
        e1, e2 = maps.e1[di], maps.e2[di]

        def plane(vectors: np.ndarray, cell: float) -> tuple[np.ndarray, np.ndarray]:
            u = np.einsum("ij,ij->i", vectors, e1) / cell
            v = np.einsum("ij,ij->i", vectors, e2) / cell
            return u.astype(np.float32), v.astype(np.float32)

        # Profile along the closing axis under the pads: the first material along the approach.
        # The TCP depths of a ray share its plane coordinates, so the maps are read once per ray.
        max_chord = hand.max_width - 2.0 * cfg.min_finger_clearance
        reach = max_chord + cfg.finger_clearance + hand.finger_thickness + 2.0 * pix
        half_bins = int(np.ceil(reach / pix))
        s = np.arange(-half_bins, half_bins + 1) * pix  # (B,)
        # Across the pads every cell, so no thin feature slips between two samples.
        n_across = max(int(np.ceil((hand.finger_width - pix) / pix)) + 1, 2)
        xs = np.linspace(-0.5, 0.5, n_across) * (hand.finger_width - pix)
        cu, cv = plane(rel, pix)
        yu, yv = plane(y, 1.0)
        xu, xv = plane(x, 1.0)
        s32, xs32 = s.astype(np.float32) / pix, xs.astype(np.float32) / pix
        u = cu[:, None, None] + s32[None, :, None] * yu[:, None, None] + xs32 * xu[:, None, None]
        v = cv[:, None, None] + s32[None, :, None] * yv[:, None, None] + xs32 * xv[:, None, None]
        ray_front = maps.lookup(di[:, None, None], u, v).min(axis=2)  # (R, B), absolute
        if judge_unseen:
            ray_unseen = ~maps.lookup(di[:, None, None], u, v, seen=True).all(axis=2)  # (R, B)
        else:
            ray_unseen = np.zeros(ray_front.shape, dtype=bool)

        depths = candidate_depths(hand) if cfg.depths is None else np.asarray(cfg.depths, float)
        # Besides the fixed depths, the deepest the table allows: fingertips just above it.
        # Low objects fit in the pads only there, between two fixed depths.
        tips_low = floor_z + 0.002
        deepest = (tips_low - contact[:, 2]) / np.minimum(z[:, 2], -1e-6) - hand.tip_z
        deepest = np.clip(deepest, depths.min(), depths.max())
        offsets = np.concatenate([np.tile(depths, (len(contact), 1)), deepest[:, None]], axis=1)
        n_rays, n_depths = offsets.shape
        rep = np.repeat(np.arange(n_rays), n_depths)
        offset = offsets.reshape(-1)
        z, y, x, di = z[rep], y[rep], x[rep], di[rep]
        tcp = contact[rep] + offset[:, None] * z
        c_depth = np.einsum("ij,ij->i", tcp, z)
        cu, cv, yu, yv, xu, xv = (w[rep] for w in (cu, cv, yu, yv, xu, xv))
        front = ray_front[rep] - c_depth[:, None].astype(np.float32)  # (N, B), TCP-relative
        occupied = front < hand.tip_z
        free = ~occupied

        # The run of occupied cells through the centre, bridging short holes.
        g = max(int(round(cfg.gap_tolerance / pix)), 0) + 1  # a gap is g free cells
        center = half_bins
        nb = len(s)
        free_cs = np.concatenate([np.zeros((len(tcp), 1), int), np.cumsum(free, axis=1)], axis=1)
        starts = np.arange(nb - g + 1)
        gap_at = (free_cs[:, starts + g] - free_cs[:, starts]) == g  # window [j, j + g) free
        right_ok = gap_at & (starts > center)[None, :]
        left_ok = gap_at & (starts + g - 1 < center)[None, :]
        has_right = right_ok.any(axis=1)
        has_left = left_ok.any(axis=1)
        right_end = np.argmax(right_ok, axis=1) - 1  # last occupied bin of the run
        left_end = (nb - g + 1 - 1 - np.argmax(left_ok[:, ::-1], axis=1)) + g  # first occupied
        a = s[np.clip(left_end, 0, nb - 1)] - 0.5 * pix
        b = s[np.clip(right_end, 0, nb - 1)] + 0.5 * pix
        chord = b - a
        ok = has_right & has_left & occupied[:, center] & (chord <= max_chord)
        ok &= chord >= cfg.min_chord
        self._count("width fits", ok)
        # The clearance gives way, down to its minimum, to objects nearly as wide as the hand.
        clearance = np.minimum(cfg.finger_clearance, 0.5 * (hand.max_width - chord))
        width = chord + 2.0 * clearance
        shift = 0.5 * (a + b)

        # The fingers' swept columns: nothing in front of the fingertips there, and something
        # seen there at all (a column the cameras never saw, such as a cup's inside, is not
        # known to be free).
        blocked = occupied | ray_unseen[rep]
        occ_cs = np.concatenate([np.zeros((len(tcp), 1), int), np.cumsum(blocked, axis=1)], 1)

        def occupied_between(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
            i0 = np.clip(np.floor(lo / pix + half_bins + 0.5).astype(int), 0, nb)
            i1 = np.clip(np.ceil(hi / pix + half_bins + 0.5).astype(int), 0, nb)
            rows = np.arange(len(tcp))
            return occ_cs[rows, np.maximum(i1, i0)] - occ_cs[rows, i0]

        t = hand.finger_thickness
        inner_r = b + clearance
        inner_l = a - clearance
        ok &= occupied_between(inner_r, inner_r + t) == 0
        ok &= occupied_between(inner_l - t, inner_l) == 0
        self._count("fingers free", ok)

        run_bins = (np.arange(nb)[None, :] >= left_end[:, None]) & (
            np.arange(nb)[None, :] <= right_end[:, None]
        )
        material_front = np.where(run_bins & occupied, front, np.inf).min(axis=1)
        # Where each pad starts touching: the first material in the run's outermost columns.
        rows = np.arange(len(tcp))
        edge_front = np.stack(
            [front[rows, np.clip(left_end, 0, nb - 1)], front[rows, np.clip(right_end, 0, nb - 1)]],
            axis=1,
        )
        fill = np.clip((hand.tip_z - np.maximum(front, hand.palm_z)) / hand.finger_length, 0, 1)
        support = np.where(run_bins & occupied, fill, 0.0).sum(axis=1) / np.maximum(
            run_bins.sum(axis=1), 1
        )

        # From here on, each check keeps only the candidates that passed the ones before it.
        c = {
            "tcp": tcp, "z": z, "y": y, "x": x, "di": di, "c_depth": c_depth,
            "width": width, "clearance": clearance, "shift": shift,
            "material_front": material_front, "support": support, "edge_front": edge_front,
            "ends": np.stack([left_end, right_end], axis=1),
            "cu": cu, "cv": cv, "yu": yu, "yv": yv, "xu": xu, "xv": xv,
        }  # fmt: skip
        ok &= hand.tip_z - material_front >= cfg.min_depth
        self._count("deep enough", ok)
        c = _select(c, ok)
        if len(c["tcp"]) == 0:
            return _empty_fields()
        c["position"] = c["tcp"] + c["shift"][:, None] * c["y"]

        # The table: every corner of the fingers and the casing stays above it.
        c = _select(c, self._corner_heights(c).min(axis=1) >= floor_z)
        self._count("above table", c["tcp"])

        # The casing's footprint, on the pooled maps: nothing in front of its face. Samples are
        # one pooled cell apart, in units of fine cells like cu, cv.
        pool = cfg.palm_pool
        cell = pix * pool
        px = np.arange(-0.5 * hand.palm_thickness, 0.5 * hand.palm_thickness + cell, cell)
        py = np.arange(-0.5 * hand.palm_width, 0.5 * hand.palm_width + cell, cell)
        px = np.minimum(px, 0.5 * hand.palm_thickness) / pix
        py = np.minimum(py, 0.5 * hand.palm_width) / pix
        gx, gy = np.meshgrid(px, py, indexing="ij")
        gx, gy = gx.reshape(-1).astype(np.float32), gy.reshape(-1).astype(np.float32)
        along_y = (c["shift"] / pix).astype(np.float32)[:, None] + gy[None, :]
        u = (c["cu"][:, None] + along_y * c["yu"][:, None] + gx * c["xu"][:, None]) / pool
        v = (c["cv"][:, None] + along_y * c["yv"][:, None] + gx * c["xv"][:, None]) / pool
        palm_front = maps.lookup(c["di"][:, None], u, v, pooled=True).min(axis=1) - c["c_depth"]
        c = _select(c, palm_front >= hand.palm_z + cfg.palm_margin)
        self._count("casing free", c["tcp"])
        if len(c["tcp"]) == 0:
            return _empty_fields()

        silhouette = self._silhouette_alignment(c, maps, s, xs)  # (N, 2)

        # Antipodality: normals where each pad meets the material, sampled over the pad: across
        # its breadth, and along the approach between the first material of the run's outermost
        # column and the fingertips. The rim itself is left out: its normals blend the top and
        # the side, and a side the cameras missed leaves only the rim, which then counts as no
        # evidence (scored low) rather than as a bad contact. A corner shows both its faces.
        position, x, y, z = c["position"], c["x"], c["y"], c["z"]
        cos_cone = np.cos(np.deg2rad(cfg.friction_cone))
        ok = np.ones(len(position), dtype=bool)
        quality, evidence = [], []
        for side, sign in enumerate((-1.0, 1.0)):
            start = np.minimum(np.maximum(c["edge_front"][:, side], hand.palm_z), hand.tip_z)
            base = position + (sign * (0.5 * c["width"] - c["clearance"]))[:, None] * y
            samples = []
            for across in (-0.4, 0.0, 0.4):
                for along in (0.4, 0.8):
                    level = start + along * (hand.tip_z - start)
                    contact = base + level[:, None] * z + across * hand.finger_width * x
                    dist, nbr = tree.query(contact, k=4, distance_upper_bound=cfg.contact_radius)
                    found = np.isfinite(dist)
                    align = np.abs(np.einsum("nkj,nj->nk", normals_of(np.where(found, nbr, 0)), y))
                    samples.append(np.where(found, align, np.nan))
            samples = np.concatenate(samples, axis=1)  # (N, 24), NaN where no point
            count = np.isfinite(samples).sum(axis=1)
            # A high quantile, not the mean: near an edge PCA blends the two faces' normals,
            # and the points a little further from the edge tell the face's true direction.
            ranked = np.sort(np.where(np.isfinite(samples), samples, -1.0), axis=1)  # NaN first
            rank = samples.shape[1] - count + np.round(0.75 * np.maximum(count - 1, 0)).astype(int)
            observed = ranked[np.arange(len(ranked)), np.minimum(rank, samples.shape[1] - 1)]
            # The normals see the face's tilt, the silhouette sees a corner the normals may miss
            # (or, with no points on an unseen face, is the only evidence there is).
            mean_align = np.where(
                count > 0, np.minimum(observed, silhouette[:, side]), silhouette[:, side]
            )
            q = np.clip((mean_align - cos_cone) / (1.0 - cos_cone), 0.0, 1.0)
            quality.append(np.where(count > 0, q, 0.5 * (q + cfg.unknown_contact_quality)))
            evidence.append(count > 0)
            ok &= mean_align >= cos_cone
        ok &= evidence[0] | evidence[1]
        c["antipodal"] = 0.5 * (quality[0] + quality[1])
        ok &= c["antipodal"] >= cfg.min_antipodal
        c = _select(c, ok)
        self._count("antipodal", c["tcp"])

        cos_tilt = np.cos(np.deg2rad(max(cfg.cone_tilts)))
        c["verticality"] = np.clip((-c["z"][:, 2] - cos_tilt) / max(1.0 - cos_tilt, 1e-9), 0.0, 1.0)
        score = (
            cfg.weight_antipodal * c["antipodal"]
            + cfg.weight_support * c["support"]
            + cfg.weight_approach * c["verticality"]
        )
        return {
            "position": c["position"],
            "approach": c["z"],
            "closing": c["y"],
            "width": c["width"],
            "clearance": c["clearance"],
            "score": score,
            "depth": hand.tip_z - c["material_front"],
            "antipodal": c["antipodal"],
            "support": c["support"],
            "verticality": c["verticality"],
        }

    def _silhouette_alignment(
        self, c: dict[str, np.ndarray], maps: _FrontDepthMaps, s: np.ndarray, xs: np.ndarray
    ) -> np.ndarray:
        """(N, 2) |cos| of the angle between the closing axis and the outline's normal where
        each pad meets the run's end, in the approach view.

        Per cell across the pad, how far the run's end recedes inwards (up to `edge_window`
        cells); the slope of a line fitted to that recession against the position across the
        pad is the outline's tilt. A face square to the closing axis gives 0, a corner +-1; a
        round object narrower than the pad recedes at both pad ends and still gives 0.
        """
        cfg = self.config
        pix = cfg.pixel_size
        window = np.arange(cfg.edge_window)
        center = (len(s) - 1) // 2
        result = np.empty((len(c["tcp"]), 2))
        for side, inward in enumerate((1, -1)):
            end = c["ends"][:, side]
            bins = end[:, None] + inward * window[None, :]  # (N, K), outermost first
            bins = np.where(inward * (center - bins) >= 0, bins, center)
            along = s[bins] / pix  # cells along the closing axis, from the unshifted TCP
            u = (
                c["cu"][:, None, None]
                + along[:, :, None] * c["yu"][:, None, None]
                + (xs / pix)[None, None, :] * c["xu"][:, None, None]
            )
            v = (
                c["cv"][:, None, None]
                + along[:, :, None] * c["yv"][:, None, None]
                + (xs / pix)[None, None, :] * c["xv"][:, None, None]
            )
            front = maps.lookup(c["di"][:, None, None], u, v) - c["c_depth"][:, None, None]
            touching = front < cfg.hand.tip_z  # (N, K, X)
            recede = np.where(touching.any(axis=1), np.argmax(touching, axis=1), len(window))
            recede = recede * pix  # (N, X), metres inwards from the run's end
            dx = xs - xs.mean()
            slope = (recede - recede.mean(axis=1, keepdims=True)) @ dx / (dx @ dx)
            result[:, side] = 1.0 / np.sqrt(1.0 + slope**2)
        return result

    def _corner_heights(self, c: dict[str, np.ndarray]) -> np.ndarray:
        """(N, 12) world z of the fingertips' and the casing's corners of candidates `c`."""
        hand = self.config.hand
        signs = np.array([(sx, sy) for sx in (-1.0, 1.0) for sy in (-1.0, 1.0)])
        # Fingertips (outer faces; their y depends on the width), then the casing's faces.
        tip_y = signs[None, :, 1] * (0.5 * c["width"] + hand.finger_thickness)[:, None]
        tips = (
            signs[None, :, 0] * 0.5 * hand.finger_width * c["x"][:, None, 2]
            + tip_y * c["y"][:, None, 2]
            + hand.tip_z * c["z"][:, None, 2]
        )
        faces = []
        for face in (hand.palm_z, hand.palm_z - hand.palm_length):
            faces.append(
                signs[None, :, 0] * 0.5 * hand.palm_thickness * c["x"][:, None, 2]
                + signs[None, :, 1] * 0.5 * hand.palm_width * c["y"][:, None, 2]
                + face * c["z"][:, None, 2]
            )
        return c["position"][:, None, 2] + np.concatenate([tips, *faces], axis=1)

    def _to_grasp(self, fields: dict[str, np.ndarray], i: int) -> Grasp:
        z = fields["approach"][i]
        y = fields["closing"][i]
        # Either finger order is the same grasp. Take the one whose x axis leans towards
        # `hand_x_hint`, the hand's rest orientation, so the wrist turns least (the Panda's last
        # joint cannot turn a full circle); ties fall to the world's +y for determinism.
        x = np.cross(y, z)
        lean = float(x @ np.asarray(self.config.hand_x_hint, dtype=float))
        if lean < -1e-9 or (abs(lean) <= 1e-9 and (y[1] < 0.0 or (y[1] == 0.0 and y[0] < 0.0))):
            y = -y
        pose = np.eye(4)
        pose[:3, :3] = np.column_stack([np.cross(y, z), y, z])
        pose[:3, 3] = fields["position"][i]
        info = {name: float(fields[name][i]) for name in ("antipodal", "support", "verticality")}
        return Grasp(
            pose,
            float(fields["width"][i]),
            float(fields["score"][i]),
            float(fields["depth"][i]),
            info,
        )


class _LazyNormals:
    """Normals of a cloud computed on first request, point by point, then cached.

    Only contacts and the neighbours of surviving finger contacts need normals, a fraction of
    a dense cloud.
    """

    def __init__(self, points: np.ndarray, tree: cKDTree, k: int, given: np.ndarray | None):
        self._points, self._tree, self._k = points, tree, k
        if given is not None:
            # Same orientation rule as the estimates: upper hemisphere (only the line matters).
            given = np.where(given[:, 2:3] < 0.0, -given, given)
        self._normals = given if given is not None else np.full(points.shape, np.nan)
        self._known = np.full(len(points), given is not None)

    def __call__(self, indices: np.ndarray) -> np.ndarray:
        """Normals (..., 3) of the points at `indices` (any shape)."""
        indices = np.asarray(indices)
        missing = np.unique(indices[~self._known[indices]])
        if len(missing):
            self._normals[missing], _ = estimate_normals(
                self._points, self._k, self._tree, indices=missing
            )
            self._known[missing] = True
        return self._normals[indices]


def _select(candidates: dict[str, np.ndarray], keep: np.ndarray) -> dict[str, np.ndarray]:
    return {name: value[keep] for name, value in candidates.items()}


def _batches(n: int, size: int) -> list[slice]:
    return [slice(i, min(i + size, n)) for i in range(0, max(n, 1), size)] if n else []


def _empty_fields() -> dict[str, np.ndarray]:
    vec = np.zeros((0, 3))
    scalar = np.zeros(0)
    return {
        "position": vec,
        "approach": vec,
        "closing": vec,
        "width": scalar,
        "clearance": scalar,
        "score": scalar,
        "depth": scalar,
        "antipodal": scalar,
        "support": scalar,
        "verticality": scalar,
    }
