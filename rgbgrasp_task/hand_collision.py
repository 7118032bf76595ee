"""Exact point-versus-hand collision test of one grasp, and the region its fingers close on:
the reference for any detector, and the hand model the failure diagnosis sets grasps against
true surfaces with.

Slow next to the built-in detector's depth maps (it transforms the whole cloud per grasp) but
exact, so it serves to verify a detector's grasps (tests use it on the built-in one), to filter
those of an external detector, or to judge a grasp against ground truth. The hand is the boxes
of `HandGeometry` in the TCP frame, the fingers open to the grasp's width; `sweep` extends every
box backwards along the approach, covering the straight path in from a pre-grasp pose that far
behind.
"""

from __future__ import annotations

import numpy as np

from rgbgrasp_task.grasp import Grasp
from rgbgrasp_task.hand import PANDA_HAND, HandGeometry


def hand_boxes(width: float, hand: HandGeometry = PANDA_HAND, sweep: float = 0.0) -> np.ndarray:
    """(3, 2, 3) boxes in the TCP frame: [left finger, right finger, casing] x [min, max] corner."""
    half = 0.5 * width
    t = hand.finger_thickness
    fx = 0.5 * hand.finger_width
    px, py = 0.5 * hand.palm_thickness, 0.5 * hand.palm_width
    back = hand.palm_z - hand.palm_length - sweep
    return np.array(
        [
            [[-fx, -half - t, hand.palm_z - sweep], [fx, -half, hand.tip_z]],
            [[-fx, half, hand.palm_z - sweep], [fx, half + t, hand.tip_z]],
            [[-px, -py, back], [px, py, hand.palm_z]],
        ]
    )


def points_in_hand(
    points: np.ndarray,
    grasp: Grasp,
    hand: HandGeometry = PANDA_HAND,
    sweep: float = 0.0,
    margin: float = 0.0,
) -> np.ndarray:
    """Mask of the (N, 3) world points inside the hand at `grasp` (boxes grown by `margin`)."""
    local = (np.asarray(points, dtype=float) - grasp.position) @ grasp.rotation
    boxes = hand_boxes(grasp.width, hand, sweep)
    lo, hi = boxes[:, 0] - margin, boxes[:, 1] + margin
    inside = np.all((local[:, None, :] >= lo) & (local[:, None, :] <= hi), axis=2)
    return inside.any(axis=1)


def hand_below_table(
    grasp: Grasp, table_z: float, hand: HandGeometry = PANDA_HAND, clearance: float = 0.0
) -> bool:
    """Whether any corner of the hand at `grasp` lies lower than `clearance` above `table_z`."""
    boxes = hand_boxes(grasp.width, hand)
    corners = np.array(
        [[b[i, 0], b[j, 1], b[k, 2]] for b in boxes for i in (0, 1) for j in (0, 1) for k in (0, 1)]
    )
    world_z = grasp.position[2] + corners @ grasp.rotation[2]
    return bool(world_z.min() < table_z + clearance)


def in_collision(
    points: np.ndarray,
    grasp: Grasp,
    table_z: float | None = None,
    hand: HandGeometry = PANDA_HAND,
    sweep: float = 0.0,
    margin: float = 0.0,
) -> bool:
    """Whether the hand at `grasp` (or on its way in over `sweep`) hits a point or the table."""
    if table_z is not None and hand_below_table(grasp, table_z, hand):
        return True
    return bool(points_in_hand(points, grasp, hand, sweep, margin).any())


def closing_region_mask(points: np.ndarray, grasp: Grasp, hand: HandGeometry) -> np.ndarray:
    """Mask of the (N, 3) world points in the box the fingers sweep as they close: across
    +-finger_width / 2 (TCP x), +-width / 2 (TCP y, the closing axis), from the casing's front
    face to the fingertips (TCP z)."""
    local = (np.asarray(points, dtype=float) - grasp.position) @ grasp.rotation
    half = 0.5 * grasp.width
    return (
        (np.abs(local[:, 0]) <= 0.5 * hand.finger_width)
        & (np.abs(local[:, 1]) <= half)
        & (local[:, 2] >= hand.palm_z)
        & (local[:, 2] <= hand.tip_z)
    )
