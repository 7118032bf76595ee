"""Whether the pads' contacts hold: antipodality from the surface normals where each pad meets
the material, and from the outline of the material in the approach view (the silhouette).

The normals see a face's tilt; the silhouette sees a corner the normals may miss and is the only
evidence on a face the cameras missed. A contact counts when the closing axis lies within the
friction cone of its face. World frame, metres.
"""

from __future__ import annotations

import numpy as np

from rgbgrasp_agent.grasping.antipodal.candidates import Candidates
from rgbgrasp_agent.grasping.antipodal.cloud import ObjectCloud
from rgbgrasp_agent.grasping.antipodal.config import AntipodalDetectorConfig
from rgbgrasp_agent.grasping.antipodal.front_depth import FrontDepthMaps
from rgbgrasp_agent.grasping.antipodal.profile import ProfileGrid
from rgbgrasp_task.hand import HandGeometry


def antipodal_quality(
    c: Candidates,
    maps: FrontDepthMaps,
    grid: ProfileGrid,
    cloud: ObjectCloud,
    hand: HandGeometry,
    config: AntipodalDetectorConfig,
) -> tuple[np.ndarray, np.ndarray]:
    """(N,) antipodal quality in [0, 1] (mean over both contacts) and (N,) whether both
    contacts lie in the friction cone, one has evidence and the quality is at least
    `min_antipodal`.

    Normals are sampled over each pad: across its breadth, and along the approach between the first
    material of the run's outermost column (or the pad's back end, when that is nearer the tips and
    `plan_on_pads`) and the fingertips. The rim itself is left out: its normals blend the top and
    the side, and a side the cameras missed leaves only the rim, which then counts as no evidence
    (scored low) rather than as a bad contact. A corner shows both its faces.
    """
    cfg = config
    silhouette = silhouette_alignment(c, maps, grid, hand, cfg.edge_window)  # (N, 2)
    position, x, y, z = c.position, c.x, c.y, c.z
    cos_cone = np.cos(np.deg2rad(cfg.friction_cone))
    ok = np.ones(len(position), dtype=bool)
    quality, evidence = [], []
    back = hand.pad_z if cfg.plan_on_pads else hand.palm_z  # where contacts may lie
    # A pinch shallower than `min_depth` (a low object, the hand at its floor) touches a band
    # of side too thin for the normals' neighbourhoods, which blend in the top face: there the
    # normals are read across the approach only, their tilt along it left to the silhouette.
    shallow = hand.tip_z - c.material_front < cfg.min_depth
    flat = np.where((shallow & cfg.plan_on_pads)[:, None], z, 0.0)
    for side, sign in enumerate((-1.0, 1.0)):
        start = np.minimum(np.maximum(c.edge_front[:, side], back), hand.tip_z)
        base = position + (sign * (0.5 * c.width - c.clearance))[:, None] * y
        samples = []
        for across in (-0.4, 0.0, 0.4):
            for along in (0.4, 0.8):
                level = start + along * (hand.tip_z - start)
                contact = base + level[:, None] * z + across * hand.finger_width * x
                samples.append(_normal_alignment(contact, y, cloud, cfg.contact_radius, flat))
        samples = np.concatenate(samples, axis=1)  # (N, 24), NaN where no point
        count = np.isfinite(samples).sum(axis=1)
        # A high quantile, not the mean: near an edge PCA blends the two faces' normals, and
        # the points a little further from the edge tell the face's true direction.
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
    antipodal = 0.5 * (quality[0] + quality[1])
    ok &= antipodal >= cfg.min_antipodal
    return antipodal, ok


def _normal_alignment(
    contact: np.ndarray, y: np.ndarray, cloud: ObjectCloud, radius: float, flat: np.ndarray
) -> np.ndarray:
    """(N, 4) |cos| between the closing axes `y` (N, 3) and the normals of the 4 points
    nearest each of the (N, 3) `contact`s within `radius`; NaN where there is none. Where a
    row of `flat` (N, 3) is a unit vector (the approach), the normals' component along it is
    dropped first; zero rows leave the normals as they are."""
    dist, nbr = cloud.tree.query(contact, k=4, distance_upper_bound=radius)
    found = np.isfinite(dist)
    normals = cloud.normals(np.where(found, nbr, 0))  # (N, 4, 3)
    normals = normals - np.einsum("nkj,nj->nk", normals, flat)[:, :, None] * flat[:, None, :]
    length = np.linalg.norm(normals, axis=2)
    align = np.abs(np.einsum("nkj,nj->nk", normals, y)) / np.maximum(length, 1e-9)
    return np.where(found & (length > 1e-6), align, np.nan)


def silhouette_alignment(
    c: Candidates, maps: FrontDepthMaps, grid: ProfileGrid, hand: HandGeometry, window: int
) -> np.ndarray:
    """(N, 2) |cos| of the angle between the closing axis and the outline's normal where each
    pad meets the run's end, in the approach view.

    Per cell across the pad, how far the run's end recedes inwards (up to `window` cells); the
    slope of a line fitted to that recession against the position across the pad is the
    outline's tilt. A face square to the closing axis gives 0, a corner +-1; a round object
    narrower than the pad recedes at both pad ends and still gives 0.
    """
    pix, s, xs = grid.pixel, grid.along, grid.across
    steps = np.arange(window)
    center = (len(s) - 1) // 2
    result = np.empty((len(c), 2))
    for side, inward in enumerate((1, -1)):
        end = c.ends[:, side]
        bins = end[:, None] + inward * steps[None, :]  # (N, K), outermost first
        bins = np.where(inward * (center - bins) >= 0, bins, center)
        along = s[bins] / pix  # cells along the closing axis, from the unshifted TCP
        u = (
            c.cu[:, None, None]
            + along[:, :, None] * c.yu[:, None, None]
            + (xs / pix)[None, None, :] * c.xu[:, None, None]
        )
        v = (
            c.cv[:, None, None]
            + along[:, :, None] * c.yv[:, None, None]
            + (xs / pix)[None, None, :] * c.xv[:, None, None]
        )
        front = maps.lookup(c.di[:, None, None], u, v) - c.c_depth[:, None, None]
        touching = front < hand.tip_z  # (N, K, X)
        recede = np.where(touching.any(axis=1), np.argmax(touching, axis=1), len(steps))
        recede = recede * pix  # (N, X), metres inwards from the run's end
        dx = xs - xs.mean()
        slope = (recede - recede.mean(axis=1, keepdims=True)) @ dx / (dx @ dx)
        result[:, side] = 1.0 / np.sqrt(1.0 + slope**2)
    return result
