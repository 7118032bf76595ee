"""Non-maximum suppression of 6-DoF grasps: keep the best of each group of near-duplicates.

Two grasps are near-duplicates when their TCPs are closer than a distance, their approach axes
within an angle, and their closing axes within that angle up to sign: a parallel-jaw grasp is the
same grasp after a half turn about its approach axis.
"""

from __future__ import annotations

import numpy as np


def grasp_nms(
    positions: np.ndarray,
    approaches: np.ndarray,
    closings: np.ndarray,
    scores: np.ndarray,
    distance: float,
    angle_rad: float,
    max_keep: int | None = None,
) -> np.ndarray:
    """Indices of the kept grasps, best score first.

    Args:
        positions: (N, 3) TCP positions, metres.
        approaches: (N, 3) unit approach axes (TCP z).
        closings: (N, 3) unit closing axes (TCP y).
        scores: (N,) higher is better; ties keep the lower index first.
        distance: TCPs closer than this (metres) may be duplicates.
        angle_rad: axes closer than this angle may be duplicates.
        max_keep: stop after this many.
    """
    scores = np.asarray(scores)
    order = np.argsort(-scores, kind="stable")
    cos_limit = np.cos(angle_rad)
    limit = len(order) if max_keep is None else int(max_keep)
    alive = np.ones(len(order), dtype=bool)
    pos, app, clo = positions[order], approaches[order], closings[order]
    kept: list[int] = []
    # Take the best survivor, then strike out its duplicates in one vectorised pass: as many
    # passes as grasps kept, not as candidates.
    while len(kept) < limit:
        remaining = np.flatnonzero(alive)
        if len(remaining) == 0:
            break
        best = remaining[0]
        kept.append(int(order[best]))
        rest = remaining[1:]
        duplicate = same_grasp(
            pos[rest], app[rest], clo[rest], pos[best], app[best], clo[best], distance, cos_limit
        )
        alive[best] = False
        alive[rest[duplicate]] = False
    return np.asarray(kept, dtype=int)


def same_grasp(
    positions: np.ndarray,
    approaches: np.ndarray,
    closings: np.ndarray,
    position: np.ndarray,
    approach: np.ndarray,
    closing: np.ndarray,
    distance: float,
    cos_limit: float,
) -> np.ndarray:
    """(N,) bool: which of the grasps (positions, approaches, closings: (N, 3)) are
    near-duplicates of the one grasp (position, approach, closing: (3,)): TCPs closer than
    `distance` (metres), approach axes and closing axes (up to sign) closer than the angle
    whose cosine is `cos_limit`."""
    return (
        (np.linalg.norm(positions - position, axis=1) < distance)
        & (approaches @ approach > cos_limit)
        & (np.abs(closings @ closing) > cos_limit)
    )
