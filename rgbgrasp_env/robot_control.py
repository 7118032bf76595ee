"""Moving the simulated robot: the full Panda arm or a flying Panda hand, and its gripper.

Both robots are driven kinematically, as a stiff position controller behaves: at every physics
step the arm joints (or the flying hand's free joint) get the velocity that reaches the next
point of the planned path within the step and are then put exactly on it. Their weight is
compensated and their reflected inertia made large, so contacts barely deflect them, while the
fingers and the objects are simulated dynamically: contacts push objects, and friction at the
finger pads carries a held object, which needs the solver to see the hand's true velocity
(a teleported mocap body has none, and drops what it holds). Paths respect the joint
limits (IK solutions are clipped to them and joint-space interpolation stays inside the box
they form) and joint speeds; a pose the arm cannot reach is reported, never teleported to.

A capture is planned before the robot moves (`plan_camera_views`): for every view, whether it is
reachable and whether the robot stays `CaptureObstacles.clearance` away from the clutter and
the table at the view and along the path to it, so a trajectory that would push objects is
refused before anything moves (`ViewPlan.problem`).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from rgbgrasp_env.robot import (
    ARM_JOINTS,
    CAMERA_SITE,
    FINGER_BODIES,
    FINGER_JOINTS,
    FLANGE_BODY,
    HOME_Q,
    TCP_SITE,
    PandaIK,
)
from rgbgrasp_env.rotations import mat_to_quat


def _roll(deg: float) -> np.ndarray:
    T = np.eye(4)
    c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    T[:2, :2] = [[c, -s], [s, c]]
    return T


CAMERA_ROLLS = tuple(_roll(d) for d in (0.0, 90.0, -90.0, 180.0))


@dataclass(frozen=True)
class MotionLimits:
    """Speeds of planned motions."""

    joint_speed: float = 1.5
    """Largest joint speed of joint-space moves (rad/s)."""
    tcp_speed: float = 0.10
    """Speed of straight-line TCP moves: approach and lift (m/s)."""
    cartesian_step: float = 0.005
    """Spacing of IK waypoints along straight-line moves (m)."""
    flying_speed: float = 0.5
    """Speed of the flying hand between poses (m/s)."""


@dataclass(frozen=True)
class MoveResult:
    ok: bool
    reason: str = ""
    """Why a move failed: 'unreachable' (no IK solution within tolerance) or 'contact'."""


@dataclass(frozen=True)
class CaptureObstacles:
    """What the robot must keep clear of while it captures views (world frame, metres)."""

    clearance: float
    """Smallest distance allowed between the robot and the obstacles."""
    object_geoms: np.ndarray
    """(G,) ids of the collision geoms of the objects on the table."""
    geom_labels: dict[int, str]
    """What a message calls the object of each of those geoms."""
    object_boxes: Sequence[tuple[str, np.ndarray, np.ndarray]]
    """(label, `T_world_obj` (4, 4), bounds (2, 3) in the object frame) of every object on the
    table: the camera, which has no geometry in the model, must stay this far from them."""
    table_geom: int
    """Id of the table top's geom; the moving robot bodies must stay this far above it."""
    table_z: float
    """Height of the table top."""


@dataclass(frozen=True)
class ViewPlan:
    """How the robot reaches one view of a capture, planned before it moves."""

    T_world_cam: np.ndarray
    """(4, 4) the camera pose asked for (OpenCV)."""
    q: np.ndarray | None = None
    """(7,) arm joints that put the camera there (the full arm; None for the flying hand or
    when unreachable)."""
    problem: str = ""
    """Why the view must not be flown ('' when it may)."""
    unreachable: bool = False
    """Whether the problem is that no arm configuration reaches the view."""


def pose_from_xpos(pos: np.ndarray, xmat: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = np.asarray(xmat).reshape(3, 3)
    T[:3, 3] = pos
    return T


def _ik_error(result) -> float:
    return result.position_error + result.orientation_error


def _mm(metres: float) -> str:
    return f"{metres * 1e3:.1f} mm"


class RobotController(ABC):
    """Common gripper, contact and pose queries; subclasses say how the hand is moved."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, prefix: str = "") -> None:
        self.model, self.data = model, data
        self.limits = MotionLimits()
        self._tcp = model.site(prefix + TCP_SITE).id
        self._camera = model.site(prefix + CAMERA_SITE).id
        finger_joints = [model.joint(prefix + j) for j in FINGER_JOINTS]
        self._finger_qpos = [j.qposadr[0] for j in finger_joints]
        self.max_width = float(sum(j.range[1] for j in finger_joints))
        """The widest opening between the finger pads (m): the sum of the finger joints' upper
        limits, since the pads meet at joint 0 (0.08 m with either finger model)."""
        finger_joint_ids = {j.id for j in finger_joints}
        self._finger_act = [
            a for a in range(model.nu) if model.actuator_trnid[a, 0] in finger_joint_ids
        ]
        self._finger_bodies = {model.body(prefix + b).id for b in FINGER_BODIES}
        flange = model.body(prefix + FLANGE_BODY).id
        self._hand_bodies = self._finger_bodies | {flange}
        self._collision_geoms = np.zeros(0, dtype=int)
        """Geoms of the moving robot bodies that can touch objects (set by the subclasses)."""

    def _set_collision_geoms(self, bodies: Sequence[int]) -> None:
        m = self.model
        moving = [b for b in bodies if m.body_weldid[b] != 0]  # not welded to the world
        can_touch = (m.geom_contype != 0) | (m.geom_conaffinity != 0)
        self._collision_geoms = np.flatnonzero(np.isin(m.geom_bodyid, moving) & can_touch)

    # -- queries -------------------------------------------------------------------------------

    def tcp_pose(self) -> np.ndarray:
        return pose_from_xpos(self.data.site_xpos[self._tcp], self.data.site_xmat[self._tcp])

    def camera_pose(self) -> np.ndarray:
        """`T_world_cam` of the wrist camera (OpenCV), from the robot's current kinematics."""
        d = self.data
        return pose_from_xpos(d.site_xpos[self._camera], d.site_xmat[self._camera])

    def gripper_width(self) -> float:
        """Current opening between the finger pads (m)."""
        return float(sum(self.data.qpos[a] for a in self._finger_qpos))

    def hand_contact_pairs(self) -> list[tuple[Any, int, int]]:
        """(contact, hand geom id, other body id) of every contact MuJoCo reports between the
        hand or fingers and a body that is not the hand's, touching or only within a geom's
        contact margin (`contact.dist` > 0, where MuJoCo already pushes)."""
        d, m = self.data, self.model
        pairs = []
        for c in d.contact[: d.ncon]:
            b1, b2 = int(m.geom_bodyid[c.geom1]), int(m.geom_bodyid[c.geom2])
            if b1 in self._hand_bodies and b2 not in self._hand_bodies:
                pairs.append((c, int(c.geom1), b2))
            elif b2 in self._hand_bodies and b1 not in self._hand_bodies:
                pairs.append((c, int(c.geom2), b1))
        return pairs

    def hand_contacts(self) -> set[int]:
        """Ids of the bodies (objects, table, ...) touching the hand or fingers (not those only
        within the finger geoms' 1 mm contact margin)."""
        return {other for c, _, other in self.hand_contact_pairs() if c.dist <= 0}

    def finger_contacts(self) -> list[set[int]]:
        """For each finger, the ids of the bodies it touches."""
        d, m = self.data, self.model
        per_finger: dict[int, set[int]] = {b: set() for b in self._finger_bodies}
        for c in d.contact[: d.ncon]:
            b1, b2 = int(m.geom_bodyid[c.geom1]), int(m.geom_bodyid[c.geom2])
            if b1 in per_finger:
                per_finger[b1].add(b2)
            if b2 in per_finger:
                per_finger[b2].add(b1)
        return list(per_finger.values())

    def clearance_problem(self, obstacles: CaptureObstacles, check_camera: bool = True) -> str:
        """Why the robot, at the kinematics last computed in `data`, is too close to the
        obstacles ('' when it is not): a collision geom of a moving robot body within the
        clearance of an object's collision geometry or of the table top, or (`check_camera`)
        the camera within it of an object's bounding box or of the table top.

        Distances are exact (`mj_geomDistance`) for the pairs whose bounding spheres come
        within the clearance; the others are farther apart than that.
        """
        m, d, c = self.model, self.data, obstacles.clearance
        if check_camera:
            cam = d.site_xpos[self._camera]
            if cam[2] < obstacles.table_z + c:
                return f"the camera is {_mm(cam[2] - obstacles.table_z)} above the table top"
            for label, T, bounds in obstacles.object_boxes:
                local = T[:3, :3].T @ (cam - T[:3, 3])
                gap = float(np.linalg.norm(local - np.clip(local, bounds[0], bounds[1])))
                if gap < c:
                    where = "inside" if gap == 0 else f"{_mm(gap)} from"
                    return f"the camera is {where} the bounding box of {label}"
        robot = self._collision_geoms
        centre, radius = d.geom_xpos[robot], m.geom_rbound[robot]
        low = np.flatnonzero(centre[:, 2] - radius < obstacles.table_z + c)
        pairs = [(int(robot[r]), obstacles.table_geom) for r in low]
        objects = obstacles.object_geoms
        if len(objects):
            gaps = (
                np.linalg.norm(centre[:, None] - d.geom_xpos[objects][None], axis=-1)
                - radius[:, None]
                - m.geom_rbound[objects][None]
            )
            pairs += [(int(robot[r]), int(objects[o])) for r, o in np.argwhere(gaps < c)]
        for g_robot, g_other in pairs:
            dist = mujoco.mj_geomDistance(m, d, g_robot, g_other, c, None)
            if dist < c:
                what = obstacles.geom_labels.get(g_other, "the table top")
                body = m.body(m.geom_bodyid[g_robot]).name
                if dist <= 0:
                    return f"{body} touches {what}"
                return f"{body} comes {_mm(dist)} from {what}"
        return ""

    # -- gripper -------------------------------------------------------------------------------

    def command_gripper(self, width: float) -> None:
        """Set the finger position targets for an opening of `width` metres (0 closes)."""
        half = float(np.clip(width, 0.0, self.max_width)) / 2
        for a in self._finger_act:
            self.data.ctrl[a] = half

    def open_gripper_instantly(self, width: float) -> None:
        """Put the fingers at an opening without simulating (used only when the hand is in free
        space, before a move)."""
        self.command_gripper(width)
        half = float(np.clip(width, 0.0, self.max_width)) / 2
        for a in self._finger_qpos:
            self.data.qpos[a] = half
        mujoco.mj_forward(self.model, self.data)

    def hold(self, seconds: float) -> None:
        """Simulate with the hand held still (the fingers follow their commands)."""
        for _ in range(max(1, round(seconds / self.model.opt.timestep))):
            self.hold_step()

    @abstractmethod
    def hold_step(self) -> None:
        """Advance the simulation one step with the hand held where it is."""

    # -- motions (subclasses) ------------------------------------------------------------------

    @abstractmethod
    def reset_home(self) -> None:
        """Put the robot at its ready pose with the gripper open (no simulation)."""

    @abstractmethod
    def move_camera_to(self, T_world_cam: np.ndarray) -> MoveResult:
        """Move until the wrist camera is at a pose (OpenCV camera-to-world)."""

    @abstractmethod
    def plan_camera_views(
        self, T_world_cams: np.ndarray, obstacles: CaptureObstacles | None = None
    ) -> list[ViewPlan]:
        """Plan the moves to the (V, 4, 4) camera poses, in order, without moving: one
        `ViewPlan` per view, each naming its problem (unreachable, or too close to the
        `obstacles` at the view or on the way to it). The simulation is left as it was."""

    @abstractmethod
    def move_to_view(self, plan: ViewPlan) -> MoveResult:
        """Carry out one planned view move (the plans in the order they were made)."""

    @abstractmethod
    def move_tcp_to(self, T_world_tcp: np.ndarray) -> MoveResult:
        """Move (through free space) until the TCP is at a pose."""

    @abstractmethod
    def move_tcp_linear(self, T_world_tcp: np.ndarray, stop_on_contact: bool) -> MoveResult:
        """Move the TCP along a straight line to a pose, optionally stopping at the first
        contact of the hand with anything."""


ARM_REACH_BOUND_M = 1.0
"""No point of the Panda (hand and fingers included) lies farther than this from a joint axis
it moves about (its reach is 0.855 m), so a joint step of x rad moves no point more than x m."""

KINEMATIC_ARMATURE = 50.0
"""Reflected inertia (kg m^2 or kg) given to kinematically driven joints."""


def _make_kinematic(model: mujoco.MjModel, dofs: np.ndarray) -> None:
    """Give the driven joints a large armature and no damping. Gravity is left on: the driven
    joints' positions are written every physics step, and the fingers' weight (0.09 kg each in
    the model) is little against their actuator. (Setting `model.body_gravcomp` here, as
    earlier versions did, changed nothing: a model compiled without gravity compensation skips
    it.)"""
    model.dof_armature[dofs] = KINEMATIC_ARMATURE
    model.dof_damping[dofs] = 0.0


class ArmController(RobotController):
    """The full Panda: IK to joint targets, joint-space and straight-line paths."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, ik: PandaIK) -> None:
        super().__init__(model, data)
        self.ik = ik
        self._arm_qpos = np.array([model.joint(j).qposadr[0] for j in ARM_JOINTS])
        self._arm_dof = np.array([model.joint(j).dofadr[0] for j in ARM_JOINTS])
        arm_joint_ids = {model.joint(j).id for j in ARM_JOINTS}
        self._arm_act = [a for a in range(model.nu) if model.actuator_trnid[a, 0] in arm_joint_ids]
        robot_bodies = [b for b in range(model.nbody) if model.body(b).name.startswith("panda0_")]
        _make_kinematic(model, self._arm_dof)
        self._robot_bodies = np.array(robot_bodies)
        self._set_collision_geoms(robot_bodies)
        self.free_space_check_every = 3
        """Path points (physics steps) between collision checks of a free-space move."""

    @property
    def q(self) -> np.ndarray:
        return self.data.qpos[self._arm_qpos].copy()

    def reset_home(self) -> None:
        self.data.qpos[self._arm_qpos] = HOME_Q
        self.data.qvel[self._arm_dof] = 0.0
        self.open_gripper_instantly(self.max_width)

    def hold_step(self) -> None:
        self._step_to(self.q)

    def _step_to(self, q: np.ndarray) -> None:
        d = self.data
        d.qvel[self._arm_dof] = (q - d.qpos[self._arm_qpos]) / self.model.opt.timestep
        if self._arm_act:
            d.ctrl[self._arm_act] = q  # the model's position actuators then add no force
        mujoco.mj_step(self.model, d)
        d.qpos[self._arm_qpos] = q

    def _follow(self, path: np.ndarray, stop_on_contact: bool = False) -> MoveResult:
        """Drive the arm through (N, 7) joint targets, one per physics step."""
        for q in path:
            self._step_to(q)
            if stop_on_contact and self.hand_contacts():
                self.data.qvel[self._arm_dof] = 0.0
                return MoveResult(False, "contact")
        self.data.qvel[self._arm_dof] = 0.0
        mujoco.mj_forward(self.model, self.data)
        return MoveResult(True)

    def _joint_path(self, q_from: np.ndarray, q_to: np.ndarray) -> np.ndarray:
        dt = self.model.opt.timestep
        n = max(2, int(np.ceil(np.abs(q_to - q_from).max() / (self.limits.joint_speed * dt))))
        s = 0.5 - 0.5 * np.cos(np.linspace(0, np.pi, n + 1)[1:])  # smooth start and stop
        return q_from + s[:, None] * (q_to - q_from)

    def move_joints(self, q_target: np.ndarray) -> MoveResult:
        """A joint-space move through free space.

        The scene is settled and nothing but the robot moves, so when a collision check every
        `free_space_check_every` path points finds the robot touching nothing, the physics
        steps of the move would change nothing and are skipped; otherwise the move is
        simulated step by step and pushes whatever it meets.
        """
        path = self._joint_path(self.q, np.asarray(q_target))
        if self._path_is_free(path):
            self.data.qpos[self._arm_qpos] = path[-1]
            self.data.qvel[self._arm_dof] = 0.0
            mujoco.mj_forward(self.model, self.data)
            return MoveResult(True)
        return self._follow(path)

    def _path_is_free(self, path: np.ndarray) -> bool:
        m, d = self.model, self.data
        start = d.qpos[self._arm_qpos].copy()
        checks = np.unique(
            np.r_[np.arange(0, len(path), self.free_space_check_every), len(path) - 1]
        )
        free = True
        for k in checks:
            d.qpos[self._arm_qpos] = path[k]
            mujoco.mj_kinematics(m, d)
            mujoco.mj_collision(m, d)
            bodies = m.geom_bodyid[d.contact.geom[: d.ncon]] if d.ncon else np.zeros((0, 2), int)
            if np.isin(bodies, self._robot_bodies).any():
                free = False
                break
        d.qpos[self._arm_qpos] = start
        mujoco.mj_forward(m, d)
        return free

    def move_camera_to(self, T_world_cam: np.ndarray) -> MoveResult:
        """Aim the wrist camera; its roll about the optical axis is free (a view is a view),
        so rolls of 0, 90, -90 and 180 degrees are tried in turn."""
        for roll in CAMERA_ROLLS:
            sol = self.ik.solve(T_world_cam @ roll, CAMERA_SITE, q_seed=self.q)
            if sol.success:
                return self.move_joints(sol.q)
        return MoveResult(False, "unreachable")

    def plan_camera_views(
        self, T_world_cams: np.ndarray, obstacles: CaptureObstacles | None = None
    ) -> list[ViewPlan]:
        """IK for every view as `move_camera_to` would solve it (the same rolls, each seeded
        where the arm will stand after the previous move), and the joint path to it checked
        at its last point and at points close enough that no point of the robot moves more
        than the clearance between two checks (so no contact falls between them): every
        `free_space_check_every` physics steps or more often, from the path's largest joint
        step summed over the joints, times `ARM_REACH_BOUND_M`."""
        m, d = self.model, self.data
        start = d.qpos[self._arm_qpos].copy()
        q = start.copy()
        plans = []
        try:
            for T in np.asarray(T_world_cams, dtype=float):
                solution, closest = None, None
                for roll in CAMERA_ROLLS:
                    trial = self.ik.solve(T @ roll, CAMERA_SITE, q_seed=q)
                    if trial.success:
                        solution = trial
                        break
                    if closest is None or _ik_error(trial) < _ik_error(closest):
                        closest = trial
                if solution is None:
                    plans.append(
                        ViewPlan(
                            T,
                            problem="outside the Panda's reach: no arm configuration within the "
                            "joint limits puts the camera there (the closest is "
                            f"{closest.position_error * 1e3:.0f} mm and "
                            f"{np.degrees(closest.orientation_error):.0f} degrees off)",
                            unreachable=True,
                        )
                    )
                    continue
                path = self._joint_path(q, solution.q)
                problem = self._path_clearance(q, path, obstacles) if obstacles else ""
                plans.append(ViewPlan(T, solution.q, problem))
                q = path[-1]  # exactly where the move leaves the arm
        finally:
            d.qpos[self._arm_qpos] = start
            mujoco.mj_forward(m, d)
        return plans

    def _path_clearance(
        self, q_from: np.ndarray, path: np.ndarray, obstacles: CaptureObstacles
    ) -> str:
        m, d = self.model, self.data
        # rad per physics step, summed over the joints: a bound on how far any point turns
        step = float(np.abs(np.diff(np.vstack([q_from, path]), axis=0)).sum(axis=1).max())
        every = self.free_space_check_every
        if step > 0:
            every = int(np.clip(obstacles.clearance // (step * ARM_REACH_BOUND_M), 1, every))
        checks = np.unique(np.r_[np.arange(0, len(path), every), len(path) - 1])
        for k in checks:
            d.qpos[self._arm_qpos] = path[k]
            mujoco.mj_kinematics(m, d)
            at_view = k == len(path) - 1
            problem = self.clearance_problem(obstacles, check_camera=at_view)
            if problem:
                where = "at the view" if at_view else "on the way to the view"
                return f"{where}, {problem} (capture clearance {_mm(obstacles.clearance)})"
        return ""

    def move_to_view(self, plan: ViewPlan) -> MoveResult:
        if plan.q is None:
            return MoveResult(False, "unreachable")
        return self.move_joints(plan.q)

    def move_tcp_to(self, T_world_tcp: np.ndarray) -> MoveResult:
        sol = self.ik.solve(T_world_tcp, TCP_SITE, q_seed=self.q)
        if not sol.success:
            return MoveResult(False, "unreachable")
        return self.move_joints(sol.q)

    def plan_tcp_linear(
        self, T_start: np.ndarray, T_goal: np.ndarray, q_start: np.ndarray
    ) -> np.ndarray | None:
        """Joint path (N, 7) moving the TCP in a straight line at `tcp_speed`, or None."""
        dist = float(np.linalg.norm(T_goal[:3, 3] - T_start[:3, 3]))
        n_way = max(1, int(np.ceil(dist / self.limits.cartesian_step)))
        waypoints = [q_start]
        for k in range(1, n_way + 1):
            T = T_goal.copy()
            T[:3, 3] = T_start[:3, 3] + (T_goal[:3, 3] - T_start[:3, 3]) * k / n_way
            sol = self.ik.solve(T, TCP_SITE, q_seed=waypoints[-1])
            if not sol.success or np.abs(sol.q - waypoints[-1]).max() > 0.3:
                return None  # unreachable, or a jump to another IK branch mid-line
            waypoints.append(sol.q)
        dt = self.model.opt.timestep
        steps_per_segment = max(1, int(np.ceil(dist / n_way / (self.limits.tcp_speed * dt))))
        s = np.linspace(0, 1, steps_per_segment + 1)[1:, None]
        segments = [a + s * (b - a) for a, b in zip(waypoints[:-1], waypoints[1:], strict=True)]
        return np.concatenate(segments)

    def move_tcp_linear(self, T_world_tcp: np.ndarray, stop_on_contact: bool) -> MoveResult:
        path = self.plan_tcp_linear(self.tcp_pose(), np.asarray(T_world_tcp), self.q)
        if path is None:
            return MoveResult(False, "unreachable")
        return self._follow(path, stop_on_contact)


class FlyingHandController(RobotController):
    """A Panda hand with no arm on a free joint (VGN's and GraspNeRF's simulated gripper)."""

    PREFIX = "hand/"
    MOUNT = "flying_mount"

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, home: np.ndarray) -> None:
        super().__init__(model, data, prefix=self.PREFIX)
        joint = model.body(self.MOUNT).jntadr[0]
        self._qpos = model.jnt_qposadr[joint]
        self._dof = model.jnt_dofadr[joint]
        hand_bodies = [b for b in range(model.nbody) if model.body(b).name.startswith(self.PREFIX)]
        _make_kinematic(model, np.arange(self._dof, self._dof + 6))
        self._set_collision_geoms([model.body(self.MOUNT).id, *hand_bodies])
        self._home = np.asarray(home)
        # Mount-to-TCP and mount-to-camera transforms are constant: read them once.
        self.place_mount(np.eye(4))
        self._T_tcp_mount = np.linalg.inv(self.tcp_pose())
        self._T_cam_mount = np.linalg.inv(self.camera_pose())

    def place_mount(self, T_world_mount: np.ndarray) -> None:
        """Put the hand's mount at a pose, at rest (the flying hand may jump: it has no arm)."""
        self.data.qpos[self._qpos : self._qpos + 3] = T_world_mount[:3, 3]
        rotation = T_world_mount[:3, :3]
        self.data.qpos[self._qpos + 3 : self._qpos + 7] = mat_to_quat(rotation)
        self.data.qvel[self._dof : self._dof + 6] = 0.0
        mujoco.mj_forward(self.model, self.data)

    def reset_home(self) -> None:
        self.place_mount(self._home @ self._T_tcp_mount)
        self.open_gripper_instantly(self.max_width)

    def hold_step(self) -> None:
        self._step_to(self.data.qpos[self._qpos : self._qpos + 7].copy())

    def _step_to(self, qpos7: np.ndarray) -> None:
        d = self.data
        d.qvel[self._dof : self._dof + 3] = (qpos7[:3] - d.qpos[self._qpos : self._qpos + 3]) / (
            self.model.opt.timestep
        )
        d.qvel[self._dof + 3 : self._dof + 6] = 0.0  # orientation is held during every motion
        mujoco.mj_step(self.model, d)
        d.qpos[self._qpos : self._qpos + 7] = qpos7

    def move_camera_to(self, T_world_cam: np.ndarray) -> MoveResult:
        self.place_mount(np.asarray(T_world_cam) @ self._T_cam_mount)
        return MoveResult(True)

    def plan_camera_views(
        self, T_world_cams: np.ndarray, obstacles: CaptureObstacles | None = None
    ) -> list[ViewPlan]:
        """Every view is reachable (the hand jumps to it); each is checked at the view only."""
        m, d = self.model, self.data
        start = d.qpos[self._qpos : self._qpos + 7].copy()
        c = obstacles.clearance if obstacles is not None else 0.0
        plans = []
        try:
            for T in np.asarray(T_world_cams, dtype=float):
                problem = ""
                if obstacles is not None:
                    mount = T @ self._T_cam_mount
                    d.qpos[self._qpos : self._qpos + 3] = mount[:3, 3]
                    d.qpos[self._qpos + 3 : self._qpos + 7] = mat_to_quat(mount[:3, :3])
                    mujoco.mj_kinematics(m, d)
                    problem = self.clearance_problem(obstacles)
                    if problem:
                        problem = f"at the view, {problem} (capture clearance {_mm(c)})"
                plans.append(ViewPlan(T, None, problem))
        finally:
            d.qpos[self._qpos : self._qpos + 7] = start
            mujoco.mj_forward(m, d)
        return plans

    def move_to_view(self, plan: ViewPlan) -> MoveResult:
        return self.move_camera_to(plan.T_world_cam)

    def move_tcp_to(self, T_world_tcp: np.ndarray) -> MoveResult:
        # As in VGN, the flying hand is put at the pose directly (it has no arm to plan for).
        self.place_mount(np.asarray(T_world_tcp) @ self._T_tcp_mount)
        return MoveResult(True)

    def move_tcp_linear(self, T_world_tcp: np.ndarray, stop_on_contact: bool) -> MoveResult:
        start = self.data.qpos[self._qpos : self._qpos + 7].copy()
        goal_mount = np.asarray(T_world_tcp) @ self._T_tcp_mount
        shift = goal_mount[:3, 3] - start[:3]
        n = max(
            2,
            int(np.ceil(np.linalg.norm(shift) / (self.limits.tcp_speed * self.model.opt.timestep))),
        )
        for k in range(1, n + 1):
            target = start.copy()
            target[:3] += shift * k / n
            self._step_to(target)
            if stop_on_contact and self.hand_contacts():
                self.data.qvel[self._dof : self._dof + 6] = 0.0
                return MoveResult(False, "contact")
        self.data.qvel[self._dof : self._dof + 6] = 0.0
        return MoveResult(True)
