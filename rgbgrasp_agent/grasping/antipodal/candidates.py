"""Where the candidates come from: approach directions, contact points with their closing axes,
and the TCP depths behind each contact.

A *ray* is a contact point, an approach direction (an index into the fixed set) and a closing
axis; it becomes one candidate grasp per TCP depth. World frame, metres.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from rgbgrasp_agent.grasping.antipodal.cloud import LazyNormals
from rgbgrasp_agent.grasping.antipodal.config import AntipodalDetectorConfig
from rgbgrasp_agent.grasping.antipodal.front_depth import FrontDepthMaps, plane_bases
from rgbgrasp_task.hand import HandGeometry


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


def candidate_depths(hand: HandGeometry, count: int = 5, margin: float = 0.006) -> np.ndarray:
    """TCP offsets behind a contact that put it between `margin` beyond the fingertips' plane
    and `margin` short of the casing: every depth at which the pads can hold it."""
    return np.linspace(-(hand.tip_z - margin), -hand.palm_z - margin, count)


def sample_rays(
    normals_of: LazyNormals,
    contact_pool: np.ndarray,
    directions: np.ndarray,
    config: AntipodalDetectorConfig,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Candidate rays: (contact index, approach direction index, closing axis (3,)) arrays.

    `num_contacts` contacts are drawn from `contact_pool`; each gets three approaches and
    `closing_angles + 1` closing axes per approach. Each ray is later tried at every TCP depth
    (`tcp_offsets`).
    """
    count = config.num_contacts
    contacts = rng.choice(contact_pool, size=count, replace=len(contact_pool) < count)
    n = normals_of(contacts)
    approach_idx = _approaches(n, directions, config, rng)  # (M, A)
    m_idx = np.repeat(np.arange(count), approach_idx.shape[1])
    d_idx = approach_idx.reshape(-1)
    e1, e2 = plane_bases(directions)
    axes = _closing_axes(
        n[m_idx], directions[d_idx], e1[d_idx], e2[d_idx], config.closing_angles, rng
    )  # (M * A, C, 3)
    n_axes = axes.shape[1]
    ci = np.repeat(contacts[m_idx], n_axes)
    di = np.repeat(d_idx, n_axes)
    return ci, di, axes.reshape(-1, 3)


def _approaches(
    n: np.ndarray, directions: np.ndarray, config: AntipodalDetectorConfig, rng: np.random.Generator
) -> np.ndarray:
    """(M, 3) direction indices per contact of normals (M, 3): straight down; the direction
    nearest to the inward normal (upward normals only, so the hand never comes from below,
    else a random one); one random direction."""
    count = len(n)
    inward = directions @ (-n).T  # (D, M)
    nearest = np.argmax(inward, axis=0)
    max_tilt = np.deg2rad(max(config.cone_tilts))
    facing_up = n[:, 2] > np.cos(max_tilt + np.deg2rad(10.0))
    normal_dir = np.where(facing_up, nearest, rng.integers(0, len(directions), size=count))
    random_dir = rng.integers(0, len(directions), size=count)
    return np.stack([np.zeros(count, dtype=int), normal_dir, random_dir], axis=1)


def _closing_axes(
    nn: np.ndarray,
    z: np.ndarray,
    e1: np.ndarray,
    e2: np.ndarray,
    turns: int,
    rng: np.random.Generator,
) -> np.ndarray:
    """(K, turns + 1, 3) closing axes per contact normal `nn` (K, 3) and approach `z` (K, 3),
    in the plane `e1`, `e2` across the approach: the normal across the approach (the antipodal
    choice) when it is mostly across it, else a random axis; then `turns` evenly turned ones."""
    across = nn - np.einsum("ij,ij->i", nn, z)[:, None] * z
    across_len = np.linalg.norm(across, axis=1)
    theta0 = rng.uniform(0.0, np.pi, size=len(nn))
    random_axis = np.cos(theta0)[:, None] * e1 + np.sin(theta0)[:, None] * e2
    antipodal = np.where(
        (across_len > 0.5)[:, None], across / np.maximum(across_len, 1e-9)[:, None], random_axis
    )
    axes = [antipodal]
    base = np.arctan2(np.einsum("ij,ij->i", antipodal, e2), np.einsum("ij,ij->i", antipodal, e1))
    for j in range(1, turns + 1):
        t = base + j * np.pi / (turns + 1)
        axes.append(np.cos(t)[:, None] * e1 + np.sin(t)[:, None] * e2)
    return np.stack(axes, axis=1)


def tcp_offsets(
    contact: np.ndarray,
    approach: np.ndarray,
    depths: np.ndarray,
    floor_z: float,
    hand: HandGeometry,
    lowest_z: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """(R, len(depths) + 1) TCP offsets (m) behind each of the (R, 3) contacts along its (R, 3)
    approach, and (R,) whether the last one holds the hand at its floor.

    The fixed `depths` come first, then the deepest the table allows (low objects fit in the
    pads only there, between two fixed depths): with `lowest_z` (R,), the world z of the
    hand's lowest point relative to its TCP (`lowest_point_offsets`), that point goes on
    `floor_z`, the contact between the fingertips and the casing; without it (the former
    rule), the fingertips' centre goes 2 mm above it, within the fixed depths' range."""
    down = np.minimum(approach[:, 2], -1e-6)
    if lowest_z is None:
        deepest = (floor_z + 0.002 - contact[:, 2]) / down - hand.tip_z
        clipped = np.clip(deepest, depths.min(), depths.max())
    else:
        # The TCP's height that puts the lowest point on the floor, a hair above for rounding;
        # the contact anywhere between the fingertips and the casing (the top of a low object
        # lies between the tips and the fixed depths' first contact).
        deepest = (floor_z + 1e-5 - lowest_z - contact[:, 2]) / down
        clipped = np.clip(deepest, -hand.tip_z, -hand.palm_z)
    at_floor = (lowest_z is not None) & (clipped == deepest)
    offsets = np.concatenate([np.tile(depths, (len(contact), 1)), clipped[:, None]], axis=1)
    return offsets, at_floor


def lowest_point_offsets(
    x: np.ndarray, y: np.ndarray, z: np.ndarray, hand: HandGeometry
) -> np.ndarray:
    """(R,) world z, relative to the TCP, of the lowest point of the hand with TCP axes `x`,
    `y`, `z` (R, 3) and its fingers at their widest: the lowest corner of the fingertips' and
    the casing's boxes (the same corners `corner_heights` checks, at any opening no lower)."""
    tip_y = 0.5 * hand.max_width + hand.finger_thickness
    tips = hand.tip_z * z[:, 2] - 0.5 * hand.finger_width * np.abs(x[:, 2])
    tips = tips - tip_y * np.abs(y[:, 2])
    casing = np.minimum(hand.palm_z * z[:, 2], (hand.palm_z - hand.palm_length) * z[:, 2])
    casing = casing - 0.5 * hand.palm_thickness * np.abs(x[:, 2])
    casing = casing - 0.5 * hand.palm_width * np.abs(y[:, 2])
    return np.minimum(tips, casing)


@dataclass(frozen=True)
class Rays:
    """A batch of candidate rays (R rows): a contact, an approach and a closing axis each.

    Plane coordinates are on the plane of the ray's map, float32 like the maps: `cu`, `cv` the
    contact's, in cells from the maps' centre; `yu` ... `xv` the components there of the
    closing axis and of the TCP x axis (unit vectors, so cells per cell).
    """

    contact: np.ndarray  # (R, 3)
    z: np.ndarray  # (R, 3) approach
    y: np.ndarray  # (R, 3) closing axis
    x: np.ndarray  # (R, 3) y x z
    di: np.ndarray  # (R,) approach direction index (the map)
    cu: np.ndarray  # (R,)
    cv: np.ndarray
    yu: np.ndarray
    yv: np.ndarray
    xu: np.ndarray
    xv: np.ndarray

    @classmethod
    def on_maps(
        cls, contact: np.ndarray, di: np.ndarray, closing: np.ndarray, maps: FrontDepthMaps
    ) -> Rays:
        z = maps.directions[di]
        x = np.cross(closing, z)
        e1, e2 = maps.e1[di], maps.e2[di]

        def plane(vectors: np.ndarray, cell: float) -> tuple[np.ndarray, np.ndarray]:
            u = np.einsum("ij,ij->i", vectors, e1) / cell
            v = np.einsum("ij,ij->i", vectors, e2) / cell
            return u.astype(np.float32), v.astype(np.float32)

        cu, cv = plane(contact - maps.center, maps.pixel)
        return cls(contact, z, closing, x, di, cu, cv, *plane(closing, 1.0), *plane(x, 1.0))


@dataclass(frozen=True)
class Candidates:
    """Candidate grasps of a batch (N rows): rays at a TCP depth; each check keeps the rows
    that pass it, and the later fields are filled in as the checks measure them."""

    tcp: np.ndarray  # (N, 3) TCP before re-centring on the run
    z: np.ndarray  # (N, 3)
    y: np.ndarray  # (N, 3)
    x: np.ndarray  # (N, 3)
    di: np.ndarray  # (N,)
    c_depth: np.ndarray  # (N,) TCP coordinate along the approach
    cu: np.ndarray  # (N,) plane coordinates of the ray (`Rays`)
    cv: np.ndarray
    yu: np.ndarray
    yv: np.ndarray
    xu: np.ndarray
    xv: np.ndarray
    width: np.ndarray | None = None  # (N,) opening
    clearance: np.ndarray | None = None  # (N,) free gap on each side
    shift: np.ndarray | None = None  # (N,) run centre along y from `tcp`
    ends: np.ndarray | None = None  # (N, 2) first and last occupied bin of the run
    material_front: np.ndarray | None = None  # (N,) the run's first material, TCP z
    edge_front: np.ndarray | None = None  # (N, 2) first material of the run's end columns
    support: np.ndarray | None = None  # (N,) in [0, 1]
    position: np.ndarray | None = None  # (N, 3) TCP re-centred on the run

    def __len__(self) -> int:
        return len(self.tcp)

    def take(self, keep: np.ndarray) -> Candidates:
        """The rows `keep` (a mask or indices)."""
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        return Candidates(**{k: None if v is None else v[keep] for k, v in values.items()})


def at_depths(
    rays: Rays, depths: np.ndarray, floor_z: float, hand: HandGeometry, on_pads: bool
) -> tuple[Candidates, np.ndarray, np.ndarray]:
    """The rays at every TCP depth (`tcp_offsets`; `on_pads`: the deepest by the hand's lowest
    point), the ray of each candidate, and whether each holds the hand at its floor."""
    r = rays
    lowest = lowest_point_offsets(r.x, r.y, r.z, hand) if on_pads else None
    offsets, ray_at_floor = tcp_offsets(r.contact, r.z, depths, floor_z, hand, lowest)
    n_rays, n_depths = offsets.shape
    at_floor = np.zeros((n_rays, n_depths), dtype=bool)
    at_floor[:, -1] = ray_at_floor
    ray = np.repeat(np.arange(n_rays), n_depths)
    z = r.z[ray]
    tcp = r.contact[ray] + offsets.reshape(-1)[:, None] * z
    c_depth = np.einsum("ij,ij->i", tcp, z)
    plane = (w[ray] for w in (r.cu, r.cv, r.yu, r.yv, r.xu, r.xv))
    candidates = Candidates(tcp, z, r.y[ray], r.x[ray], r.di[ray], c_depth, *plane)
    return candidates, ray, at_floor.reshape(-1)
