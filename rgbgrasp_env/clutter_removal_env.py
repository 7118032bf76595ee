"""The clutter-removal environment: one episode is one round, one step is one grasp attempt."""

from __future__ import annotations

import os
import time
import warnings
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
from rgbgrasp_env.objects import (
    BUILT_IN_OBJECT_SETS,
    MESH_FIT_MODES,
    ObjectMesh,
    built_in_object_set,
    is_built_in_object_set,
    load_mesh_folder,
    mesh_files,
)
from rgbgrasp_env.rendering import ProcessLocalRenderer, RenderedView, ViewRenderer
from rgbgrasp_env.robot import DEFAULT_FINGERS, FINGER_MODELS, HOME_Q, PandaIK, finger_hand
from rgbgrasp_env.robot_control import (
    ArmController,
    CaptureObstacles,
    FlyingHandController,
    RobotController,
    ViewPlan,
)
from rgbgrasp_env.rotations import pose_matrix
from rgbgrasp_env.scene import (
    OVERVIEW_CAMERA,
    World,
    build_world,
    generate_packed,
    generate_pile,
    settle,
)
from rgbgrasp_env.scene_state import ObjectStateError, check_object_state, set_object_state
from rgbgrasp_env.trajectories import (
    CameraTrajectory,
    TrajectoryConfig,
    make_trajectory,
    prepare_trajectory,
)
from rgbgrasp_task.grasp import no_grasp_action, parse_action
from rgbgrasp_task.workspace import Workspace

SCENES = ("pile", "packed")
ROBOTS = ("panda", "flying")
QUATERNION_NORM_TOLERANCE = 1e-2
"""How far from 1 a grasp quaternion's norm may be before the action is not a rotation."""
CAPTURE_CLEARANCE_M = 0.02
"""Default of `capture_clearance`: how far the robot must stay from the clutter while capturing."""
CAPTURE_MOVE_TOLERANCE = (0.002, 2.0)
"""(metres, degrees): an object that moves more during a capture, or during a grasp attempt
(other than the lifted one), is reported as moved."""


class TrajectoryUnreachableError(RuntimeError):
    """Views of the camera trajectory that the robot must not fly to, all named in the message
    and in `problems` (view index -> why): outside the Panda's reach, or (the subclass
    `TrajectoryClearanceError`) too close to the clutter."""

    def __init__(self, message: str, problems: dict[int, str] | None = None) -> None:
        super().__init__(message)
        self.problems = dict(problems or {})
        """View index -> why it must not be flown."""


class TrajectoryClearanceError(TrajectoryUnreachableError):
    """Views of the camera trajectory (or the arm's path to them) that would bring the robot
    within `capture_clearance` of the objects or the table: flying them would push the clutter.
    Raised, like `TrajectoryUnreachableError`, before the robot moves."""


class ClutterRemovalEnv(gym.Env):
    """Clutter removal with a Franka Panda and a wrist RGB camera (RGBGrasp's setting).

    ## Description
    A Panda stands at a table with a 0.30 m workspace cube in front of it (`Workspace`) holding
    a pile or a packed arrangement of objects (procedural, or the user's meshes) whose
    materials are diffuse, specular, transparent or a mix. Before every grasp the arm moves its
    wrist camera along a trajectory and captures the views: the observation. The policy answers
    with one 6-DoF grasp; the arm executes it (VGN's protocol: pregrasp 5 cm back, approach,
    close, lift 10 cm) and a held object is removed. Episode = one clutter-removal round.

    A capture never moves the objects. The whole trajectory is planned before the robot moves
    (`RobotController.plan_camera_views`) and refused, with every bad view named (index and
    why) in the message and in the exception's `problems`, when a view is outside the Panda's
    reach (`TrajectoryUnreachableError`) or too close to the scene
    (`TrajectoryClearanceError`, a subclass): at the view, or along the arm's joint-space
    path to it (checked at points close enough that no part of the robot moves farther than
    the clearance between two of them), a collision geom of a moving robot body (arm links,
    hand, fingers) comes within `capture_clearance` (2 cm) of the collision geometry of an
    object on the table or of the table top; or, at the view, the camera itself, which has no
    geometry in the model, is within it of an object's bounding box or of the table top. The
    built-in trajectories with their default `TrajectoryConfig` (0.40-0.60 m above the table)
    are not refused. Objects are still watched: any that moves by more than
    `CAPTURE_MOVE_TOLERANCE` (2 mm or 2 degrees) during a capture is listed in
    `info["capture_moved_objects"]`.

    An object that leaves the workspace (2 cm margin) without being grasped, pushed by a grasp
    attempt or a capture or rolling away as the scene settles, is lost: it is removed from the
    scene, counted in `objects_lost` and not in `objects_removed` or `objects_remaining`. So
    `objects_at_start = objects_removed + objects_lost + objects_remaining` at every step, and
    the declutter rate, `objects_removed / objects_at_start`, counts only grasped objects.

    A scene holds `num_objects` objects or fewer: a pile loses those that roll out of the
    workspace after the drop box is lifted, and a packed scene drops those that find no free
    upright spot in 50 draws (they count in neither `objects_at_start` nor `objects_lost`;
    `info["objects_not_placed"]` names them and why, and the first such round of an env
    warns). With the built-in set and 5 objects, some rounds of either scene hold 4 (seeds 0,
    1 and 2 of the pile do): in a pile, an object rolls over the workspace edge when the box is
    lifted; in a packed scene, a wide object (a cup, a bowl, a box), usually the last drawn,
    finds no spot clear of the others in its 50 draws. This is kept as it is: any change that
    placed them would change the scenes of those seeds and so every published result.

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
    A malformed action (missing key, wrong shape, NaN or inf, `no_grasp` other than 0 or 1)
    raises `ValueError`. A
    well-formed action the robot must not execute (a quaternion whose norm is not within
    `QUATERNION_NORM_TOLERANCE` of 1, a position outside the workspace grown by 5 cm, a width
    outside [0, 0.08]) is a failed attempt with `info["failure_reason"] = "invalid_action"`
    and the problem in `info["invalid_action"]`, as a real robot's safety layer refuses it.

    ## Rewards
    1 for a successful grasp (an object still between the fingers after the lift), else 0.

    ## Episode End
    Terminated when the workspace is clear (no object left: grasped or lost, also when the
    step's capture lost the last ones), when the policy says `no_grasp`, or after
    `max_consecutive_failures` (2) failed attempts in a row; a round ends within
    2 x (number of objects) + 1 steps. Truncated when the capture after an attempt is refused
    (`TrajectoryUnreachableError`): the attempt left an object where the trajectory would
    bring the arm within `capture_clearance` of it, or a view is out of reach;
    `info["capture_refused"]` says which view and why (it is "" on every other step), and the
    round's counts stand. When the episode ends before the capture, the returned observation
    is the last captured one.

    ## Info
    - `gt_depth` (V, H, W) float32: ground-truth z-depth of each view (metres, 0 = nothing hit;
      transparent objects are solid); `gt_segmentation` (V, H, W) int32: 1 + index of the
      object seen, 0 elsewhere; `gt_object_poses` (N, 4, 4): world poses of all N objects of
      the scene, `gt_object_present` (N,) bool; `object_names`, `object_materials`;
    - `objects_requested` (`num_objects`), `objects_at_start` (placed), `objects_removed`
      (grasped), `objects_lost` (left the workspace ungrasped), `objects_remaining`,
      `attempts`, `successes`: the round's running counts; `objects_not_placed`: a list of
      {"name", "reason": "left_workspace" | "no_free_place"} for the requested objects the
      scene could not hold; `outcome` ("success" | "failure" | "no_grasp"),
      `failure_reason`, `grasped_object` of the last attempt; `timing` (seconds per stage);
    - `trajectory` (its label: the name, or "user-<hash>" for poses; see
      `rgbgrasp_env.trajectories.trajectory_label`), `view_range_deg` (the angle the views sweep
      about the scene), `target_cam2world_cv` (the poses asked for);
    - `capture_moved_objects`: the objects the last capture moved, a list of {"index",
      "name", "distance_m", "rotation_deg", "lost"} (empty when none did or no capture ran);
      `grasp_moved_objects` (from `step`): the same for the objects the grasp attempt moved,
      the lifted one left out, measured after the scene settled (empty for "no_grasp"): how
      much a failed grasp disturbs the clutter the next decision sees; `capture_refused`
      (from `step`): why the capture after the attempt was refused, which truncates the
      round ("" when it was not).
    Every array in `info` (and in the observation) is a fresh copy, never shared with the
    env, with another step's `info` or with the caller's trajectory array.

    ## Arguments
    - `scene`: "pile" or "packed"; `num_objects`: objects per scene (default 5);
    - `materials`: "diffuse" | "specular" | "transparent" | "mixed";
    - `trajectory`: "approach" (the paper's 90-degree descending arc), "approach-arc-<degrees>"
      (the same descent over another arc), "circular-<degrees>" (a view range in (0, 360] at a
      constant height; the paper's 90, 180, 270, 360), another
      name registered with `rgbgrasp_env.trajectories.register_trajectory`, a "module:attr"
      factory, a (V, 4, 4) array of camera-to-world poses (OpenCV) or the path of a `.npy`
      file holding one (read once, here); `num_views` (default 12; ignored for poses);
      `trajectory_config`: radius, heights and jitter of the built-in trajectories;
    - `image_size`: (height, width) in pixels (default (240, 320)); `hfov_deg`: horizontal
      field of view (default 65, a D415 colour stream at 4:3);
    - `robot`: "panda" (the full arm, IK with mink) or "flying" (a free Panda hand, as VGN and
      GraspNeRF simulate); `show_robot_in_views`: draw the robot in the wrist views;
    - `fingers`: "franka" (default: the real Franka Hand's fingers, 21 mm broad, tips 8.8 mm
      beyond the TCP, `rgbgrasp_task.hand.PANDA_HAND`) or "gymnasium-robotics" (the model's
      fingers as shipped, 1.75x longer and broader, `SIMULATED_PANDA_HAND`: what runs logged
      before this argument used); `env.unwrapped.hand` is the chosen hand's record, what a
      detector should plan with (`rgbgrasp_env.robot.FINGER_MODELS`);
    - `sensor_depth`: add simulated D415 depth to the observation; `sensor_config`;
    - `object_set`: "train" | "test" (the procedural splits), "low" (12 flat objects 5 to 20 mm
      tall: lids, coasters, dominoes), "test+low" (both; `rgbgrasp_env.objects.sets`), a
      folder of .obj/.stl meshes, or a sequence of `ObjectMesh`; `workspace`; `render_mode`:
      "rgb_array" (overview camera);
    - `mesh_fit`: how a folder's meshes are scaled: "longest" (default: the longest side
      becomes `mesh_fit_size`, default 6.5 cm, the 8 cm opening less 1.5 cm, so any shape,
      thin and flat ones included, can be grasped across any side and 5 fit a packed scene),
      "narrow" (the former rule: the narrower horizontal side becomes 5 cm, which blows a
      domino up to 20 x 5 x 40 cm) or "metres" (the file is in metres; kept as it is);
      `mesh_fit_size`: metres, None for the fit's default
      (`rgbgrasp_env.objects.DEFAULT_FIT_SIZE_M`);
    - `capture_clearance`: metres the robot keeps from the objects and the table while
      capturing (default 2 cm; see Description; 0 refuses only touching).

    ## Exceptions
    - `TrajectoryUnreachableError` (from `reset` and `step`, before the robot moves): views of
      the trajectory the Panda cannot reach; the message names every one (index, camera
      position, why) and `problems` maps view index -> why. `robot="flying"` reaches any pose.
    - `TrajectoryClearanceError`, its subclass: every bad view is only too close to the scene
      (see Description); a trajectory with both kinds of bad views raises the base class.
    - `rgbgrasp_env.rendering.ForkedGLContextError`: rendering in a process forked while a
      MuJoCo renderer that this package does not own held the parent's EGL display (instead
      of hanging). The env's own renderers are made per process and closed before every fork,
      so `gym.make_vec(..., vectorization_mode="async")` works after rendering in the parent.
    - `ValueError`: a malformed action (see Action Space) or a bad argument.

    ## Version History
    - v0: initial release. Later fixes keep the built-in scenes and observations of every seed
      byte-identical: captures are planned and refused when too close to the scene
      (`TrajectoryClearanceError`, `capture_clearance`) and report moved objects; objects that
      leave the workspace are counted as lost (`objects_lost`), also after a capture; every
      unreachable view is named; `objects_requested`, `objects_not_placed` and a warning when
      a scene holds fewer objects; info arrays are fresh copies; removed objects stay parked
      instead of falling forever; async vector envs no longer hang after the parent rendered;
      `no_grasp` other than 0 or 1 raises. User mesh folders are now scaled with
      `mesh_fit="longest"` (6.5 cm); pass `mesh_fit="narrow"` for the former scenes. v0 keeps
      the gymnasium-robotics model's 1.75x fingers (`fingers="gymnasium-robotics"`), so runs
      logged with it replay as they were.
    - v1: the Panda has the real Franka Hand's fingers (`fingers="franka"`, the default; the
      TCP is 9.6 mm nearer the flange, the wrist camera has not moved); the same scenes and
      views as v0 for every seed. `reset(options={"object_poses", "object_present"})` restores
      a logged scene state. The views (v0 and v1) no longer show the model's `end_effector`
      site, a 1 cm grey sphere near the TCP that MuJoCo drew into every view's RGB and depth;
      replays of logged actions are unaffected (the physics is the same).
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
        capture_clearance: float = CAPTURE_CLEARANCE_M,
        mesh_fit: str = "longest",
        mesh_fit_size: float | None = None,
        fingers: str = DEFAULT_FINGERS,
    ) -> None:
        # Fail early on a bad name or file; poses (a file read once) fix the number of views.
        trajectory, num_views = check_env_arguments(
            scene=scene,
            num_objects=num_objects,
            materials=materials,
            trajectory=trajectory,
            num_views=num_views,
            image_size=image_size,
            hfov_deg=hfov_deg,
            robot=robot,
            object_set=object_set,
            workspace=workspace,
            trajectory_config=trajectory_config,
            render_mode=render_mode,
            capture_clearance=capture_clearance,
            mesh_fit=mesh_fit,
            fingers=fingers,
        )
        if isinstance(trajectory, np.ndarray):
            trajectory = trajectory.copy()  # the caller's array may change later; ours must not
        self.scene, self.num_objects, self.materials = scene, num_objects, materials
        self.trajectory, self.num_views = trajectory, num_views
        self.robot_kind, self.sensor_depth = robot, sensor_depth
        self.workspace = workspace
        self.fingers = fingers
        self.hand = finger_hand(fingers)
        """The hand that executes the grasps (`rgbgrasp_task.hand.HandGeometry`) as the chosen
        `fingers` build it: what a detector should plan with."""
        self.trajectory_config, self.sensor_config = trajectory_config, sensor_config
        self.grasp_config = grasp_config
        self.show_robot_in_views = show_robot_in_views
        self.max_consecutive_failures = max_consecutive_failures
        self.render_mode = render_mode
        self.capture_clearance = float(capture_clearance)
        self.mesh_fit, self.mesh_fit_size = mesh_fit, mesh_fit_size
        height, width = image_size
        self.intrinsics = CameraIntrinsics.from_hfov(width, height, hfov_deg)
        self.object_set = _resolve_object_set(object_set, mesh_fit, mesh_fit_size)
        self._ik = PandaIK(fingers=fingers) if robot == "panda" else None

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
                "width": spaces.Box(0.0, self.hand.max_width, (1,), np.float64),
                "no_grasp": spaces.Discrete(2),
            }
        )
        self._world: World | None = None
        self._robot: RobotController | None = None
        self._views: ViewRenderer | None = None
        self._overview: ProcessLocalRenderer | None = None
        self._obs: dict[str, np.ndarray] | None = None
        self._not_placed: list[dict[str, Any]] = []
        self._warned_not_placed = False

    # -- Gymnasium API ---------------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """A new round in the seeded scene. `options={"object_poses": (N, 7), "object_present":
        (N,)}` (`rgbgrasp_env.scene_state`: position m + quaternion w-first, world frame; N =
        `num_objects`) then puts the scene's objects in that state, at rest, before the capture;
        the round's counts start there (`objects_at_start` = objects present). Bad options raise
        `rgbgrasp_env.scene_state.ObjectStateError` (a ValueError)."""
        state = None
        if options:
            unknown = set(options) - {"object_poses", "object_present"}
            if unknown or len(options) != 2:
                raise ObjectStateError(
                    "reset options restore a scene state and take exactly 'object_poses' and "
                    f"'object_present'; got {sorted(options)}"
                )
            state = check_object_state(
                options["object_poses"], options["object_present"], self.num_objects
            )
        super().reset(seed=seed)
        t0 = time.perf_counter()
        rng = self.np_random
        for _ in range(10):
            not_placed = self._build_scene(rng)
            if self._world.present.any():
                break
        else:
            raise RuntimeError("could not generate a scene with an object in the workspace")
        world = self._world
        if state is not None:
            set_object_state(world, *state)
            not_placed = {i: why for i, why in not_placed.items() if not world.present[i]}
        self._counts = {
            "objects_requested": self.num_objects,
            "objects_at_start": int(world.present.sum()),
            "objects_removed": 0,
            "objects_lost": 0,
            "attempts": 0,
            "successes": 0,
        }
        self._not_placed = [
            {"name": world.objects[i].mesh.name, "reason": why}
            for i, why in sorted(not_placed.items())
        ]
        if self._not_placed and not self._warned_not_placed:
            self._warned_not_placed = True
            warnings.warn(
                f"{self._counts['objects_at_start']} of {self.num_objects} requested objects "
                f"were placed in this {self.scene} scene (not placed: "
                + ", ".join(f"{d['name']}: {d['reason']}" for d in self._not_placed)
                + "); info['objects_at_start'] and info['objects_not_placed'] report it for "
                "every round, and this environment does not warn again",
                stacklevel=2,
            )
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
        info: dict[str, Any] = {
            "failure_reason": "",
            "grasped_object": None,
            "invalid_action": "",
            "capture_refused": "",
        }
        timing: dict[str, float] = {}
        if no_grasp:
            info["outcome"] = "no_grasp"
            info.update(self._round_info(), capture_moved_objects=[], grasp_moved_objects=[])
            info["timing"] = timing
            return _copy_obs(self._obs), 0.0, True, False, info

        self._counts["attempts"] += 1
        t0 = time.perf_counter()
        on_table = np.flatnonzero(world.present)
        poses_before = [world.object_pose(int(i)) for i in on_table]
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
                pose_matrix(grasp_pose[:3], grasp_pose[3:]),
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
        others = [k for k, i in enumerate(on_table) if world.present[i]]  # not the lifted one
        moved = self._moved_objects(on_table[others], [poses_before[k] for k in others])
        lost = world.remove_objects_outside(self.workspace)
        self._counts["objects_lost"] += len(lost)
        for entry in moved:
            entry["lost"] = entry["index"] in lost
        info["grasp_moved_objects"] = moved
        timing["settle_s"] = time.perf_counter() - t1

        self._consecutive_failures = 0 if success else self._consecutive_failures + 1
        terminated = (not world.present.any()) or (
            self._consecutive_failures >= self.max_consecutive_failures
        )
        info["outcome"] = "success" if success else "failure"
        obs = _copy_obs(self._obs)
        truncated = False
        if not terminated:
            t2 = time.perf_counter()
            try:
                obs, capture_info = self._capture()
            except TrajectoryUnreachableError as error:
                # The attempt left the clutter (or the arm) where the next views cannot be
                # flown without pushing it: the round stops here, its counts as they are.
                truncated, info["capture_refused"] = True, str(error)
                info.update(self._round_info(), capture_moved_objects=[])
            else:
                info.update(capture_info)
                terminated = not world.present.any()  # the capture lost the last object
            timing["capture_s"] = time.perf_counter() - t2
        else:
            info.update(self._round_info(), capture_moved_objects=[])
        info["timing"] = timing
        return obs, float(success), terminated, truncated, info

    def render(self) -> np.ndarray | None:
        """An overview image of the whole scene and robot (for videos), (480, 640, 3) uint8."""
        if self.render_mode != "rgb_array" or self._world is None:
            return None
        if self._overview is None:
            self._overview = ProcessLocalRenderer(self._world.model, 480, 640)
        options = mujoco.MjvOption()
        options.geomgroup[:] = 0
        options.geomgroup[:3] = 1
        overview = self._overview.get()
        overview.update_scene(self._world.data, OVERVIEW_CAMERA, options)
        return overview.render().copy()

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

    def _build_scene(self, rng: np.random.Generator) -> dict[int, str]:
        """A new world with the round's objects; returns those not in the scene and why."""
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
            fingers=self.fingers,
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
            return generate_pile(world, self.workspace, rng, self._robot.hold_step)
        return generate_packed(world, self.workspace, rng, self._robot.hold_step)

    def _capture(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """Plan the whole trajectory (refusing it before anything moves when a view is
        unreachable or too close to the clutter), fly the wrist camera along it, render each
        view; then report objects the capture moved and remove those it pushed out."""
        traj: CameraTrajectory = make_trajectory(
            self.trajectory, self.workspace, self.num_views, self.trajectory_config, self.np_random
        )
        robot, world = self._robot, self._world
        plans = robot.plan_camera_views(traj.T_world_cam, self._capture_obstacles())
        self._refuse_bad_views(traj, plans)
        on_table = np.flatnonzero(world.present)
        poses_before = [world.object_pose(i) for i in on_table]
        views: list[RenderedView] = []
        poses = []
        for k, plan in enumerate(plans):
            if not robot.move_to_view(plan).ok:
                raise TrajectoryUnreachableError(
                    f"view {k} of trajectory {traj.name!r} could not be reached", {k: "unreachable"}
                )
            T = robot.camera_pose()
            poses.append(T)
            views.append(self._render_view(T, self.sensor_depth))
        moved = self._moved_objects(on_table, poses_before)
        lost = world.remove_objects_outside(self.workspace)
        self._counts["objects_lost"] += len(lost)
        for entry in moved:
            entry["lost"] = entry["index"] in lost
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
            "target_cam2world_cv": np.array(traj.T_world_cam, dtype=np.float64, copy=True),
            "capture_moved_objects": moved,
        }
        info.update(self._round_info())
        return obs, info

    def _capture_obstacles(self) -> CaptureObstacles:
        """The objects on the table and the table top, for `capture_clearance`."""
        world = self._world
        m = world.model
        mujoco.mj_kinematics(m, world.data)  # the poses of the state the last step left
        can_touch = (m.geom_contype != 0) | (m.geom_conaffinity != 0)
        geoms: list[int] = []
        labels: dict[int, str] = {}
        boxes = []
        for i in np.flatnonzero(world.present):
            label = f"object {i} ({world.objects[i].mesh.name})"
            ids = np.flatnonzero((world.geom_object_index == i) & can_touch).tolist()
            geoms += ids
            labels.update(dict.fromkeys(ids, label))
            bounds = np.asarray(world.objects[i].mesh.visual.bounds, dtype=float)
            boxes.append((label, world.object_pose(i), bounds))
        return CaptureObstacles(
            clearance=self.capture_clearance,
            object_geoms=np.array(geoms, dtype=int),
            geom_labels=labels,
            object_boxes=boxes,
            table_geom=m.geom("table").id,
            table_z=float(self.workspace.lower[2]),
        )

    def _refuse_bad_views(self, traj: CameraTrajectory, plans: list[ViewPlan]) -> None:
        problems = {k: p.problem for k, p in enumerate(plans) if p.problem}
        if not problems:
            return
        unreachable = any(p.unreachable for p in plans)
        hints = []
        if unreachable:
            hints.append("bring the views closer to the robot base or use robot='flying'")
        if any(p.problem and not p.unreachable for p in plans):
            hints.append(
                f"keep the views and the arm {self.capture_clearance:g} m clear of the objects "
                "and the table (capture_clearance)"
            )
        views = "; ".join(
            f"view {k} (camera at {np.round(plans[k].T_world_cam[:3, 3], 3).tolist()} m): {why}"
            for k, why in problems.items()
        )
        error = TrajectoryUnreachableError if unreachable else TrajectoryClearanceError
        raise error(
            f"{len(problems)} of {len(plans)} views of trajectory {traj.name!r} cannot be "
            f"captured, and the robot has not moved: {views}. To fix: {'; '.join(hints)}",
            problems,
        )

    def _moved_objects(
        self, indices: np.ndarray, poses_before: list[np.ndarray]
    ) -> list[dict[str, Any]]:
        """The objects whose pose changed by more than `CAPTURE_MOVE_TOLERANCE`."""
        world = self._world
        tolerance_m, tolerance_deg = CAPTURE_MOVE_TOLERANCE
        moved = []
        for i, before in zip(indices, poses_before, strict=True):
            after = world.object_pose(int(i))
            distance = float(np.linalg.norm(after[:3, 3] - before[:3, 3]))
            cos = (np.trace(before[:3, :3].T @ after[:3, :3]) - 1.0) / 2.0
            angle = float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))
            if distance > tolerance_m or angle > tolerance_deg:
                moved.append(
                    {
                        "index": int(i),
                        "name": world.objects[int(i)].mesh.name,
                        "distance_m": distance,
                        "rotation_deg": angle,
                    }
                )
        return moved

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
            "objects_not_placed": [dict(d) for d in self._not_placed],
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
        if not 0.0 <= width <= self.hand.max_width:
            return f"width {width:.4f} m is outside [0, {self.hand.max_width}]"
        return ""

    def _return_home(self) -> None:
        robot = self._robot
        robot.command_gripper(self.hand.max_width)
        if isinstance(robot, ArmController):
            robot.move_joints(HOME_Q)
        else:
            robot.reset_home()


def check_env_arguments(
    *,
    scene: str = "pile",
    num_objects: int = 5,
    materials: str = "mixed",
    trajectory: str | np.ndarray = "approach",
    num_views: int = 12,
    image_size: tuple[int, int] = (240, 320),
    hfov_deg: float = 65.0,
    robot: str = "panda",
    object_set: str | os.PathLike[str] | Sequence[ObjectMesh] = "test",
    workspace: Workspace = Workspace(),
    trajectory_config: TrajectoryConfig = TrajectoryConfig(),
    render_mode: str | None = None,
    capture_clearance: float = CAPTURE_CLEARANCE_M,
    mesh_fit: str = "longest",
    fingers: str = DEFAULT_FINGERS,
) -> tuple[str | np.ndarray, int]:
    """Check `ClutterRemovalEnv`'s arguments without building anything (its constructor calls
    this first; `rgbgrasp_env.protocol.ProtocolConfig.check` calls it for every cell): a
    ValueError naming the first bad value, FileNotFoundError for a mesh folder that does not
    exist, `MeshLoadError` for a folder without mesh files (the meshes themselves are read by
    the constructor, as are the items of an `ObjectMesh` sequence). Returns
    `prepare_trajectory`'s (what to pass to `make_trajectory`, the number of views): a
    trajectory file is read here and its poses returned."""
    if scene not in SCENES:
        raise ValueError(f"unknown scene {scene!r}: use one of {SCENES}")
    if robot not in ROBOTS:
        raise ValueError(f"unknown robot {robot!r}: use one of {ROBOTS}")
    if materials not in MATERIAL_MODES:
        raise ValueError(f"unknown materials {materials!r}: use one of {MATERIAL_MODES}")
    if num_objects < 1:
        raise ValueError(f"num_objects must be at least 1, got {num_objects}")
    if render_mode not in (None, *ClutterRemovalEnv.metadata["render_modes"]):
        raise ValueError(f"unsupported render_mode {render_mode!r}")
    if not (np.isfinite(capture_clearance) and capture_clearance >= 0):
        raise ValueError(f"capture_clearance must be >= 0 metres, got {capture_clearance}")
    if mesh_fit not in MESH_FIT_MODES:
        raise ValueError(f"unknown mesh_fit {mesh_fit!r}: use one of {MESH_FIT_MODES}")
    if fingers not in FINGER_MODELS:
        raise ValueError(f"unknown fingers {fingers!r}: use one of {FINGER_MODELS}")
    height, width = image_size
    CameraIntrinsics.from_hfov(width, height, hfov_deg)  # raises for a bad size or field of view
    if isinstance(object_set, (str, os.PathLike)) and not is_built_in_object_set(object_set):
        if not Path(object_set).exists():
            sets = " | ".join(BUILT_IN_OBJECT_SETS)
            raise FileNotFoundError(
                f"mesh folder {object_set} does not exist (the built-in object sets: {sets})"
            )
        mesh_files(object_set)  # the folder and its file names; the meshes load later
    return prepare_trajectory(trajectory, workspace, num_views, trajectory_config)


def _copy_obs(obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    return {k: v.copy() for k, v in obs.items()}


def _resolve_object_set(
    object_set: str | os.PathLike[str] | Sequence[ObjectMesh],
    mesh_fit: str,
    mesh_fit_size: float | None,
) -> list[ObjectMesh]:
    if is_built_in_object_set(object_set):
        return built_in_object_set(object_set)
    if isinstance(object_set, (str, os.PathLike)):
        return load_mesh_folder(Path(object_set), target_size=mesh_fit_size, fit=mesh_fit)
    meshes = list(object_set)
    if not meshes or not all(isinstance(m, ObjectMesh) for m in meshes):
        raise ValueError(
            f"object_set must be one of {sorted(BUILT_IN_OBJECT_SETS)}, a folder, or ObjectMesh "
            "instances"
        )
    return meshes


NO_GRASP_ACTION = no_grasp_action()
"""The action by which a policy says it found no grasp (ends the round)."""
