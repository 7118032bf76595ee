"""The tabletop world and its clutter: composing the MuJoCo model, pile and packed scenes.

`build_world` composes a model from the robot (full Panda arm or flying hand), a textured
table, lights, cameras and the scene's objects, and returns a `World` that knows which bodies
are objects. Scenes follow the VGN / GraspNeRF protocol:

- pile: a box is put around the workspace centre, the objects are dropped one by one into it
  from about 0.2 m above the table in random orientations, each left to settle; then the box is
  removed and the pile settles;
- packed: objects stand upright at random non-overlapping positions and settle.

In both, objects that end outside the workspace are removed; both say which objects did not
make it into the scene and why (`NotPlaced`). A removed object is parked far below the floor
with its contacts off and its weight cancelled by an applied upward force equal to it
(`data.xfrc_applied`; `model.body_gravcomp` set after compiling does nothing in a model compiled
without gravity compensation), so it stays where it was parked, out of the simulation and of
every view, without recompiling the model.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from rgbgrasp_env.camera import CameraIntrinsics
from rgbgrasp_env.materials import Material, add_material
from rgbgrasp_env.objects import ObjectMesh, add_object_body
from rgbgrasp_env.rendering import GROUP_HELPER, GROUP_OPAQUE, VIEW_CAMERA
from rgbgrasp_env.robot import DEFAULT_FINGERS, FINGER_JOINTS, FLANGE_BODY, panda_spec
from rgbgrasp_task.workspace import Workspace

OVERVIEW_CAMERA = "overview"
PILE_BOX_INNER = 0.22
"""Inner edge of the box objects are dropped into for a pile (m)."""
PILE_DROP_HEIGHT = 0.20
"""Height above the table objects are dropped from (m)."""
_PARK_DEPTH = -10.0

NOT_PLACED_NO_ROOM = "no_free_place"
"""A packed-scene object that found no free spot in its draws."""
NOT_PLACED_LEFT = "left_workspace"
"""An object that ended outside the workspace when the new scene settled."""
NotPlaced = dict[int, str]
"""Objects of a generated scene that are not in it: index -> `NOT_PLACED_NO_ROOM` or
`NOT_PLACED_LEFT`."""


@dataclass(frozen=True)
class SceneObject:
    """An object of the scene: its mesh, its material and its body name in the model."""

    mesh: ObjectMesh
    material: Material
    body_name: str


class World:
    """A compiled model with its data and the bookkeeping of which bodies are scene objects."""

    def __init__(self, model: mujoco.MjModel, objects: Sequence[SceneObject]) -> None:
        self.model = model
        self.data = mujoco.MjData(model)
        self.objects = list(objects)
        self.body_ids = np.array([model.body(o.body_name).id for o in objects], dtype=int)
        joints = [model.body_jntadr[b] for b in self.body_ids]
        self._qpos = np.array([model.jnt_qposadr[j] for j in joints], dtype=int)
        self._dof = np.array([model.jnt_dofadr[j] for j in joints], dtype=int)
        self.geom_object_index = np.full(model.ngeom, -1, dtype=np.int32)
        for i, b in enumerate(self.body_ids):
            self.geom_object_index[model.geom_bodyid == b] = i
        self._contype = model.geom_contype.copy()
        self._conaffinity = model.geom_conaffinity.copy()
        self.present = np.ones(len(objects), dtype=bool)
        """Which objects are still in the scene (not removed)."""
        self.pile_walls = np.array(
            [g for g in range(model.ngeom) if model.geom(g).name.startswith("pile_wall")], int
        )
        self.set_pile_walls(False)

    # -- object state ----------------------------------------------------------------------

    def object_pose(self, i: int) -> np.ndarray:
        """4x4 world pose of object i's body frame."""
        T = np.eye(4)
        T[:3, :3] = self.data.xmat[self.body_ids[i]].reshape(3, 3)
        T[:3, 3] = self.data.xpos[self.body_ids[i]]
        return T

    def set_object_pose(self, i: int, pos: np.ndarray, quat_wxyz: np.ndarray) -> None:
        a, d = self._qpos[i], self._dof[i]
        self.data.qpos[a : a + 3] = pos
        self.data.qpos[a + 3 : a + 7] = quat_wxyz
        self.data.qvel[d : d + 6] = 0.0

    def object_speeds(self) -> np.ndarray:
        """(N, 2) linear (m/s) and angular (rad/s) speed of each present object."""
        out = np.zeros((len(self.objects), 2))
        for i in np.flatnonzero(self.present):
            v = self.data.qvel[self._dof[i] : self._dof[i] + 6]
            out[i] = np.linalg.norm(v[:3]), np.linalg.norm(v[3:])
        return out

    def park_position(self, i: int) -> np.ndarray:
        """Where object i's body frame is parked while it is out of the scene (below the floor,
        3 m apart from the other parked objects)."""
        return np.array([0.0, 3.0 * i, _PARK_DEPTH])

    def remove_object(self, i: int) -> None:
        """Take object i out of the scene: no contacts, at rest below the floor, its weight
        cancelled by an applied force so that it stays there."""
        self.present[i] = False
        self._set_object_collisions(i, enabled=False)
        body = self.body_ids[i]
        weight = -self.model.body_mass[body] * self.model.opt.gravity  # (3,) N, upward
        self.data.xfrc_applied[body] = [*weight, 0.0, 0.0, 0.0]  # at the centre of mass
        self.set_object_pose(i, self.park_position(i), [1.0, 0, 0, 0])

    def restore_object(self, i: int, pos: np.ndarray, quat_wxyz: np.ndarray) -> None:
        """Put a removed object back in the scene at a pose."""
        self.present[i] = True
        self._set_object_collisions(i, enabled=True)
        self.data.xfrc_applied[self.body_ids[i]] = 0.0
        self.set_object_pose(i, pos, quat_wxyz)

    def _set_object_collisions(self, i: int, enabled: bool) -> None:
        geoms = np.flatnonzero(self.geom_object_index == i)
        self.model.geom_contype[geoms] = self._contype[geoms] if enabled else 0
        self.model.geom_conaffinity[geoms] = self._conaffinity[geoms] if enabled else 0

    def set_pile_walls(self, enabled: bool) -> None:
        w = self.pile_walls
        self.model.geom_contype[w] = self._contype[w] if enabled else 0
        self.model.geom_conaffinity[w] = self._conaffinity[w] if enabled else 0

    def objects_in_workspace(self, workspace: Workspace) -> np.ndarray:
        """Mask of the present objects whose body origin lies in the workspace (2 cm margin)."""
        inside = np.zeros(len(self.objects), dtype=bool)
        for i in np.flatnonzero(self.present):
            inside[i] = workspace.contains(self.data.xpos[self.body_ids[i]], margin=0.02)
        return inside

    def remove_objects_outside(self, workspace: Workspace) -> list[int]:
        """Remove present objects that left the workspace; returns their indices."""
        gone = np.flatnonzero(self.present & ~self.objects_in_workspace(workspace))
        for i in gone:
            self.remove_object(int(i))
        return [int(i) for i in gone]


@dataclass(frozen=True)
class WorldConfig:
    """Simulation settings of the world."""

    timestep: float = 0.002
    """Physics step (s)."""
    max_render_size: tuple[int, int] = (720, 1280)
    """Largest (height, width) any camera of the model may render at."""


def build_world(
    robot: str,
    objects: Sequence[tuple[ObjectMesh, Material]],
    workspace: Workspace,
    table: Material,
    intrinsics: CameraIntrinsics,
    config: WorldConfig = WorldConfig(),
    fingers: str = DEFAULT_FINGERS,
) -> World:
    """Compose and compile the world: robot ('panda' or 'flying') with its fingers
    (`rgbgrasp_env.robot.FINGER_MODELS`), table, objects, cameras."""
    if robot == "panda":
        spec = panda_spec(with_actuators=True, fingers=fingers)
    elif robot == "flying":
        spec = _flying_hand_spec(fingers)
    else:
        raise ValueError(f"unknown robot {robot!r}: use 'panda' or 'flying'")
    spec.modelname = "rgbgrasp_world"
    spec.option.timestep = config.timestep
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.impratio = 10.0
    height, width = config.max_render_size
    spec.visual.global_.offheight = max(height, intrinsics.height)
    spec.visual.global_.offwidth = max(width, intrinsics.width)
    spec.visual.quality.shadowsize = 0
    spec.visual.headlight.ambient = [0.25, 0.25, 0.25]
    spec.visual.headlight.diffuse = [0.35, 0.35, 0.35]
    spec.visual.headlight.specular = [0.1, 0.1, 0.1]
    spec.stat.extent = 1.0
    spec.visual.map.znear = 0.01
    spec.visual.map.zfar = 20.0
    _add_table_and_lights(spec, workspace, table)
    _add_cameras(spec, workspace, intrinsics)
    _add_pile_box(spec, workspace)
    scene_objects = []
    for i, (mesh, material) in enumerate(objects):
        name = f"object_{i}"
        add_object_body(spec, name, mesh, material, pos=[0.0, 3.0 * i, _PARK_DEPTH])
        scene_objects.append(SceneObject(mesh, material, name))
    model = spec.compile()
    for light in range(model.nlight):
        model.light_castshadow[light] = 0
    world = World(model, scene_objects)
    for i in range(len(scene_objects)):
        world.remove_object(i)
    mujoco.mj_forward(model, world.data)
    return world


def _flying_hand_spec(fingers: str) -> mujoco.MjSpec:
    """A free-floating Panda hand: link7 and its fingers, attached from the Panda model (with
    `fingers`) to a body with a free joint that the controller drives."""
    spec = mujoco.MjSpec()
    spec.nuser_actuator = 5  # as the Franka model declares, so attaching it raises no conflict
    mount = spec.worldbody.add_body(name="flying_mount", pos=[0.4, 0.0, 1.0])
    mount.add_freejoint(name="flying_mount_joint")
    mount.add_geom(
        type=mujoco.mjtGeom.mjGEOM_SPHERE,
        size=[0.01],
        contype=0,
        conaffinity=0,
        mass=1.0,
        group=GROUP_HELPER,
    )
    panda = panda_spec(with_actuators=False, fingers=fingers)
    mount.add_frame().attach_body(panda.body(FLANGE_BODY), "hand/", "")
    # The attached link keeps its joint 7; hold it at zero so the hand is rigid on its mount.
    spec.add_equality(
        type=mujoco.mjtEq.mjEQ_JOINT, name1="hand/robot:panda0_joint7", data=np.zeros(12)
    )
    for joint in FINGER_JOINTS:
        # The same finger actuators as the arm model's actuator.xml.
        spec.add_actuator(
            name=f"hand/{joint}_position",
            target=f"hand/{joint}",
            trntype=mujoco.mjtTrn.mjTRN_JOINT,
            gaintype=mujoco.mjtGain.mjGAIN_FIXED,
            biastype=mujoco.mjtBias.mjBIAS_AFFINE,
            gainprm=[500.0] + [0] * 9,
            biasprm=[0.0, -500.0] + [0] * 8,
            ctrllimited=1,
            ctrlrange=[0.0, 0.04],
            forcelimited=1,
            forcerange=[-70.0, 70.0],
        )
    return spec


def _add_table_and_lights(spec: mujoco.MjSpec, workspace: Workspace, table: Material) -> None:
    add_material(spec, "table_material", table)
    cx, cy = workspace.table_center[:2]
    spec.worldbody.add_geom(
        name="table",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[0.75, 0.75, 0.025],
        pos=[cx, cy, workspace.lower[2] - 0.025],
        material="table_material",
        group=GROUP_OPAQUE,
        friction=[1.0, 0.005, 0.0001],
    )
    spec.add_material(name="floor_material", rgba=[0.35, 0.35, 0.38, 1.0], specular=0.0)
    spec.worldbody.add_geom(
        name="floor",
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[5.0, 5.0, 0.1],
        pos=[0.0, 0.0, -0.75],
        material="floor_material",
        group=GROUP_OPAQUE,
    )
    # Bright specular terms, so that glossy objects show the saturated highlights that punch
    # holes in a depth sensor (MuJoCo's default of 0.3 barely saturates).
    for pos, diffuse, specular in (
        ([cx, cy, 1.5], 0.45, 0.8),
        ([cx + 0.8, cy + 0.8, 1.2], 0.25, 0.6),
        ([cx - 0.6, cy - 0.8, 1.2], 0.25, 0.6),
    ):
        direction = np.array([cx, cy, 0.0]) - np.array(pos)
        spec.worldbody.add_light(
            pos=pos,
            dir=direction / np.linalg.norm(direction),
            diffuse=[diffuse] * 3,
            specular=[specular] * 3,
            castshadow=False,
        )


def _add_cameras(spec: mujoco.MjSpec, workspace: Workspace, intrinsics: CameraIntrinsics) -> None:
    spec.worldbody.add_camera(name=VIEW_CAMERA, pos=[0, 0, 1], fovy=intrinsics.fovy_deg)
    cx, cy = workspace.table_center[:2]
    eye = np.array([cx + 0.9, cy - 0.9, 0.8])
    forward = np.array([cx, cy, 0.1]) - eye
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, [0, 0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    spec.worldbody.add_camera(
        name=OVERVIEW_CAMERA, pos=eye, xyaxes=np.concatenate([right, up]), fovy=50.0
    )


def _add_pile_box(spec: mujoco.MjSpec, workspace: Workspace) -> None:
    """Four walls around the workspace centre, used only while a pile is being dropped."""
    cx, cy = workspace.table_center[:2]
    half, thick, height = PILE_BOX_INNER / 2, 0.01, 0.15
    for k, (dx, dy, sx, sy) in enumerate(
        (
            (half + thick, 0, thick, half + 2 * thick),
            (-half - thick, 0, thick, half + 2 * thick),
            (0, half + thick, half + 2 * thick, thick),
            (0, -half - thick, half + 2 * thick, thick),
        )
    ):
        spec.worldbody.add_geom(
            name=f"pile_wall_{k}",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[sx, sy, height / 2],
            pos=[cx + dx, cy + dy, workspace.lower[2] + height / 2],
            group=GROUP_HELPER,
            rgba=[0.5, 0.5, 0.5, 0.3],
        )


# -- scene generation ------------------------------------------------------------------------


@dataclass(frozen=True)
class SettleConfig:
    """When a scene counts as settled."""

    linear_speed: float = 0.005
    """Largest object speed (m/s) of a still scene."""
    angular_speed: float = 0.05
    """Largest object angular speed (rad/s) of a still scene."""
    max_time: float = 4.0
    """Longest simulated time spent settling (s)."""
    check_every: int = 25
    """Physics steps between checks."""


def settle(world: World, hold_step, config: SettleConfig = SettleConfig()) -> float:
    """Simulate until every present object is still; returns the simulated seconds.

    `hold_step` advances the simulation by one step with the robot held where it is.
    """
    dt = world.model.opt.timestep
    t = 0.0
    while t < config.max_time:
        for _ in range(config.check_every):
            hold_step()
        t += config.check_every * dt
        speeds = world.object_speeds()
        if (speeds[:, 0].max(initial=0) < config.linear_speed) and (
            speeds[:, 1].max(initial=0) < config.angular_speed
        ):
            break
    return t


def random_quaternion(rng: np.random.Generator) -> np.ndarray:
    """A uniformly random unit quaternion (w, x, y, z)."""
    q = rng.normal(size=4)
    return q / np.linalg.norm(q)


def yaw_quaternion(yaw: float) -> np.ndarray:
    return np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])


def generate_pile(
    world: World, workspace: Workspace, rng: np.random.Generator, hold_step
) -> NotPlaced:
    """Drop every object into the pile box one by one, remove the box, settle; returns the
    objects that rolled out of the workspace (removed)."""
    world.set_pile_walls(True)
    cx, cy = workspace.table_center[:2]
    for i, obj in enumerate(world.objects):
        reach = PILE_BOX_INNER / 2 - 0.5 * _footprint(obj.mesh)
        xy = np.array([cx, cy]) + rng.uniform(-1, 1, size=2) * max(reach, 0.0)
        z = workspace.lower[2] + PILE_DROP_HEIGHT + 0.5 * float(obj.mesh.visual.extents.max())
        world.restore_object(i, [xy[0], xy[1], z], random_quaternion(rng))
        settle(world, hold_step, SettleConfig(max_time=1.0))
    world.set_pile_walls(False)
    settle(world, hold_step)
    return dict.fromkeys(world.remove_objects_outside(workspace), NOT_PLACED_LEFT)


def generate_packed(
    world: World, workspace: Workspace, rng: np.random.Generator, hold_step, tries: int = 50
) -> NotPlaced:
    """Stand objects upright at random non-overlapping positions, settle; returns the objects
    that are not in the scene.

    An object that finds no free place in `tries` draws stays out of the scene.
    """
    placed: list[tuple[np.ndarray, float]] = []
    lo = np.asarray(workspace.lower[:2], dtype=float)
    hi = workspace.upper[:2]
    for i, obj in enumerate(world.objects):
        radius = 0.5 * float(np.linalg.norm(obj.mesh.visual.extents[:2]))
        for _ in range(tries):
            xy = rng.uniform(lo + radius, hi - radius) if np.all(hi - lo > 2 * radius) else None
            if xy is None:
                break
            if all(np.linalg.norm(xy - p) > radius + r + 0.005 for p, r in placed):
                placed.append((xy, radius))
                z = workspace.lower[2] + 0.002
                world.restore_object(
                    i, [xy[0], xy[1], z], yaw_quaternion(rng.uniform(0, 2 * np.pi))
                )
                break
    not_placed = dict.fromkeys(np.flatnonzero(~world.present).tolist(), NOT_PLACED_NO_ROOM)
    mujoco.mj_forward(world.model, world.data)
    settle(world, hold_step)
    return not_placed | dict.fromkeys(world.remove_objects_outside(workspace), NOT_PLACED_LEFT)


def _footprint(mesh: ObjectMesh) -> float:
    return float(np.linalg.norm(mesh.visual.extents[:2]))
