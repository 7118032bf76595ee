"""`AgreeingDetector`: grasps that every reading of the reconstruction agrees on.

A NeRF gives more than one depth per ray (the median of its weights, the first place it turns
opaque, ...), and on glass, thin walls and edges they differ by millimetres to centimetres. A
grasp that the detector finds on one reading and not on another rests on exactly that
uncertainty: it passes on the cloud and fails on the truth. This detector runs a base detector
on the scene's own cloud and on each of its other readings (`SceneEstimate.alternative`), and
keeps the grasps of the own cloud that every other reading also gives, up to the
near-duplicate tolerance of non-maximum suppression (`grasping.nms.same_grasp`). Where no grasp
is agreed on, it returns the base detector's grasps unchanged: a marginal grasp is still worth
trying when there is nothing else. Any detector that reads `scene.cloud` can be the base.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from rgbgrasp_agent.grasping.detector import GraspDetector
from rgbgrasp_agent.grasping.nms import same_grasp
from rgbgrasp_agent.grasping.scene import SceneEstimate
from rgbgrasp_task.grasp import Grasp


class AgreeingDetector:
    """A base detector's grasps that the scene's other readings agree on.

    Args:
        base: the detector (a `GraspDetector`, or a registered name or entry point built with
            `base_options`) run on each reading.
        distance_m: a reading agrees on a grasp when it gives one whose TCP lies closer than
            this, metres...
        angle_deg: ...with approach and closing axes (up to sign) within this angle, degrees.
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
        distance_m: float = 0.02,
        angle_deg: float = 30.0,
        **base_options: Any,
    ) -> None:
        if isinstance(base, str):
            from rgbgrasp_agent.grasping.registry import make_detector

            base = make_detector(base, **base_options)
        elif base_options:
            raise ValueError(
                f"base_options {sorted(base_options)} are for a base given by name; "
                f"{type(base).__name__} is already built"
            )
        if not callable(getattr(base, "detect", None)):
            raise TypeError(f"base must be a grasp detector (with detect()), got {type(base)}")
        if not distance_m > 0.0:
            raise ValueError(f"distance_m must be > 0 metres, got {distance_m}")
        if not 0.0 < angle_deg <= 180.0:
            raise ValueError(f"angle_deg must lie in (0, 180] degrees, got {angle_deg}")
        self.base = base
        self.distance_m = float(distance_m)
        self.angle_deg = float(angle_deg)
        self.last_counts: dict[str, int] = {}

    def detect(self, scene: SceneEstimate, *, seed: int | None = None) -> list[Grasp]:
        """The base detector's grasps on `scene.cloud` that every reading also gives, in the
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
            others = self.base.detect(scene.alternative(name), seed=seed)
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
