"""`FieldCheckedDetector`: a base detector's grasps whose fingers sweep through no material of
the reconstructed field.

A cloud keeps one depth per ray. Where a ray grazes an object's flank, its weight splits
between the flank and the table behind, and the depth read off it (the median) falls on
either: the object's outline in the cloud is eroded by a few millimetres, and a finger placed
the clearance away from that outline slides down along the real flank. On the decision
benchmark (`benchmarks/results/findings.md`) this is how most of the NeRF agent's approach
collisions happen (`benchmarks.studies.approach_contacts`): the first touch is the target
itself, mostly on a finger's pad at its side edge, while the true surface stays within the 3 mm
the failure diagnosis tolerates. The field may still hold density where the cloud lost the
surface. This detector integrates it through the volume each finger sweeps on its way in,
column by column along the approach, and keeps the grasps whose most opaque column stays at or
below `max_opacity`. Measured on two draws' fits it did not pay (+0.01 pooled, not the
default): it removes grasps that hit true geometry, not the grazes, whose flanks the field
shows as faintly as the cloud does.

Frames and units: world frame, metres; the hand's boxes are `rgbgrasp_task.hand_collision`'s,
in the TCP frame (z the approach, y the closing axis).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from rgbgrasp_agent.grasping.detector import GraspDetector
from rgbgrasp_agent.grasping.registry import base_detector
from rgbgrasp_agent.grasping.scene import SceneEstimate
from rgbgrasp_task.grasp import Grasp
from rgbgrasp_task.hand import HandGeometry
from rgbgrasp_task.hand_collision import hand_boxes


def finger_sweep_opacity(
    density: Callable[[np.ndarray], np.ndarray],
    grasps: list[Grasp],
    hand: HandGeometry,
    *,
    table_z: float,
    sweep_m: float = 0.05,
    step_m: float = 0.001,
    table_layer_m: float = 0.001,
    across: int = 5,
    through: int = 4,
) -> np.ndarray:
    """(G,) the opacity of the most opaque column the fingers of each grasp sweep through.

    Each finger's box (`hand_boxes`, swept `sweep_m` back along the approach: the way in from
    the pre-grasp pose) is cut into `across` x `through` columns along the approach (across the
    finger's breadth, through its thickness), sampled every `step_m`; a column's opacity is
    1 - exp(-sum of density * step_m). Samples less than `table_layer_m` above `table_z` count
    as empty (the base detector keeps the fingertips above the table).

    Args:
        density: `(N, 3) world points -> (N,)` optical density per metre
            (`SceneEstimate.density`).
        grasps: the grasps, world frame.
        hand: the hand whose fingers sweep.
    """
    if not grasps:
        return np.zeros(0)
    columns = []  # per grasp, (2 * across * through, samples, 3) TCP-frame points
    for grasp in grasps:
        boxes = hand_boxes(grasp.width, hand, sweep_m)[:2]
        per_finger = []
        for lo, hi in boxes:
            x = np.linspace(lo[0], hi[0], across)
            y = np.linspace(lo[1], hi[1], through)
            z = np.arange(hi[2], lo[2] - 1e-12, -step_m)
            grid = np.stack(np.meshgrid(x, y, z, indexing="ij"), axis=-1)
            per_finger.append(grid.reshape(across * through, len(z), 3))
        columns.append(np.concatenate(per_finger))
    local = np.stack(columns)  # (G, C, S, 3)
    rotations = np.stack([g.rotation for g in grasps])  # (G, 3, 3)
    positions = np.stack([g.position for g in grasps])  # (G, 3)
    world = np.einsum("gij,gcsj->gcsi", rotations, local) + positions[:, None, None, :]
    values = density(world.reshape(-1, 3)).reshape(world.shape[:3])
    values = np.where(world[..., 2] >= table_z + table_layer_m, values, 0.0)
    optical_depth = values.sum(axis=2) * step_m  # (G, C)
    return 1.0 - np.exp(-optical_depth.max(axis=1))


class FieldCheckedDetector:
    """A base detector's grasps whose fingers sweep through less than `max_opacity` of the
    reconstruction's field (see the module docstring).

    Args:
        base: the detector (a `GraspDetector`, or a registered name or entry point built with
            `base_options`).
        max_opacity: a grasp is kept when its most opaque finger column
            (`finger_sweep_opacity`) is at most this, in [0, 1].
        sweep_m: how far back along the approach the fingers' way in is checked, metres (the
            environment's pre-grasp distance, 5 cm, by default).
        step_m: sampling step along each column, metres.
        table_layer_m: samples less than this above the table top are the table's, metres.
        **base_options: keyword arguments of the base detector, when `base` is a name.

    The scene must give its density (`SceneEstimate.has_density`: a NeRF's does); a ValueError
    says so where it does not. Where no grasp passes, all of them are returned, the least
    opaque sweep first: a doubtful grasp is still worth trying when there is nothing else. Each
    grasp returned carries its opacity as `info["sweep_opacity"]`; `last_counts` says how many
    grasps the base gave and how many passed.
    """

    record_excludes = ("last_counts",)
    """What the last detection counted, not what the detector is (`rgbgrasp_task.config_record`)."""

    def __init__(
        self,
        base: str | GraspDetector = "antipodal",
        *,
        max_opacity: float = 0.3,
        sweep_m: float = 0.05,
        step_m: float = 0.001,
        table_layer_m: float = 0.001,
        **base_options: Any,
    ) -> None:
        base = base_detector(base, base_options, "FieldCheckedDetector")
        if not 0.0 <= max_opacity <= 1.0:
            raise ValueError(f"max_opacity must lie in [0, 1], got {max_opacity}")
        if not (sweep_m >= 0.0 and table_layer_m >= 0.0):
            raise ValueError(
                f"sweep_m and table_layer_m must be >= 0 metres, got {sweep_m}, {table_layer_m}"
            )
        if not step_m > 0.0:
            raise ValueError(f"step_m must be > 0 metres, got {step_m}")
        self.base = base
        self.max_opacity = float(max_opacity)
        self.sweep_m = float(sweep_m)
        self.step_m = float(step_m)
        self.table_layer_m = float(table_layer_m)
        self.last_counts: dict[str, int] = {}

    def detect(self, scene: SceneEstimate, *, seed: int | None = None) -> list[Grasp]:
        """The base detector's grasps whose fingers' sweep is clear of the field, in the
        base's order; all of them, least opaque first, where none is (`GraspDetector.detect`)."""
        if not scene.has_density:
            raise ValueError(
                "FieldCheckedDetector needs a scene whose reconstruction is a field "
                "(SceneEstimate.has_density is False: a depth sensor or a point cloud gives "
                "none); use the base detector alone"
            )
        grasps = self.base.detect(scene, seed=seed)
        opacity = finger_sweep_opacity(
            scene.density,
            grasps,
            scene.hand,
            table_z=float(scene.workspace.lower[2]),
            sweep_m=self.sweep_m,
            step_m=self.step_m,
            table_layer_m=self.table_layer_m,
        )
        for grasp, value in zip(grasps, opacity, strict=True):
            grasp.info["sweep_opacity"] = float(value)
        clear = opacity <= self.max_opacity
        self.last_counts = {"grasps": len(grasps), "clear": int(clear.sum())}
        if not clear.any():
            return [grasps[i] for i in np.argsort(opacity, kind="stable")]
        return [g for g, keep in zip(grasps, clear, strict=True) if keep]
