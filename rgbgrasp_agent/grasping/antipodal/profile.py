"""The profile of a ray: the front-depth maps read along its closing axis, under the pads.

Per profile cell (along the closing axis, metres from the TCP) the first material the pads
meet on the way in, over every cell across the pads' breadth, and whether some column there is
unseen (the cameras never saw it, so it is not known to be free).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rgbgrasp_agent.grasping.antipodal.candidates import Rays
from rgbgrasp_agent.grasping.antipodal.config import AntipodalDetectorConfig
from rgbgrasp_agent.grasping.antipodal.front_depth import FrontDepthMaps
from rgbgrasp_task.hand import HandGeometry


@dataclass(frozen=True)
class ProfileGrid:
    """Where a profile is read, relative to the TCP: cells along the closing axis, samples
    across the pads."""

    pixel: float
    """Cell of the profile (the maps' pixel), metres."""
    along: np.ndarray
    """(B,) offsets along the closing axis, metres; far enough out for the widest opening."""
    across: np.ndarray
    """(X,) offsets across the pads (TCP x), metres: every cell of the pads' breadth."""
    center: int
    """Index in `along` of the TCP itself (offset 0)."""

    @classmethod
    def for_hand(cls, hand: HandGeometry, config: AntipodalDetectorConfig) -> ProfileGrid:
        pix = config.pixel_size
        max_chord = hand.max_width - 2.0 * config.min_finger_clearance
        reach = max_chord + config.finger_clearance + hand.finger_thickness + 2.0 * pix
        half_bins = int(np.ceil(reach / pix))
        along = np.arange(-half_bins, half_bins + 1) * pix
        # Across the pads every cell, so no thin feature slips between two samples.
        n_across = max(int(np.ceil((hand.finger_width - pix) / pix)) + 1, 2)
        across = np.linspace(-0.5, 0.5, n_across) * (hand.finger_width - pix)
        return cls(pix, along, across, half_bins)


def read_profiles(
    rays: Rays, maps: FrontDepthMaps, grid: ProfileGrid, judge_unseen: bool
) -> tuple[np.ndarray, np.ndarray]:
    """(R, B) first material under the pads per profile cell (m along the approach, absolute;
    +inf where empty), and (R, B) whether some column under the pads is unseen there.

    The TCP depths of a ray share its plane coordinates, so the maps are read once per ray.
    """
    s32 = grid.along.astype(np.float32) / grid.pixel
    xs32 = grid.across.astype(np.float32) / grid.pixel
    r = rays
    u = r.cu[:, None, None] + s32[None, :, None] * r.yu[:, None, None] + xs32 * r.xu[:, None, None]
    v = r.cv[:, None, None] + s32[None, :, None] * r.yv[:, None, None] + xs32 * r.xv[:, None, None]
    k = r.di[:, None, None]
    front = maps.lookup(k, u, v).min(axis=2)
    if judge_unseen:
        unseen = ~maps.lookup(k, u, v, seen=True).all(axis=2)
    else:
        unseen = np.zeros(front.shape, dtype=bool)
    return front, unseen
