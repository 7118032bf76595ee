"""The clutter-removal environment: one episode is one round, one step is one grasp attempt."""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces

from rgbgrasp_env.camera import CameraIntrinsics
from rgbgrasp_env.depth_sensor import D415Config, simulate_sensor_depth
from rgbgrasp_env.grasp_execution import GraspExecutionConfig, execute_grasp
from rgbgrasp_env.materials import MATERIAL_MODES, assign_materials, table_material
from rgbgrasp_env.objects import ObjectMesh, load_mesh_folder, procedural_object_set
from rgbgrasp_env.rendering import RenderedView, ViewRenderer
from rgbgrasp_env.robot import HAND, HOME_Q, PandaIK
from rgbgrasp_env.robot_control import ArmController, FlyingHandController, RobotController
from rgbgrasp_env.scene import (
    OVERVIEW_CAMERA,
    World,
    build_world,
    generate_packed,
    generate_pile,
    settle,
)
from rgbgrasp_env.trajectories import (
    CameraTrajectory,
    TrajectoryConfig,
    make_trajectory,
    prepare_trajectory,
)
from rgbgrasp_task.grasp import no_grasp_action, parse_action
from rgbgrasp_task.rotations import pose_from_position_quaternion
from rgbgrasp_task.workspace import Workspace

SCENES = ("pile", "packed")
ROBOTS = ("panda", "flying")
QUATERNION_NORM_TOLERANCE = 1e-2
"""How far from 1 a grasp quaternion's norm may be before the action is not a rotation."""


class TrajectoryUnreachableError(RuntimeError):
    """A view of the camera trajectory lies outside what the arm can reach."""


class ClutterRemovalEnv(gym.Env):
    """Clutter removal with a Franka Panda and a wrist RGB camera (RGBGrasp's setting).

    ## Description
    A Panda stands at a table with a 0.30 m workspace cube in front of it (`Workspace`) holding
    a pile or a packed arrangement of objects (procedural, or the user's meshes) whose
    materials are diffuse, specular, transparent or a mix. Before every grasp the arm moves its
    wrist camera along a trajectory and captures the views: the observation. The policy answers
    with one 6-DoF grasp; the arm executes it (VGN's protocol: pregrasp 5 cm back, approach,
    close, lift 10 cm) and a held object is removed. Episode = one clutter-removal round.

    ## Observation Space
    A `Dict`, V views of H x W pixels:
    - `rgb`: (V, H, W, 3) uint8 images, in capture order;
    - `cam2world_cv`: (V, 4, 4) float64 camera-to-world poses `T_world_cam`, OpenCV convention
      (x right, y down, z forward), metres; computed from the arm's kinematics at each view;
    - `intrinsic_cv`: (3, 3) float64 pinhole matrix K in pixels (pixel (0, 0) is the centre
      of the top-left pixel);
    - `sensor_depth` (only with `sensor_depth=True`): (V, H, W) float32 z-depth in metres from
      the simulated RealSense D415 (`rgbgrasp_env.depth_sensor`); 0 marks an invalid pixel.
    World frame: z up, table top at z = 0, the Panda base at the origin.

    ## Action Space
    A `Dict`:
    - `grasp_pose`: (7,) float64, the TCP pose: position (x, y, z) in metres, world frame,
      then a unit quaternion (w, x, y, z). TCP frame: z along the approach direction, y along
      the finger closing direction, origin between the finger pads (`robot.HandGeometry`);
    - `width`: (1,) float64, opening before closing, metres, in [0, 0.08];
    - `no_grasp`: 0 or 1; 1 means the policy found no grasp, which ends the round.
    A malformed action (missing key, wrong shape, NaN or inf) raises `ValueError`. A
    well-formed action the robot must not execute (a quaternion whose norm is not within
    `QUATERNION_NORM_TOLERANCE` of 1, a position outside the workspace grown by 5 cm, a width
    outside [0, 0.08]) is a failed attempt with `info["failure_reason"] = "invalid_action"`
    and the problem in `info["invalid_action"]`, as a real robot's safety layer refuses it.

    ## Rewards
    1 for a successful grasp (an object still between the fingers after the lift), else 0.

    ## Episode End
    Terminated when the workspace is clear, when the policy says `no_grasp`, or after
    `max_consecutive_failures` (2) failed attempts in a row. Never truncated by the env: a
    round ends within 2 x (number of objects) + 1 steps. When the episode terminates, the
    returned observation is the last captured one (no new trajectory is flown).

    ## Info
    - `gt_depth` (V, H, W) float32: ground-truth z-depth of each view (metres, 0 = nothing hit;
      transparent objects are solid); `gt_segmentation` (V, H, W) int32: 1 + index of the
      object seen, 0 elsewhere; `gt_object_poses` (N, 4, 4): world poses of all N objects of
      the scene, `gt_object_present` (N,) bool; `object_names`, `object_materials`;
    - `objects_at_start`, `objects_removed`, `objects_remaining`, `attempts`, `successes`:
      the round's running counts; `outcome` ("success" | "failure" | "no_grasp"),
      `failure_reason`, `grasped_object` of the last attempt; `timing` (seconds per stage);
    - `trajectory` (its label: the name, or "user-<hash>" for poses; see
      `rgbgrasp_env.trajectories.trajectory_label`), `view_range_deg` (the angle the views sweep
      about the scene), `target_cam2world_cv` (the poses asked for).

    ## Arguments
    - `scene`: "pile" or "packed"; `num_objects`: objects per scene (default 5);
    - `materials`: "diffuse" | "specular" | "transparent" | "mixed";
    - `trajectory`: "approach" (the paper's 90-degree descending arc), "circular-<degrees>"
      (a view range in (0, 360] at a constant height; the paper's 90, 180, 270, 360), another
      name registered with `rgbgrasp_env.trajectories.register_trajectory`, a "module:attr"
      factory, a (V, 4, 4) array of camera-to-world poses (OpenCV) or the path of a `.npy`
      file holding one (read once, here); `num_views` (default 12; ignored for poses);
      `trajectory_config`: radius, heights and jitter of the built-in trajectories;
    - `image_size`: (height, width) in pixels (default (240, 320)); `hfov_deg`: horizontal
      field of view (default 65, a D415 colour stream at 4:3);
    - `robot`: "panda" (the full arm, IK with mink) or "flying" (a free Panda hand, as VGN and
      GraspNeRF simulate); `show_robot_in_views`: draw the robot in the wrist views;
    - `sensor_depth`: add simulated D415 depth to the observation; `sensor_config`;
    - `object_set`: "train" | "test" (the procedural split), a folder of .obj/.stl meshes, or
      a sequence of `ObjectMesh`; `workspace`; `render_mode`: "rgb_array" (overview camera).

    ## Version History
    - v0: initial release.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(
        self,
        scene: str = "pile",
        num_objects: int = 5,
        materials: str = "mixed",
        trajectory: str | np.ndarray = "approach",
        num_views: int = 12,
        image_size: tuple[int, int] = (240, 320),
        hfov_deg: float = 65.0,
        robot: str = "panda",
        sensor_depth: bool = False,
        object_set: str | os.PathLike[str] | Sequence[ObjectMesh] = "test",
        workspace: Workspace = Workspace(),
        trajectory_config: TrajectoryConfig = TrajectoryConfig(),
        sensor_config: D415Config = D415Config(),
        grasp_config: GraspExecutionConfig = GraspExecutionConfig(),
        show_robot_in_views: bool = False,
        max_consecutive_failures: int = 2,
        render_mode: str | None = None,
    ) -> None:
        if scene not in SCENES:
            raise ValueError(f"unknown scene {scene!r}: use one of {SCENES}")
        if robot not in ROBOTS:
            raise ValueError(f"unknown robot {robot!r}: use one of {ROBOTS}")
        if materials not in MATERIAL_MODES:
            raise ValueError(f"unknown materials {materials!r}: use one of {MATERIAL_MODES}")
        if num_objects < 1:
            raise ValueError(f"num_objects must be at least 1, got {num_objects}")
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"unsupported render_mode {render_mode!r}")
        # Fail early on a bad name or file; poses (a file read once) fix the number of views.
        trajectory, num_views = prepare_trajectory(
            trajectory, workspace, num_views, trajectory_config
        )
        self.scene, self.num_objects, self.materials = scene, num_objects, materials
        self.trajectory, self.num_views = trajectory, num_views
        self.robot_kind, self.sensor_depth = robot, sensor_depth
        self.workspace = workspace
        self.trajectory_config, self.sensor_config = trajectory_config, sensor_config
        self.grasp_config = grasp_config
        self.show_robot_in_views = show_robot_in_views
        self.max_consecutive_failures = max_consecutive_failures
        self.render_mode = render_mode
        height, width = image_size
        self.intrinsics = CameraIntrinsics.from_hfov(width, height, hfov_deg)
        self.object_set = _resolve_object_set(object_set)
        self._ik = PandaIK() if robot == "panda" else None

        v, h, w = num_views, height, width
        obs_spaces: dict[str, spaces.Space] = {
            "rgb": spaces.Box(0, 255, (v, h, w, 3), np.uint8),
            "cam2world_cv": spaces.Box(-np.inf, np.inf, (v, 4, 4), np.float64),
            "intrinsic_cv": spaces.Box(0.0, np.inf, (3, 3), np.float64),
        }
        if sensor_depth:
            obs_spaces["sensor_depth"] = spaces.Box(0.0, np.inf, (v, h, w), np.float32)
        self.observation_space = spaces.Dict(obs_spaces)
        self.action_space = spaces.Dict(
            {
                "grasp_pose": spaces.Box(-2.0, 2.0, (7,), np.float64),
                "width": spaces.Box(0.0, HAND.max_width, (1,), np.float64),
                "no_grasp": spaces.Discrete(2),
            }
        )
        self._world: World | None = None
        self._robot: RobotController | None = None
        self._views: ViewRenderer | None = None
        self._overview: mujoco.Renderer | None = None
        self._obs: dict[str, np.ndarray] | None = None

    # -- Gymnasium API ---------------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        t0 = time.perf_counter()
        rng = self.np_random
        for _ in range(10):
            self._build_scene(rng)
            if self._world.present.any():
                break
        else:
            raise RuntimeError("could not generate a scene with an object in the workspace")
        world = self._world
        self._counts = {
            "objects_at_start": int(world.present.sum()),
            "objects_removed": 0,
            "attempts": 0,
            "successes": 0,
        }
        self._consecutive_failures = 0
        t1 = time.perf_counter()
        obs, info = self._capture()
        info["timing"] = {"scene_s": t1 - t0, "capture_s": time.perf_counter() - t1}
        info.update(outcome=None, failure_reason="", grasped_object=None)
        return obs, info

    def step(self, action: dict[str, Any]):
        if self._world is None:
            raise RuntimeError("call reset() before step()")
        grasp_pose, width, no_grasp = parse_action(action)
        world, robot = self._world, self._robot
        info: dict[str, Any] = {"failure_reason": "", "grasped_object": None, "invalid_action": ""}
        timing: dict[str, float] = {}
        if no_grasp:
            info["outcome"] = "no_grasp"
            info.update(self._round_info())
            info["timing"] = timing
            return _copy_obs(self._obs), 0.0, True, False, info

        self._counts["attempts"] += 1
        t0 = time.perf_counter()
        problem = self._check_grasp(grasp_pose, width)
        if problem:
            success, info["failure_reason"], info["invalid_action"] = (
                False,
                "invalid_action",
                problem,
            )
        else:
            outcome = execute_grasp(
                robot,
                world,
                pose_from_position_quaternion(grasp_pose[:3], grasp_pose[3:]),
                width,
                self.grasp_config,
            )
            success, info["failure_reason"] = outcome.success, outcome.reason
            if outcome.success:
                info["grasped_object"] = world.objects[outcome.object_index].mesh.name
                world.remove_object(outcome.object_index)
                self._counts["successes"] += 1
                self._counts["objects_removed"] += 1
        timing["grasp_s"] = time.perf_counter() - t0
        t1 = time.perf_counter()
        self._return_home()
        settle(world, robot.hold_step)
        world.remove_objects_outside(self.workspace)
        timing["settle_s"] = time.perf_counter() - t1

        self._consecutive_failures = 0 if success else self._consecutive_failures + 1
        terminated = (not world.present.any()) or (
            self._consecutive_failures >= self.max_consecutive_failures
        )
        info["outcome"] = "success" if success else "failure"
        obs = _copy_obs(self._obs)
        if not terminated:
            t2 = time.perf_counter()
            obs, capture_info = self._capture()
            info.update(capture_info)
            timing["capture_s"] = time.perf_counter() - t2
        else:
            info.update(self._round_info())
        info["timing"] = timing
        return obs, float(success), terminated, False, info

    def render(self) -> np.ndarray | None:
        """An overview image of the whole scene and robot (for videos), (480, 640, 3) uint8."""
        if self.render_mode != "rgb_array" or self._world is None:
            return None
        if self._overview is None:
            self._overview = mujoco.Renderer(self._world.model, 480, 640)
        options = mujoco.MjvOption()
        options.geomgroup[:] = 0
        options.geomgroup[:3] = 1
        self._overview.update_scene(self._world.data, OVERVIEW_CAMERA, options)
        return self._overview.render().copy()

    def close(self) -> None:
        # Let go of the renderers before closing them: a close interrupted part-way (a SIGTERM
        # inside eglDestroyContext) must not leave a half-freed context for the next close.
        renderers = (self._views, self._overview)
        self._views = self._overview = None
        for r in renderers:
            if r is not None:
                r.close()

    # -- extras for evaluation and data generation -------------------------------------------

    def render_views(
        self, cam2world_cv: np.ndarray, sensor_depth: bool = False
    ) -> dict[str, np.ndarray]:
        """Render the current scene from (N, 4, 4) OpenCV camera-to-world poses without moving
        the robot: `rgb`, `gt_depth`, `gt_segmentation` (and `sensor_depth`), stacked (N, ...).

        Ground truth for evaluation and for training data; a policy must not use it.
        """
        if self._world is None:
            raise RuntimeError("call reset() before render_views()")
        poses = np.asarray(cam2world_cv, dtype=float).reshape(-1, 4, 4)
        views = [self._render_view(T, sensor_depth) for T in poses]
        out = {
            "rgb": np.stack([v.rgb for v in views]),
            "gt_depth": np.stack([v.gt_depth for v in views]),
            "gt_segmentation": np.stack([v.gt_segmentation for v in views]),
        }
        if sensor_depth:
            out["sensor_depth"] = np.stack([self._sensor_depth(v) for v in views])
        return out

    @property
    def world(self) -> World:
        """The simulated world of the current round (ground truth; not for policies)."""
        if self._world is None:
            raise RuntimeError("call reset() first")
        return self._world

    # -- internals -------------------------------------------------------------------------------

    def _build_scene(self, rng: np.random.Generator) -> None:
        n_set = len(self.object_set)
        picks = rng.choice(n_set, size=self.num_objects, replace=self.num_objects > n_set)
        meshes = [self.object_set[int(i)] for i in picks]
        mats = assign_materials(self.materials, self.num_objects, rng)
        self.close()
        self._world = build_world(
            self.robot_kind,
            list(zip(meshes, mats, strict=True)),
            self.workspace,
            table_material(rng),
            self.intrinsics,
        )
        world = self._world
        if self.robot_kind == "panda":
            self._robot = ArmController(world.model, world.data, self._ik)
        else:
            home = np.eye(4)
            home[:3, :3] = np.diag([1.0, -1.0, -1.0])  # pointing down
            home[:3, 3] = self.workspace.table_center + [0.0, 0.0, 0.6]
            self._robot = FlyingHandController(world.model, world.data, home)
        self._robot.reset_home()
        self._views = ViewRenderer(
            world.model, self.intrinsics, world.geom_object_index, self.show_robot_in_views
        )
        self._transparent = np.array([o.material.is_transparent for o in world.objects])
        if self.scene == "pile":
            generate_pile(world, self.workspace, rng, self._robot.hold_step)
        else:
            generate_packed(world, self.workspace, rng, self._robot.hold_step)

    def _capture(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Fly the wrist camera along the trajectory and render each view."""
        traj: CameraTrajectory = make_trajectory(
            self.trajectory, self.workspace, self.num_views, self.trajectory_config, self.np_random
        )
        robot = self._robot
        views: list[RenderedView] = []
        poses = []
        for k, target in enumerate(traj.T_world_cam):
            moved = robot.move_camera_to(target)
            if not moved.ok:
                raise TrajectoryUnreachableError(
                    f"view {k} of trajectory {traj.name!r} (camera at "
                    f"{np.round(target[:3, 3], 3).tolist()} m) is outside the Panda's reach; "
                    "bring the views closer to the robot base or use robot='flying'"
                )
            T = robot.camera_pose()
            poses.append(T)
            views.append(self._render_view(T, self.sensor_depth))
        obs = {
            "rgb": np.stack([v.rgb for v in views]),
            "cam2world_cv": np.stack(poses),
            "intrinsic_cv": self.intrinsics.K,
        }
        if self.sensor_depth:
            obs["sensor_depth"] = np.stack([self._sensor_depth(v) for v in views])
        self._obs = _copy_obs(obs)
        info = {
            "gt_depth": np.stack([v.gt_depth for v in views]),
            "gt_segmentation": np.stack([v.gt_segmentation for v in views]),
            "trajectory": traj.name,
            "view_range_deg": traj.view_range_deg,
            "target_cam2world_cv": traj.T_world_cam,
        }
        info.update(self._round_info())
        return obs, info

    def _render_view(self, T_world_cam: np.ndarray, behind_transparent: bool) -> RenderedView:
        return self._views.render(self._world.data, T_world_cam, behind_transparent)

    def _sensor_depth(self, view: RenderedView) -> np.ndarray:
        seg = view.gt_segmentation
        transparent = np.zeros(seg.shape, dtype=bool)
        objects = seg > 0
        transparent[objects] = self._transparent[seg[objects] - 1]
        return simulate_sensor_depth(
            view.depth_behind_transparent,
            view.rgb,
            self.intrinsics.K,
            self.np_random,
            transparent_mask=transparent,
            config=self.sensor_config,
        )

    def _round_info(self) -> dict[str, Any]:
        world = self._world
        return {
            **self._counts,
            "objects_remaining": int(world.present.sum()),
            "gt_object_poses": np.stack([world.object_pose(i) for i in range(len(world.objects))]),
            "gt_object_present": world.present.copy(),
            "object_names": [o.mesh.name for o in world.objects],
            "object_materials": [o.material.kind for o in world.objects],
        }

    def _check_grasp(self, grasp_pose: np.ndarray, width: float) -> str:
        norm = float(np.linalg.norm(grasp_pose[3:]))
        if abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE:
            return f"quaternion norm {norm:.4f} is not 1: not a rotation"
        if not self.workspace.contains(grasp_pose[:3], margin=0.05):
            return f"position {np.round(grasp_pose[:3], 3).tolist()} m is outside the workspace"
        if not 0.0 <= width <= HAND.max_width:
            return f"width {width:.4f} m is outside [0, {HAND.max_width}]"
        return ""

    def _return_home(self) -> None:
        robot = self._robot
        robot.command_gripper(HAND.max_width)
        if isinstance(robot, ArmController):
            robot.move_joints(HOME_Q)
        else:
            robot.reset_home()


def _copy_obs(obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    return {k: v.copy() for k, v in obs.items()}


def _resolve_object_set(
    object_set: str | os.PathLike[str] | Sequence[ObjectMesh],
) -> list[ObjectMesh]:
    if isinstance(object_set, str) and object_set in ("train", "test"):
        return procedural_object_set(object_set)
    if isinstance(object_set, (str, os.PathLike)):
        return load_mesh_folder(Path(object_set))
    meshes = list(object_set)
    if not meshes or not all(isinstance(m, ObjectMesh) for m in meshes):
        raise ValueError("object_set must be 'train', 'test', a folder, or ObjectMesh instances")
    return meshes


NO_GRASP_ACTION = no_grasp_action()
"""The action by which a policy says it found no grasp (ends the round)."""
