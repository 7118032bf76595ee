"""Wrist-camera trajectories: the paper's approach arc, circles with a view range, user poses.

A trajectory is a sequence of desired camera poses `T_world_cam` (OpenCV convention, metres),
each looking at the scene centre. The robot then moves its wrist camera through them; the poses
the environment reports are the ones the robot's kinematics reached, not these targets.

Trajectories are picked by a spec (`make_trajectory`): a name in the trajectory registry (the
built-in "approach", the "approach-arc-<degrees>" family (the approach with a wider or narrower
arc) and the "circular-<view range>" family, or one added with
`register_trajectory` / `register_trajectory_family`), a "module:attribute" entry point, a
(V, 4, 4) array of poses, or the path of a `.npy` file holding one. `trajectory_label` is what
run records and reports call a spec; a trajectory's `view_range_deg` is what reports plot.

Azimuth is measured in the table plane around the scene centre, from the world +x axis
(pointing away from the robot base) counter-clockwise; azimuth 180 degrees is the side of the
scene that faces the robot.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rgbgrasp_task.approach import ApproachArc, approach_arc_poses, arc_target, pose_on_circle
from rgbgrasp_task.registry import Registry, is_entry_point, resolve_entry_point
from rgbgrasp_task.workspace import Workspace

VIEW_RANGES_DEG = (90, 180, 270, 360)
"""The circular view ranges of the paper's Table I."""

APPROACH_ARC_FAMILY = "approach-arc"
"""The family "approach-arc-<degrees>": the approach trajectory sweeping another arc than 90."""

USER_LABEL_PREFIX = "user-"
"""Labels of user-given poses start with this, then 10 hex digits of the poses' SHA-256."""

ON_AXIS_TOLERANCE_M = 1e-6
"""A camera closer than this (horizontally) to the scene's vertical axis has no azimuth."""

CLOSED_CIRCLE_TOLERANCE_DEG = 1e-6
"""Slack when comparing the gap that closes a circle with the widest step between views."""


@dataclass(frozen=True)
class TrajectoryConfig:
    """Geometry shared by the built-in trajectories (metres, degrees); the approach arc's
    defaults are `rgbgrasp_task.approach.ApproachArc`'s."""

    radius: float = ApproachArc.radius_m
    """Horizontal distance of the camera from the scene centre."""
    circle_height: float = 0.45
    """Camera height above the table for circular trajectories."""
    approach_start_height: float = ApproachArc.start_height_m
    """Camera height above the table at the first view of the approach trajectory."""
    approach_end_height: float = ApproachArc.end_height_m
    """The paper's height threshold (about 40 cm) where the approach ends and the grasp begins."""
    approach_arc_deg: float = ApproachArc.arc_deg
    """Angle swept by the approach trajectory's projection on the table."""
    centre_azimuth_deg: float = ApproachArc.centre_azimuth_deg
    """Azimuth of the middle of every arc (180 = the side facing the robot)."""
    azimuth_jitter_deg: float = 30.0
    """Half-width of the uniform random shift of the arc's centre azimuth drawn at each capture
    (0 gives the same arc every time)."""
    target_height: float = ApproachArc.target_height_m
    """Height above the table of the point every view looks at (the scene centre)."""

    def approach_arc(self) -> ApproachArc:
        """The approach arc's geometry (`rgbgrasp_task.approach`) that this config sets."""
        return ApproachArc(
            radius_m=self.radius,
            start_height_m=self.approach_start_height,
            end_height_m=self.approach_end_height,
            arc_deg=self.approach_arc_deg,
            centre_azimuth_deg=self.centre_azimuth_deg,
            target_height_m=self.target_height,
        )


@dataclass(frozen=True)
class CameraTrajectory:
    """Desired wrist-camera poses, in capture order."""

    name: str
    """What records call it: `trajectory_label` of the spec it was made from."""
    T_world_cam: np.ndarray
    """(V, 4, 4) camera-to-world poses, OpenCV convention."""
    view_range_deg: float
    """Angle the views sweep about the scene's vertical axis, as the paper measures view range
    (see `measure_view_range_deg`; built-ins give their nominal range)."""

    def __len__(self) -> int:
        return len(self.T_world_cam)


TrajectoryFactory = Callable[
    [Workspace, int, TrajectoryConfig, np.random.Generator], CameraTrajectory
]
"""`factory(workspace, num_views, config, rng) -> CameraTrajectory`, called positionally; all
randomness comes from `rng`, and it returns `num_views` poses."""

TrajectoryFamilyFactory = Callable[
    [str, Workspace, int, TrajectoryConfig, np.random.Generator], CameraTrajectory
]
"""`factory(parameter, workspace, num_views, config, rng)` for the names "<family>-<parameter>";
`parameter` is the text after the dash, which the factory parses and checks (ValueError)."""

TrajectorySpec = str | os.PathLike | np.ndarray
"""A registered name, a "module:attribute" entry point, a (V, 4, 4) array of camera-to-world
poses, or the path of a `.npy` file holding one (a `str` ending in ".npy" or a path object)."""

_TRAJECTORIES: Registry[TrajectoryFactory] = Registry("camera trajectory")
_FAMILIES: Registry[TrajectoryFamilyFactory] = Registry("camera trajectory family")


def scene_target(workspace: Workspace, config: TrajectoryConfig) -> np.ndarray:
    """The world point every built-in view looks at."""
    return arc_target(workspace.table_center, config.target_height)


def approach_trajectory(
    workspace: Workspace, num_views: int, config: TrajectoryConfig, azimuth_shift_deg: float = 0.0
) -> CameraTrajectory:
    """The paper's approach trajectory: a ~90 degree arc whose height falls linearly.

    The poses are `rgbgrasp_task.approach.approach_arc_poses` of the config's arc
    (`TrajectoryConfig.approach_arc`) about the workspace's table centre: (x, y) spread linearly
    over `config.approach_arc_deg` around the scene centre and z linearly from
    `approach_start_height` to `approach_end_height`, every view looking at the scene centre.
    The record's name is "approach" at the config's default arc and "approach-arc-<degrees>"
    otherwise.
    """
    poses = approach_arc_poses(
        workspace.table_center, num_views, config.approach_arc(), azimuth_shift_deg
    )
    name = f"{APPROACH_ARC_FAMILY}-{config.approach_arc_deg:g}"
    if config.approach_arc_deg == TrajectoryConfig.approach_arc_deg:
        name = "approach"
    return CameraTrajectory(name, poses, config.approach_arc_deg)


def circular_trajectory(
    workspace: Workspace,
    view_range_deg: float,
    num_views: int,
    config: TrajectoryConfig,
    azimuth_shift_deg: float = 0.0,
) -> CameraTrajectory:
    """Views evenly spread over `view_range_deg` of a circle at a constant height.

    A 360 degree range places the views evenly around the full circle (no view repeated), so N
    views are 360/N apart and their azimuths span 360 - 360/N.
    """
    _check_num_views(num_views)
    if not 0 < view_range_deg <= 360:
        raise ValueError(f"view range must be in (0, 360] degrees, got {view_range_deg}")
    target = scene_target(workspace, config)
    centre = math.radians(config.centre_azimuth_deg + azimuth_shift_deg)
    span = math.radians(view_range_deg)
    if view_range_deg >= 360:
        azimuths = centre - math.pi + span * np.arange(num_views) / num_views
    else:
        azimuths = np.linspace(centre - span / 2, centre + span / 2, num_views)
    poses = np.stack(
        [pose_on_circle(target, config.radius, config.circle_height, a) for a in azimuths]
    )
    return CameraTrajectory(f"circular-{view_range_deg:g}", poses, float(view_range_deg))


def measure_view_range_deg(T_world_cam: np.ndarray, workspace: Workspace) -> float:
    """The view range of camera poses: the angle the views sweep about the scene, in degrees.

    The rule, as the paper measures view range (and as `circular_trajectory` defines it):

    1. The axis is the vertical line through the workspace's table centre (the scene target's
       x, y; heights play no part, so no `TrajectoryConfig` is needed).
    2. Each view's azimuth is the angle of its camera centre `T_world_cam[k, :3, 3]` about the
       axis in the table plane. A camera within `ON_AXIS_TOLERANCE_M` of the axis (straight
       above the scene) has none and is left out.
    3. The azimuths are unwrapped in capture order: consecutive views are taken to be less
       than 180 degrees apart, the shorter way round.
    4. The span S is the largest minus the smallest unwrapped azimuth. Views that go round
       more than once (S >= 360) give 360.
    5. The views close the circle when the gap left, 360 - S, is no wider than the widest step
       between consecutive views (within `CLOSED_CIRCLE_TOLERANCE_DEG`): the range is then the
       span plus that closing step, 360. So N views evenly 360/N apart give 360 (their span is
       360 - 360/N), as `circular_trajectory` defines it. Otherwise the range is S.
    6. Fewer than two views with an azimuth give 0.

    Rule 5 cannot tell N views evenly spread over 360 (N - 1) / N degrees from a closed circle:
    they are the same poses ("circular-270" with 4 views measures 360).
    """
    poses = np.asarray(T_world_cam, dtype=float)
    offset = poses[:, :2, 3] - np.asarray(workspace.table_center, dtype=float)[:2]  # (V, 2)
    offset = offset[np.linalg.norm(offset, axis=1) > ON_AXIS_TOLERANCE_M]
    if len(offset) < 2:
        return 0.0
    azimuth = np.degrees(np.unwrap(np.arctan2(offset[:, 1], offset[:, 0])))
    span = float(np.ptp(azimuth))
    widest_step = float(np.max(np.abs(np.diff(azimuth))))
    if span >= 360.0 or 360.0 - span <= widest_step + CLOSED_CIRCLE_TOLERANCE_DEG:
        return 360.0
    return span


def user_trajectory(
    T_world_cam: np.ndarray, workspace: Workspace, *, name: str | None = None
) -> CameraTrajectory:
    """A trajectory from user-given camera-to-world poses (V, 4, 4), OpenCV convention.

    Its view range is measured about `workspace`'s scene by `measure_view_range_deg`; its name is
    `name`, by default the poses' label "user-<hash>" (`trajectory_label`).
    """
    poses = _checked_poses(T_world_cam, "user trajectory")
    return CameraTrajectory(
        name if name is not None else _poses_label(poses),
        poses,
        measure_view_range_deg(poses, workspace),
    )


def load_trajectory_file(path: str | os.PathLike) -> np.ndarray:
    """The (V, 4, 4) float64 camera-to-world poses (OpenCV) held by the `.npy` file at `path`.

    Raises FileNotFoundError when there is no such file and ValueError naming the file when it
    is not a numeric `.npy` array, has another shape, or holds a pose that is not rigid.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"trajectory file {str(path)!r} does not exist")
    try:
        poses = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as error:
        raise ValueError(f"trajectory file {str(path)!r} is not a .npy array: {error}") from None
    if not isinstance(poses, np.ndarray) or not np.issubdtype(poses.dtype, np.number):
        raise ValueError(f"trajectory file {str(path)!r} does not hold a numeric array")
    return _checked_poses(poses, f"trajectory file {str(path)!r}")


def register_trajectory(
    name: str, factory: TrajectoryFactory | str, *, overwrite: bool = False
) -> None:
    """Register `factory` (a callable or a "module:attribute" string) as the trajectory `name`.

    The factory is called as `factory(workspace, num_views, config, rng)` and returns a
    `CameraTrajectory` of `num_views` poses. Raises ValueError if `name` is taken (by a
    trajectory or a family) and `overwrite` is False.
    """
    _check_factory(factory)
    if name in _FAMILIES and not overwrite:
        raise ValueError(f"{name!r} is already registered as a camera trajectory family")
    _TRAJECTORIES.register(name, factory, overwrite=overwrite)


def register_trajectory_family(
    family: str, factory: TrajectoryFamilyFactory | str, *, overwrite: bool = False
) -> None:
    """Register a parametric family: the names "<family>-<parameter>" build
    `factory(parameter, workspace, num_views, config, rng)` ("circular" is one).

    A name registered exactly with `register_trajectory` wins over a family member.
    """
    _check_factory(factory)
    if family in _TRAJECTORIES and not overwrite:
        raise ValueError(f"{family!r} is already registered as a camera trajectory")
    _FAMILIES.register(family, factory, overwrite=overwrite)


def unregister_trajectory(name: str) -> None:
    """Remove the trajectory or family `name` (KeyError naming the registered ones if absent)."""
    if name in _TRAJECTORIES:
        _TRAJECTORIES.unregister(name)
    elif name in _FAMILIES:
        _FAMILIES.unregister(name)
    else:
        raise KeyError(f"no camera trajectory named {name!r}; registered: {_registered_text()}")


def available_trajectories() -> list[str]:
    """Registered names, sorted, families written "<family>-<parameter>"."""
    return sorted([*_TRAJECTORIES.names(), *(f"{f}-<parameter>" for f in _FAMILIES.names())])


def parse_trajectory_name(name: str) -> tuple[str, str | None]:
    """How the registry reads `name`: (name, None) for a registered trajectory, (family,
    parameter text) for a family member: "approach" -> ("approach", None), "circular-180" ->
    ("circular", "180"). Raises ValueError ("unknown trajectory", listing the registered names).

    Parameters are checked only when the trajectory is made.
    """
    if name in _TRAJECTORIES:
        return name, None
    matches = [
        (name[:i], name[i + 1 :])
        for i, char in enumerate(name)
        if char == "-" and name[:i] in _FAMILIES and i + 1 < len(name)
    ]
    if matches:
        return max(matches, key=lambda m: len(m[0]))  # the most specific family
    raise ValueError(
        f"unknown trajectory {name!r}; registered: {_registered_text()} (the paper's: "
        f"approach, {', '.join(f'circular-{v}' for v in VIEW_RANGES_DEG)}); or give a "
        "'module:attribute' entry point, a (V, 4, 4) array of camera-to-world poses or the path "
        "of a .npy file holding one"
    )


def trajectory_label(spec: TrajectorySpec) -> str:
    """What run records and reports call the trajectory of `spec`.

    A name or an entry point is itself; poses (an array or a `.npy` file) are
    "user-<first 10 hex digits of the SHA-256 of their float64 little-endian (V, 4, 4) bytes>",
    so the same poses always get the same label. Raises like `make_trajectory` on a bad spec.
    """
    poses = _spec_poses(spec)
    if poses is not None:
        return _poses_label(poses)
    if not is_entry_point(spec):
        parse_trajectory_name(spec)
    return spec


def view_range_of_label(
    label: str,
    workspace: Workspace | None = None,
    num_views: int = 12,
    config: TrajectoryConfig | None = None,
) -> float | None:
    """The view range (degrees) of the trajectory a record labels `label`, for reports.

    Registered names and entry points are built (with a fixed seed, defaults for the rest) and
    their `view_range_deg` returned: "circular-22.5" -> 22.5, "approach" -> 90. A "user-..."
    label names poses that are not at hand: None (read the record's `view_range_deg`).
    """
    if label.startswith(USER_LABEL_PREFIX) and not is_entry_point(label):
        if not any(label == name or label.startswith(f"{name}-") for name in _registered()):
            return None
    trajectory = make_trajectory(
        label,
        workspace if workspace is not None else Workspace(),
        num_views,
        config if config is not None else TrajectoryConfig(),
        np.random.default_rng(0),
    )
    return trajectory.view_range_deg


def make_trajectory(
    spec: TrajectorySpec,
    workspace: Workspace,
    num_views: int,
    config: TrajectoryConfig,
    rng: np.random.Generator,
) -> CameraTrajectory:
    """Build the trajectory `spec` asks for; its `name` is `trajectory_label(spec)`.

    Registered trajectories and entry points get `workspace`, `num_views`, `config` and `rng`
    (the built-ins draw the shift of their arc's centre azimuth from `rng`); poses (an array or a
    `.npy` file) are taken as they are and `num_views` is ignored. Raises ValueError on an
    unknown name (listing the registered ones) or bad poses, FileNotFoundError on a missing file.
    """
    poses = _spec_poses(spec)
    if poses is not None:
        return user_trajectory(poses, workspace)
    if is_entry_point(spec):
        entry = resolve_entry_point(spec)
        if not callable(entry):
            poses = _checked_poses(entry, f"entry point {spec!r}")
            return user_trajectory(poses, workspace, name=spec)
        trajectory = entry(workspace, num_views, config, rng)
    else:
        name, parameter = parse_trajectory_name(spec)
        if parameter is None:
            trajectory = _TRAJECTORIES.get(name)(workspace, num_views, config, rng)
        else:
            trajectory = _FAMILIES.get(name)(parameter, workspace, num_views, config, rng)
    if not isinstance(trajectory, CameraTrajectory):
        raise TypeError(f"trajectory {spec!r} made a {type(trajectory).__name__}, no trajectory")
    poses = _checked_poses(trajectory.T_world_cam, f"trajectory {spec!r}")
    if len(poses) != num_views:
        raise ValueError(f"trajectory {spec!r} made {len(poses)} views, {num_views} asked for")
    return dataclasses.replace(trajectory, name=spec, T_world_cam=poses)


def prepare_trajectory(
    spec: TrajectorySpec, workspace: Workspace, num_views: int, config: TrajectoryConfig
) -> tuple[str | np.ndarray, int]:
    """Check `spec` once, early (an env's constructor): (what to pass to `make_trajectory` at
    every capture, the number of views it gives).

    Files are read here, once: their poses are returned. Names and entry points are built once
    with a throwaway generator, so bad parameters and factories fail here.
    """
    poses = _spec_poses(spec)
    if poses is not None:
        return poses, len(poses)
    make_trajectory(spec, workspace, num_views, config, np.random.default_rng(0))
    return spec, num_views


def _approach(
    workspace: Workspace, num_views: int, config: TrajectoryConfig, rng: np.random.Generator
) -> CameraTrajectory:
    shift = rng.uniform(-config.azimuth_jitter_deg, config.azimuth_jitter_deg)
    return approach_trajectory(workspace, num_views, config, shift)


def _approach_arc(
    parameter: str,
    workspace: Workspace,
    num_views: int,
    config: TrajectoryConfig,
    rng: np.random.Generator,
) -> CameraTrajectory:
    arc_deg = _degrees_parameter(f"{APPROACH_ARC_FAMILY}-{parameter}", parameter, "arc")
    return _approach(
        workspace, num_views, dataclasses.replace(config, approach_arc_deg=arc_deg), rng
    )


def _degrees_parameter(name: str, parameter: str, what: str) -> float:
    """A family member's angle in (0, 360] degrees, or ValueError naming `name`."""
    try:
        degrees = float(parameter)
    except ValueError:
        degrees = math.nan
    if not 0 < degrees <= 360:  # also refuses nan
        raise ValueError(
            f"unknown trajectory {name!r}: the {what} must be a number of degrees in (0, 360]"
        )
    return degrees


def _circular(
    parameter: str,
    workspace: Workspace,
    num_views: int,
    config: TrajectoryConfig,
    rng: np.random.Generator,
) -> CameraTrajectory:
    view_range = _degrees_parameter(f"circular-{parameter}", parameter, "view range")
    shift = rng.uniform(-config.azimuth_jitter_deg, config.azimuth_jitter_deg)
    return circular_trajectory(workspace, view_range, num_views, config, shift)


def _spec_poses(spec: TrajectorySpec) -> np.ndarray | None:
    """The checked poses of an array or `.npy` spec; None for a name or an entry point."""
    if isinstance(spec, os.PathLike) or (isinstance(spec, str) and spec.lower().endswith(".npy")):
        return load_trajectory_file(spec)
    if isinstance(spec, str):
        return None
    return _checked_poses(spec, "user trajectory")


def _checked_poses(T_world_cam: np.ndarray, what: str) -> np.ndarray:
    try:
        poses = np.array(T_world_cam, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{what} must be (V, 4, 4) camera-to-world poses") from None
    if poses.ndim != 3 or poses.shape[1:] != (4, 4) or len(poses) == 0:
        raise ValueError(f"{what} must be (V, 4, 4) camera-to-world poses, got shape {poses.shape}")
    if not np.all(np.isfinite(poses)):
        raise ValueError(f"{what} contains NaN or inf")
    R = poses[:, :3, :3]
    orthonormal = np.all(np.isclose(R @ np.swapaxes(R, 1, 2), np.eye(3), atol=1e-5), axis=(1, 2))
    bad = np.flatnonzero(~(orthonormal & np.isclose(np.linalg.det(R), 1.0, atol=1e-5)))
    if len(bad):
        raise ValueError(f"{what}: the rotation part of pose {bad.tolist()} is not a rotation")
    if not np.allclose(poses[:, 3], [0, 0, 0, 1]):
        raise ValueError(f"{what}: the last row of every pose must be [0, 0, 0, 1]")
    return poses


def _poses_label(poses: np.ndarray) -> str:
    data = np.ascontiguousarray(poses, dtype="<f8").tobytes()
    return USER_LABEL_PREFIX + hashlib.sha256(data).hexdigest()[:10]


def _check_factory(factory: object) -> None:
    if not (callable(factory) or (isinstance(factory, str) and is_entry_point(factory))):
        raise TypeError("a trajectory factory must be callable or a 'module:attribute' string")


def _registered() -> list[str]:
    return [*_TRAJECTORIES.names(), *_FAMILIES.names()]


def _registered_text() -> str:
    return ", ".join(available_trajectories()) or "none"


def _check_num_views(num_views: int) -> None:
    if num_views < 1:
        raise ValueError(f"num_views must be at least 1, got {num_views}")


register_trajectory("approach", _approach)
register_trajectory_family(APPROACH_ARC_FAMILY, _approach_arc)
register_trajectory_family("circular", _circular)
