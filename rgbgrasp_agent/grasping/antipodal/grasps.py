"""From the candidates that passed every check to `Grasp` records: the scored fields, their
suppression and width refinement, and the choice of finger order. World frame, metres."""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np
from scipy.spatial import cKDTree

from rgbgrasp_agent.grasping.nms import grasp_nms
from rgbgrasp_task.grasp import Grasp
from rgbgrasp_task.hand import HandGeometry


@dataclass(frozen=True)
class GraspFields:
    """Scored candidates, one row each (N rows)."""

    position: np.ndarray
    """(N, 3) TCP positions."""
    approach: np.ndarray
    """(N, 3) unit approach axes (TCP z)."""
    closing: np.ndarray
    """(N, 3) unit closing axes (TCP y), either sign."""
    width: np.ndarray
    """(N,) opening: the material between the pads plus the clearance on both sides."""
    clearance: np.ndarray
    """(N,) free gap left on each side of the material."""
    score: np.ndarray
    """(N,) weighted sum of antipodality, support and verticality, in [0, 1]."""
    depth: np.ndarray
    """(N,) reach of the fingertips past the first material between them."""
    antipodal: np.ndarray
    """(N,) antipodal quality in [0, 1]."""
    support: np.ndarray
    """(N,) fraction of the pads' length the material between them fills."""
    verticality: np.ndarray
    """(N,) 1 straight down, 0 at the cone's edge."""

    def __len__(self) -> int:
        return len(self.score)

    def take(self, rows: np.ndarray) -> GraspFields:
        """The fields of `rows` (indices or a mask), copied."""
        return GraspFields(**{f.name: getattr(self, f.name)[rows] for f in fields(self)})

    @classmethod
    def concatenate(cls, parts: list[GraspFields]) -> GraspFields:
        """The rows of all `parts`, in order."""
        return cls(
            **{f.name: np.concatenate([getattr(p, f.name) for p in parts]) for f in fields(cls)}
        )

    @classmethod
    def empty(cls) -> GraspFields:
        vec, scalar = np.zeros((0, 3)), np.zeros(0)
        return cls(vec, vec, vec, scalar, scalar, scalar, scalar, scalar, scalar, scalar)


def suppress(found: GraspFields, distance: float, angle_deg: float, top_k: int) -> GraspFields:
    """The best of each group of near-duplicates, best first, at most `top_k`."""
    kept = grasp_nms(
        found.position,
        found.approach,
        found.closing,
        found.score,
        distance,
        np.deg2rad(angle_deg),
        top_k,
    )
    return found.take(kept)


def refine_widths(
    found: GraspFields, points: np.ndarray, tree: cKDTree, hand: HandGeometry, clearance: float
) -> np.ndarray:
    """Tighten the opening of the grasps to the object `points` between the pads, in place,
    and return the (N,) chords (m) the grasps close on: the points' extent along the closing
    axis, or the maps' run where fewer than two points lie between the pads.

    The maps' cells put each run's ends up to a cell's diagonal too far out; the points
    themselves say where the material ends. Only shrinking is allowed, and the fingers then
    lie inside the space the map checks cleared, so no check is invalidated. `clearance` is
    the free gap left on each side of the points.
    """
    chords = found.width - 2.0 * found.clearance
    for i in range(len(found)):
        p, y, z = found.position[i], found.closing[i], found.approach[i]
        x = np.cross(y, z)
        half_chord = 0.5 * found.width[i] - found.clearance[i]
        near = tree.query_ball_point(p, r=half_chord + hand.finger_width + hand.finger_length)
        local = (points[near] - p) @ np.column_stack([x, y, z])
        between = (
            (np.abs(local[:, 0]) <= 0.5 * hand.finger_width)
            & (local[:, 2] <= hand.tip_z)
            & (np.abs(local[:, 1]) <= half_chord)
        )
        if between.sum() < 2:
            continue
        lo, hi = local[between, 1].min(), local[between, 1].max()
        found.position[i] = p + 0.5 * (lo + hi) * y
        found.width[i] = min(hi - lo + 2.0 * clearance, found.width[i])
        chords[i] = min(hi - lo, chords[i])
    return chords


def to_grasp(found: GraspFields, i: int, hand_x_hint: tuple[float, float, float]) -> Grasp:
    """Row `i` as a `Grasp`, in the finger order whose TCP x leans towards `hand_x_hint`.

    Either finger order is the same grasp; the one closer to the hand's rest orientation turns
    the wrist least (the Panda's last joint cannot turn a full circle); ties fall to the world's
    +y for determinism.
    """
    z = found.approach[i]
    y = found.closing[i]
    x = np.cross(y, z)
    lean = float(x @ np.asarray(hand_x_hint, dtype=float))
    if lean < -1e-9 or (abs(lean) <= 1e-9 and (y[1] < 0.0 or (y[1] == 0.0 and y[0] < 0.0))):
        y = -y
    pose = np.eye(4)
    pose[:3, :3] = np.column_stack([np.cross(y, z), y, z])
    pose[:3, 3] = found.position[i]
    info = {
        name: float(getattr(found, name)[i]) for name in ("antipodal", "support", "verticality")
    }
    return Grasp(pose, float(found.width[i]), float(found.score[i]), float(found.depth[i]), info)
