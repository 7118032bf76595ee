"""A privileged grasp oracle: top-down grasps computed from the ground-truth object poses.

It validates the physics of grasping (an oracle that knows every object's mesh and pose
should almost always succeed on isolated objects) and gives a reference policy for tests. It
reads the simulator's state, so it is not a perception method and no agent may use it.

For the object, it looks straight down (approach along world -z) and, over closing directions
every `yaw_step_deg` degrees, measures the object's width inside the band the fingers sweep,
then closes across the narrowest direction that fits the hand, at the centre of that band,
with the fingers reaching down to about `grasp_depth` below the object's top. Of the grasp's
two equal forms (turned by half a turn about the approach), it gives the one the arm reaches
without wrapping its last joint (`OracleConfig.closing_axis_hint`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import trimesh

from rgbgrasp_env.robot import DEFAULT_FINGERS, FINGER_HANDS
from rgbgrasp_env.scene import World
from rgbgrasp_task.grasp import grasp_action, no_grasp_action
from rgbgrasp_task.hand import HandGeometry


@dataclass(frozen=True)
class OracleConfig:
    yaw_step_deg: float = 7.5
    grasp_depth: float = 0.03
    """How far below the object's top the TCP goes (m), limited by the table clearance."""
    table_clearance: float = 0.003
    """Smallest height of the fingertips above the table (m): the antipodal detector's
    `table_clearance`, so that low objects (the "low" set, 5 to 20 mm tall) are pinched on the
    pads' last millimetres (6 mm until 2026-12-25, which left nothing to hold of an object
    lower than that and fewer than 3 mm of one lower than 9 mm)."""
    width_margin: float = 0.015
    """Opening added to the measured width (m)."""
    surface_samples: int = 3000
    closing_axis_hint: tuple[float, float] = (0.0, -1.0)
    """World (x, y) direction the closing axis (TCP y) is turned towards: the TCP's y at the
    ready pose (`rgbgrasp_env.robot.HOME_Q`, and the flying hand's home). A closing axis on
    the other side asks joint 7 to turn past its +-166 degrees, and the arm cannot reach it."""


@dataclass(frozen=True)
class OracleGrasp:
    T_world_tcp: np.ndarray
    width: float
    measured_width: float


def object_surface_points(world: World, i: int, count: int, seed: int = 0) -> np.ndarray:
    """(count, 3) points on object i's visual surface, world frame (ground truth)."""
    mesh = world.objects[i].mesh.visual
    points, _ = trimesh.sample.sample_surface(mesh, count, seed=seed)
    T = world.object_pose(i)
    return np.asarray(points) @ T[:3, :3].T + T[:3, 3]


def top_down_grasp(
    world: World,
    i: int,
    config: OracleConfig = OracleConfig(),
    hand: HandGeometry = FINGER_HANDS[DEFAULT_FINGERS],
) -> OracleGrasp | None:
    """The oracle's grasp of object i with `hand` (the environment's, `env.unwrapped.hand`), or
    None when no direction fits the hand or the object is lower than the fingertips may go."""
    points = object_surface_points(world, i, config.surface_samples)
    top = float(points[:, 2].max())
    table_top_z = 0.0  # the world frame's convention
    tcp_z = max(top - config.grasp_depth, table_top_z + hand.tip_z + config.table_clearance)
    # Only what lies between the fingertips' and palm's heights matters for the width.
    band_z = points[(points[:, 2] > tcp_z - hand.tip_z) & (points[:, 2] < top + 0.001)]
    if not len(band_z):
        return None  # the object lies wholly below the lowest the fingertips may go
    centre_xy = 0.5 * (band_z[:, :2].min(0) + band_z[:, :2].max(0))
    best: tuple[float, np.ndarray, np.ndarray] | None = None
    for yaw in np.radians(np.arange(0.0, 180.0, config.yaw_step_deg)):
        y = np.array([np.cos(yaw), np.sin(yaw)])
        x = np.array([-y[1], y[0]])
        rel = band_z[:, :2] - centre_xy
        across = rel @ x
        # Points within the breadth of the fingers, around the grasp's centre line.
        centre_x = 0.5 * (across.min() + across.max())
        in_band = np.abs(across - centre_x) < hand.finger_width / 2
        if not in_band.any():
            continue
        along = rel[in_band] @ y
        width = float(along.max() - along.min())
        if best is None or width < best[0]:
            centre = centre_xy + centre_x * x + 0.5 * (along.max() + along.min()) * y
            best = (width, y, centre)
    if best is None or best[0] + 0.004 > hand.max_width:
        return None
    width, y2, centre = best
    if float(y2 @ np.asarray(config.closing_axis_hint)) < 0.0:
        y2 = -y2  # the same grasp for a parallel-jaw hand
    z_axis = np.array([0.0, 0.0, -1.0])
    y_axis = np.array([y2[0], y2[1], 0.0])
    T = np.eye(4)
    T[:3, 0] = np.cross(y_axis, z_axis)
    T[:3, 1] = y_axis
    T[:3, 2] = z_axis
    T[:3, 3] = [centre[0], centre[1], tcp_z]
    return OracleGrasp(T, min(width + config.width_margin, hand.max_width), width)


class TopDownOracle:
    """A privileged policy for the protocol's round loop: the top-down oracle grasp of the
    first object still present, read off the simulator's state (`env.unwrapped.world`), or
    "no grasp" when it finds none. For physics checks and timing; no agent may use it."""

    uses_ground_truth = True

    def __init__(self, env: Any, config: OracleConfig = OracleConfig()) -> None:
        self.env, self.config = env, config

    def reset(self) -> None:
        pass

    def act(self, obs: Any, info: Any = None) -> dict:
        world = self.env.unwrapped.world
        present = np.flatnonzero(world.present)
        if not len(present):
            return no_grasp_action()
        grasp = top_down_grasp(world, int(present[0]), self.config, self.env.unwrapped.hand)
        return no_grasp_action() if grasp is None else grasp_action(grasp.T_world_tcp, grasp.width)
