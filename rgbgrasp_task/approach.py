"""The approach arc: the paper's descending wrist-camera trajectory, as geometry (numpy only).

The camera sweeps `arc_deg` of a circle of `radius_m` about the vertical axis through the
workspace's table centre while its height above the table falls linearly from
`start_height_m` to `end_height_m`; every view looks at the point `target_height_m` above the
table centre. This is the one definition: the environment's "approach" and
"approach-arc-<degrees>" trajectories (`rgbgrasp_env.trajectories`) and the NeRF's synthetic
approach views (`rgbgrasp_agent.nerf.synthetic.approach_arc`) both take their poses from here.

Azimuth is measured in the table plane about that axis, from the world +x axis (pointing away
from the robot base) counter-clockwise; azimuth 180 degrees is the side of the scene that faces
the robot. Poses are camera-to-world 4x4 matrices `T_world_cam` in the OpenCV convention.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .frames import look_at


@dataclass(frozen=True)
class ApproachArc:
    """Geometry of the approach arc (metres, degrees); the defaults are the environment's."""

    radius_m: float = 0.22
    """Horizontal distance of the camera from the scene's vertical axis."""
    start_height_m: float = 0.60
    """Camera height (world z; the table top is at z = 0) at the first view."""
    end_height_m: float = 0.40
    """Camera height (world z) at the last view: the paper's height threshold (about 40 cm)
    where the approach ends and the grasp begins."""
    arc_deg: float = 90.0
    """Angle the views sweep about the scene's vertical axis, in (0, 360]."""
    centre_azimuth_deg: float = 180.0
    """Azimuth of the middle of the arc (180 = the side facing the robot)."""
    target_height_m: float = 0.05
    """Height above the table centre of the point every view looks at."""


def arc_target(table_center: np.ndarray, target_height_m: float) -> np.ndarray:
    """(3,) world point `target_height_m` above `table_center` (a `Workspace.table_center`)."""
    return table_center + [0.0, 0.0, target_height_m]


def pose_on_circle(
    target: np.ndarray, radius_m: float, height_m: float, azimuth_rad: float
) -> np.ndarray:
    """(4, 4) `T_world_cam` of a camera at `radius_m` from `target`'s vertical axis, at
    azimuth `azimuth_rad` and world height `height_m`, looking at `target`."""
    eye = np.array(
        [
            target[0] + radius_m * math.cos(azimuth_rad),
            target[1] + radius_m * math.sin(azimuth_rad),
            height_m,
        ]
    )
    return look_at(eye, target)


def approach_arc_poses(
    table_center: np.ndarray,
    num_views: int,
    arc: ApproachArc = ApproachArc(),
    azimuth_shift_deg: float = 0.0,
) -> np.ndarray:
    """(V, 4, 4) `T_world_cam` of `num_views` views on the approach arc, in capture order.

    `table_center` is the (3,) world point of the table top below the scene centre
    (`Workspace.table_center`). Azimuths are spread linearly over `arc.arc_deg`, centred on
    `arc.centre_azimuth_deg + azimuth_shift_deg`, and heights linearly from
    `arc.start_height_m` to `arc.end_height_m`; one view sits at the arc's start. Raises
    ValueError for `num_views` < 1 or an arc outside (0, 360] degrees.
    """
    if num_views < 1:
        raise ValueError(f"num_views must be at least 1, got {num_views}")
    if not 0 < arc.arc_deg <= 360:
        raise ValueError(f"approach arc must be in (0, 360] degrees, got {arc.arc_deg}")
    target = arc_target(table_center, arc.target_height_m)
    half = math.radians(arc.arc_deg) / 2
    centre = math.radians(arc.centre_azimuth_deg + azimuth_shift_deg)
    azimuths = np.linspace(centre - half, centre + half, num_views)
    heights = np.linspace(arc.start_height_m, arc.end_height_m, num_views)
    return np.stack(
        [pose_on_circle(target, arc.radius_m, h, a) for a, h in zip(azimuths, heights, strict=True)]
    )
