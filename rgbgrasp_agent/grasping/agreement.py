"""`AgreeingDetector`: grasps that every reading of the reconstruction agrees on.

A NeRF gives more than one depth per ray (the median of its weights, the first place it turns
opaque, ...), and on glass, thin walls and edges they differ by millimetres to centimetres. A
grasp that the detector finds on one reading and not on another rests on exactly that
uncertainty: it passes on the cloud and fails on the truth. This detector runs a base detector
on the scene's own cloud and keeps the grasps that each of its other readings
(`SceneEstimate.alternative`) agrees on, judged one of two ways:

- `judge="detections"`: the base detector, run on the other reading, gives the same grasp, up
  to the near-duplicate tolerance of non-maximum suppression (`grasping.nms.same_grasp`). The
  other reading replaces the cloud only, so the base must read `scene.cloud` (a detector on
  the depth maps, as VGN, would agree with itself).
- `judge="hand"`: the grasp itself holds on the other reading's cloud, by the exact hand model
  (`rgbgrasp_task.hand_collision`): no point in the fingers or the casing on the straight way
  in from the pre-grasp pose, and material between the pads. Any detector's grasps can be
  judged so, one that reads depth maps (VGN) included.

Where no grasp is agreed on, it returns the base detector's grasps unchanged: a marginal grasp
is still worth trying when there is nothing else.
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np

from rgbgrasp_agent.grasping.detector import GraspDetector
from rgbgrasp_agent.grasping.nms import same_grasp
from rgbgrasp_agent.grasping.registry import base_detector
from rgbgrasp_agent.grasping.scene import SceneEstimate
from rgbgrasp_task.grasp import Grasp
from rgbgrasp_task.hand import HandGeometry
from rgbgrasp_task.hand_collision import closing_region_mask, points_in_hand


class AgreeingDetector:
    """A base detector's grasps that the scene's other readings agree on.

    Args:
        base: the detector (a `GraspDetector`, or a registered name or entry point built with
            `base_options`): run on the scene, and with `judge="detections"` on each reading.
        judge: how a reading agrees on a grasp (see the module docstring).
        distance_m: `judge="detections"`: a reading agrees on a grasp when the base gives one
            on it whose TCP lies closer than this, metres...
        angle_deg: ...with approach and closing axes (up to sign) within this angle, degrees.
        sweep_m: `judge="hand"`: how far back along the approach the hand's way in is checked,
            metres (the environment's pre-grasp distance, 5 cm, by default).
        table_layer_m: `judge="hand"`: points less than this above the table top are the
            table's, never in the hand's way (the base already keeps the hand above it), metres.
        min_points_between: `judge="hand"`: how many of the reading's points must lie between
            the pads for the grasp to hold something.
        **base_options: keyword arguments of the base detector, when `base` is a name.

    The scene must carry other readings (`SceneEstimate.alternative_names`, e.g. from
    `NerfReconstructor(agreement_readouts=("first-opaque",))`); a ValueError says so where it
    has none. `last_counts` says what the last call found: grasps of the own cloud, of each
    reading, and how many were agreed on.
    """

    record_excludes = ("last_counts",)
    """What the last detection counted, not what the detector is (`rgbgrasp_task.config_record`)."""

    def __init__(
        self,
        base: str | GraspDetector = "antipodal",
        *,
        judge: Literal["detections", "hand"] = "detections",
        distance_m: float = 0.02,
        angle_deg: float = 30.0,
        sweep_m: float = 0.05,
        table_layer_m: float = 0.005,
        min_points_between: int = 3,
        **base_options: Any,
    ) -> None:
        base = base_detector(base, base_options, "AgreeingDetector")
        if not distance_m > 0.0:
            raise ValueError(f"distance_m must be > 0 metres, got {distance_m}")
        if not 0.0 < angle_deg <= 180.0:
            raise ValueError(f"angle_deg must lie in (0, 180] degrees, got {angle_deg}")
        if judge not in ("detections", "hand"):
            raise ValueError(f"judge must be 'detections' or 'hand', got {judge!r}")
        if not (sweep_m >= 0.0 and table_layer_m >= 0.0):
            raise ValueError(
                f"sweep_m and table_layer_m must be >= 0 metres, got {sweep_m}, {table_layer_m}"
            )
        if not (isinstance(min_points_between, int) and min_points_between >= 0):
            raise ValueError(f"min_points_between must be an int >= 0, got {min_points_between}")
        self.base = base
        self.judge = judge
        self.distance_m = float(distance_m)
        self.angle_deg = float(angle_deg)
        self.sweep_m = float(sweep_m)
        self.table_layer_m = float(table_layer_m)
        self.min_points_between = min_points_between
        self.last_counts: dict[str, int] = {}

    def detect(self, scene: SceneEstimate, *, seed: int | None = None) -> list[Grasp]:
        """The base detector's grasps on `scene.cloud` that every reading agrees on, in the
        base's order; all of them where none is agreed on (`GraspDetector.detect`)."""
        names = scene.alternative_names
        if not names:
            raise ValueError(
                "AgreeingDetector needs a scene with other readings of its reconstruction "
                "(SceneEstimate.alternative_names is empty): build the NeRF reconstructor with "
                "agreement_readouts=('first-opaque',), or use the base detector alone"
            )
        grasps = self.base.detect(scene, seed=seed)
        counts = {"grasps": len(grasps)}
        agreed = np.ones(len(grasps), dtype=bool)
        for name in names:
            if not agreed.any():
                break  # nothing left to agree on: the other readings are not built
            reading = scene.alternative(name)
            if self.judge == "hand":
                table_z = float(scene.workspace.lower[2])
                held = self.held_on(grasps, reading.cloud.points, table_z, scene.hand)
                counts[f"held {name}"] = int(held.sum())
                agreed &= held
                continue
            others = self.base.detect(reading, seed=seed)
            counts[f"grasps {name}"] = len(others)
            agreed &= self.agreed_on(grasps, others)
        counts["agreed"] = int(agreed.sum())
        self.last_counts = counts
        if not agreed.any():
            return grasps
        return [g for g, keep in zip(grasps, agreed, strict=True) if keep]

    def agreed_on(self, grasps: list[Grasp], others: list[Grasp]) -> np.ndarray:
        """(len(grasps),) bool: which of `grasps` has a near-duplicate among `others`."""
        if not grasps or not others:
            return np.zeros(len(grasps), dtype=bool)
        positions = np.array([g.position for g in others])
        approaches = np.array([g.approach for g in others])
        closings = np.array([g.closing for g in others])
        cos_limit = np.cos(np.deg2rad(self.angle_deg))
        return np.array(
            [
                same_grasp(
                    positions,
                    approaches,
                    closings,
                    g.position,
                    g.approach,
                    g.closing,
                    self.distance_m,
                    cos_limit,
                ).any()
                for g in grasps
            ],
            dtype=bool,
        )

    def held_on(
        self, grasps: list[Grasp], points: np.ndarray, table_z: float, hand: HandGeometry
    ) -> np.ndarray:
        """(len(grasps),) bool: which of `grasps` holds on the (N, 3) world cloud `points`
        (metres): no point above the table layer in the fingers or the casing, swept
        `sweep_m` back along the approach, and at least `min_points_between` between the pads."""
        above = np.asarray(points, dtype=float)
        above = above[above[:, 2] > table_z + self.table_layer_m]
        held = np.zeros(len(grasps), dtype=bool)
        for i, grasp in enumerate(grasps):
            if points_in_hand(above, grasp, hand, self.sweep_m).any():
                continue
            between = closing_region_mask(above, grasp, hand)
            held[i] = int(between.sum()) >= self.min_points_between
        return held
