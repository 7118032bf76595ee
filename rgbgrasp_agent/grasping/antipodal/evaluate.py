"""The checks of a batch of candidate rays, one function per stage, and the batch pipeline.

Each ray is read once on the front-depth maps along its closing axis, under the pads (every cell
across their breadth): the *profile*, the first material along the approach per cell. Then it is
tried at every TCP depth. Per candidate, the run of occupied cells through the contact is the object
between the fingers: it sets the opening width and re-centres the TCP. A candidate is dropped when
the run is wider than the hand, when the columns the fingers sweep through on the way in hold
material in front of the fingertips, when the fingertips reach less than `min_depth` past the run's
first material (`min_depth_at_floor` for a hand as low as the table allows), when a corner of the
hand goes below the table, when the casing's footprint holds material in front of its face, or when
the contacts fall outside the friction cone (`contacts.py`). Survivors are scored. Frames: world,
metres; map reads are in cells of the maps' planes.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from rgbgrasp_agent.grasping.antipodal.candidates import (
    Candidates,
    Rays,
    at_depths,
    candidate_depths,
)
from rgbgrasp_agent.grasping.antipodal.cloud import ObjectCloud
from rgbgrasp_agent.grasping.antipodal.config import AntipodalDetectorConfig
from rgbgrasp_agent.grasping.antipodal.contacts import antipodal_quality
from rgbgrasp_agent.grasping.antipodal.front_depth import FrontDepthMaps
from rgbgrasp_agent.grasping.antipodal.grasps import GraspFields
from rgbgrasp_agent.grasping.antipodal.profile import ProfileGrid, read_profiles
from rgbgrasp_task.hand import HandGeometry


@dataclass(frozen=True)
class DetectionContext:
    """What every batch of one detection call is checked against."""

    config: AntipodalDetectorConfig
    hand: HandGeometry
    """The hand of this call (the constructor's, the scene's or `PANDA_HAND`)."""
    cloud: ObjectCloud
    maps: FrontDepthMaps
    """The front-depth maps of the object points, which the fingers' sweep and the casing must
    clear."""
    grid: ProfileGrid
    depths: np.ndarray
    """(K,) fixed TCP offsets behind a contact, metres."""
    judge_unseen: bool
    """Whether finger columns where the cloud shows nothing count as blocked."""

    @classmethod
    def build(
        cls,
        cloud: ObjectCloud,
        directions: np.ndarray,
        lower: np.ndarray,
        upper: np.ndarray,
        hand: HandGeometry,
        config: AntipodalDetectorConfig,
    ) -> DetectionContext:
        """The context of the object `cloud` in the workspace box `lower`..`upper`, with the
        front-depth maps of the approach `directions` (D, 3)."""
        cfg = config
        maps = FrontDepthMaps.over_workspace(
            cloud.points, cloud.table_points, directions, lower, upper, hand, cfg
        )
        depths = candidate_depths(hand) if cfg.depths is None else np.asarray(cfg.depths, float)
        # The table's points say which columns the cameras saw; without enough of them (a
        # cloud cropped above the table) no column can be judged unseen.
        judge_unseen = cfg.unseen_blocks_fingers and len(cloud.table_points) >= cfg.min_table_points
        grid = ProfileGrid.for_hand(hand, cfg)
        return cls(cfg, hand, cloud, maps, grid, depths, judge_unseen)


@dataclass(frozen=True)
class Runs:
    """The run of occupied profile cells through the TCP of each candidate (N rows), short
    holes bridged."""

    left_end: np.ndarray  # (N,) first occupied bin
    right_end: np.ndarray  # (N,) last occupied bin
    a: np.ndarray  # (N,) outer edge of the first bin, metres along y from the TCP
    b: np.ndarray  # (N,) outer edge of the last bin
    chord: np.ndarray  # (N,) b - a
    fits: np.ndarray  # (N,) bool: bounded both sides, through the TCP, fits the hand


def tally(counts: dict[str, int], stage: str, survivors: np.ndarray | Candidates) -> None:
    """Add the candidates left after `stage` (a mask, or the rows kept) to `counts`."""
    if isinstance(survivors, np.ndarray) and survivors.dtype == bool:
        n = int(survivors.sum())
    else:
        n = len(survivors)
    counts[stage] = counts.get(stage, 0) + n


def evaluate_batch(
    contact: np.ndarray,
    di: np.ndarray,
    closing: np.ndarray,
    context: DetectionContext,
    counts: dict[str, int],
) -> GraspFields:
    """The candidates of a batch of rays (contact (R, 3), direction index (R,), closing axis
    (R, 3)) at every TCP depth that pass every check, scored; the survivors of each stage are
    added to `counts`."""
    cfg, hand, grid = context.config, context.hand, context.grid
    rays = Rays.on_maps(contact, di, closing, context.maps)
    ray_front, ray_unseen = read_profiles(rays, context.maps, grid, context.judge_unseen)
    c, ray, at_floor = at_depths(
        rays, context.depths, context.cloud.floor_z, hand, cfg.plan_on_pads
    )
    front = tcp_relative(ray_front, ray, c)
    occupied = front < hand.tip_z
    runs = find_runs(occupied, grid, hand, cfg)
    ok = runs.fits.copy()
    tally(counts, "width fits", ok)
    c = open_fingers(c, runs, hand, cfg)
    ok &= fingers_free(c, runs, occupied | ray_unseen[ray], grid, hand)
    tally(counts, "fingers free", ok)
    c = measure_run(c, runs, front, occupied, grid, hand)
    reach = hand.tip_z - c.material_front
    low = at_floor & tips_near_floor(c, context.cloud.floor_z, cfg.min_depth, hand)
    ok &= (reach >= cfg.min_depth) | (low & (reach >= cfg.min_depth_at_floor))
    tally(counts, "deep enough", ok)
    c = c.take(ok)
    if len(c) == 0:
        return GraspFields.empty()
    c = replace(c, position=c.tcp + c.shift[:, None] * c.y)
    c = c.take(corner_heights(c, hand).min(axis=1) >= context.cloud.floor_z)
    tally(counts, "above table", c)
    c = c.take(casing_free(c, context.maps, hand, cfg))
    tally(counts, "casing free", c)
    if len(c) == 0:
        return GraspFields.empty()
    antipodal, ok = antipodal_quality(c, context.maps, grid, context.cloud, hand, cfg)
    c, antipodal = c.take(ok), antipodal[ok]
    tally(counts, "antipodal", c)
    return score(c, antipodal, hand, cfg)


def tcp_relative(ray_front: np.ndarray, ray: np.ndarray, c: Candidates) -> np.ndarray:
    """(N, B) first material per profile cell of each candidate, metres along its approach
    from its TCP, from its ray's (R, B) absolute profile (`ray` (N,) indexes the rays)."""
    return ray_front[ray] - c.c_depth[:, None].astype(np.float32)


def find_runs(
    occupied: np.ndarray, grid: ProfileGrid, hand: HandGeometry, config: AntipodalDetectorConfig
) -> Runs:
    """The run of (N, B) `occupied` profile cells through the centre, bridging holes up to
    `gap_tolerance`; it fits when bounded on both sides and between `min_chord` and the
    widest opening that leaves the least clearance."""
    cfg, pix, s = config, grid.pixel, grid.along
    max_chord = hand.max_width - 2.0 * cfg.min_finger_clearance
    free = ~occupied
    g = max(int(round(cfg.gap_tolerance / pix)), 0) + 1  # a gap is g free cells
    center = grid.center
    nb = len(s)
    free_cs = np.concatenate([np.zeros((len(free), 1), int), np.cumsum(free, axis=1)], axis=1)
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
    fits = has_right & has_left & occupied[:, center] & (chord <= max_chord)
    fits &= chord >= cfg.min_chord
    return Runs(left_end, right_end, a, b, chord, fits)


def open_fingers(
    c: Candidates, runs: Runs, hand: HandGeometry, config: AntipodalDetectorConfig
) -> Candidates:
    """The opening around each run: the run plus the finger clearance on both sides, which
    gives way, down to its minimum, to objects nearly as wide as the hand; the TCP moves to
    the run's centre (`shift`)."""
    clearance = np.minimum(config.finger_clearance, 0.5 * (hand.max_width - runs.chord))
    width = runs.chord + 2.0 * clearance
    return replace(c, width=width, clearance=clearance, shift=0.5 * (runs.a + runs.b))


def fingers_free(
    c: Candidates, runs: Runs, blocked: np.ndarray, grid: ProfileGrid, hand: HandGeometry
) -> np.ndarray:
    """Mask: nothing `blocked` (N, B) in the profile cells each open finger sweeps through.

    `blocked` is material in front of the fingertips, or a column nobody saw (such as a cup's
    inside): unseen space is not known to be free.
    """
    pix, nb = grid.pixel, len(grid.along)
    occ_cs = np.concatenate([np.zeros((len(blocked), 1), int), np.cumsum(blocked, axis=1)], 1)
    rows = np.arange(len(blocked))

    def occupied_between(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        i0 = np.clip(np.floor(lo / pix + grid.center + 0.5).astype(int), 0, nb)
        i1 = np.clip(np.ceil(hi / pix + grid.center + 0.5).astype(int), 0, nb)
        return occ_cs[rows, np.maximum(i1, i0)] - occ_cs[rows, i0]

    t = hand.finger_thickness
    inner_r = runs.b + c.clearance
    inner_l = runs.a - c.clearance
    return (occupied_between(inner_r, inner_r + t) == 0) & (
        occupied_between(inner_l - t, inner_l) == 0
    )


def measure_run(
    c: Candidates,
    runs: Runs,
    front: np.ndarray,
    occupied: np.ndarray,
    grid: ProfileGrid,
    hand: HandGeometry,
) -> Candidates:
    """The run's first material (how deep the fingertips reach past it), the first material of
    its outermost columns (where each pad starts touching) and the support: how much of the
    pads' length the material between them fills, averaged over the run."""
    nb = len(grid.along)
    bins = np.arange(nb)[None, :]
    run_bins = (bins >= runs.left_end[:, None]) & (bins <= runs.right_end[:, None])
    material_front = np.where(run_bins & occupied, front, np.inf).min(axis=1)
    rows = np.arange(len(front))
    left, right = np.clip(runs.left_end, 0, nb - 1), np.clip(runs.right_end, 0, nb - 1)
    edge_front = np.stack([front[rows, left], front[rows, right]], axis=1)
    fill = np.clip((hand.tip_z - np.maximum(front, hand.palm_z)) / hand.finger_length, 0, 1)
    support = np.where(run_bins & occupied, fill, 0.0).sum(axis=1) / np.maximum(
        run_bins.sum(axis=1), 1
    )
    return replace(
        c,
        ends=np.stack([runs.left_end, runs.right_end], axis=1),
        material_front=material_front,
        edge_front=edge_front,
        support=support,
    )


def tips_near_floor(c: Candidates, floor_z: float, height: float, hand: HandGeometry) -> np.ndarray:
    """Mask: both fingertips' centres of candidates `c` (opened, `open_fingers`) lie at most
    `height` above `floor_z`. A hand at its floor is short of `min_depth` past the material
    because of the table only when its pads are down there (a low object), not when a corner
    of its casing is (a tilted pinch of a tall object's top edge)."""
    centre_z = c.tcp[:, 2] + c.shift * c.y[:, 2] + hand.tip_z * c.z[:, 2]
    highest = centre_z + 0.5 * c.width * np.abs(c.y[:, 2])
    return highest - floor_z <= height


def corner_heights(c: Candidates, hand: HandGeometry) -> np.ndarray:
    """(N, 12) world z of the fingertips' and the casing's corners of candidates `c`."""
    signs = np.array([(sx, sy) for sx in (-1.0, 1.0) for sy in (-1.0, 1.0)])
    # Fingertips (outer faces; their y depends on the width), then the casing's faces.
    tip_y = signs[None, :, 1] * (0.5 * c.width + hand.finger_thickness)[:, None]
    tips = (
        signs[None, :, 0] * 0.5 * hand.finger_width * c.x[:, None, 2]
        + tip_y * c.y[:, None, 2]
        + hand.tip_z * c.z[:, None, 2]
    )
    faces = []
    for face in (hand.palm_z, hand.palm_z - hand.palm_length):
        faces.append(
            signs[None, :, 0] * 0.5 * hand.palm_thickness * c.x[:, None, 2]
            + signs[None, :, 1] * 0.5 * hand.palm_width * c.y[:, None, 2]
            + face * c.z[:, None, 2]
        )
    return c.position[:, None, 2] + np.concatenate([tips, *faces], axis=1)


def casing_free(
    c: Candidates, maps: FrontDepthMaps, hand: HandGeometry, config: AntipodalDetectorConfig
) -> np.ndarray:
    """Mask: no material within `palm_margin` in front of the casing's face over its footprint,
    read on the pooled maps (samples one pooled cell apart, in fine cells like `cu`, `cv`)."""
    pix, pool = config.pixel_size, config.palm_pool
    cell = pix * pool
    px = np.arange(-0.5 * hand.palm_thickness, 0.5 * hand.palm_thickness + cell, cell)
    py = np.arange(-0.5 * hand.palm_width, 0.5 * hand.palm_width + cell, cell)
    px = np.minimum(px, 0.5 * hand.palm_thickness) / pix
    py = np.minimum(py, 0.5 * hand.palm_width) / pix
    gx, gy = np.meshgrid(px, py, indexing="ij")
    gx, gy = gx.reshape(-1).astype(np.float32), gy.reshape(-1).astype(np.float32)
    along_y = (c.shift / pix).astype(np.float32)[:, None] + gy[None, :]
    u = (c.cu[:, None] + along_y * c.yu[:, None] + gx * c.xu[:, None]) / pool
    v = (c.cv[:, None] + along_y * c.yv[:, None] + gx * c.xv[:, None]) / pool
    palm_front = maps.lookup(c.di[:, None], u, v, pooled=True).min(axis=1) - c.c_depth
    return palm_front >= hand.palm_z + config.palm_margin


def score(
    c: Candidates, antipodal: np.ndarray, hand: HandGeometry, config: AntipodalDetectorConfig
) -> GraspFields:
    """The scored fields of the survivors: antipodality, support and approach verticality
    (straight down 1, the cone's edge 0), weighted."""
    cfg = config
    cos_tilt = np.cos(np.deg2rad(max(cfg.cone_tilts)))
    verticality = np.clip((-c.z[:, 2] - cos_tilt) / max(1.0 - cos_tilt, 1e-9), 0.0, 1.0)
    total = (
        cfg.weight_antipodal * antipodal
        + cfg.weight_support * c.support
        + cfg.weight_approach * verticality
    )
    return GraspFields(
        position=c.position,
        approach=c.z,
        closing=c.y,
        width=c.width,
        clearance=c.clearance,
        score=total,
        depth=hand.tip_z - c.material_front,
        antipodal=antipodal,
        support=c.support,
        verticality=verticality,
    )
