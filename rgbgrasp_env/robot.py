"""The Franka Emika Panda: model composition, its fingers, the wrist camera, the TCP, and
inverse kinematics.

The arm and hand come from the Franka model that `gymnasium-robotics` ships (its
`kitchen_franka/franka_assets`, Apache-2.0, after Vikash Kumar's franka_sim). We compose it with
`mujoco.MjSpec` and add, on its last link, frames of our own: the TCP site and a wrist camera
placed like a RealSense D415 on a Franka hand. Nothing in the original files is edited; the
fingers are chosen at composition time (`FINGER_MODELS`):

- `"franka"` (the default): the real Franka Hand's fingers. The model scales its finger mesh
  1.75x along x (breadth) and z (length) and sizes its finger collision capsules for that; we
  set the mesh scale to 1 and replace the capsules by boxes fitted to the unscaled collision mesh
  (`finger_collision_boxes`), so the fingers are 21 mm broad and reach 53.9 mm from the finger
  body, as `rgbgrasp_task.hand.PANDA_HAND` says;
- `"gymnasium-robotics"`: the model as shipped, 1.75x fingers (`SIMULATED_PANDA_HAND`), which
  every run logged before the option existed used.

Frames (metres): the TCP frame has z along the approach direction (out of the palm, between the
fingers) and y along the finger closing direction; its origin lies between the finger pads,
`HandGeometry.tip_z` short of the fingertips, `HandGeometry.tcp_z_in_flange` along link7's z.
The wrist camera frame is OpenCV (x right, y down, z forward) with its optical axis parallel to
the TCP's z; it is fixed to the flange, so both finger models see the same views.
"""

from __future__ import annotations

import importlib.util
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import mink
import mujoco
import numpy as np
import trimesh

from rgbgrasp_env.rotations import mat_to_quat, quat_to_mat
from rgbgrasp_task.frames import gl_from_cv
from rgbgrasp_task.hand import PANDA_HAND, SIMULATED_PANDA_HAND, HandGeometry

ARM_JOINTS = tuple(f"robot:panda0_joint{i}" for i in range(1, 8))
FINGER_JOINTS = ("robot:panda0_finger_joint1", "robot:panda0_finger_joint2")
FINGER_ACTUATORS = ("r_gripper_finger_joint", "l_gripper_finger_joint")
FLANGE_BODY = "panda0_link7"
FINGER_BODIES = ("panda0_leftfinger", "panda0_rightfinger")
TCP_SITE = "tcp"
CAMERA_NAME = "wrist_camera"
CAMERA_SITE = "wrist_camera_cv"
"""A site at the wrist camera's pose with OpenCV axes, the frame IK aims."""

FINGER_MODELS = ("franka", "gymnasium-robotics")
"""The fingers the Panda can be built with: the real Franka Hand's, or gymnasium-robotics' 1.75x
ones (the model as shipped)."""
DEFAULT_FINGERS = "franka"
FINGER_HANDS: dict[str, HandGeometry] = {
    "franka": PANDA_HAND,
    "gymnasium-robotics": SIMULATED_PANDA_HAND,
}
"""The hand record each finger model builds (what grasp planners must use with it)."""

FLANGE_Z_IN_LINK7 = 0.107
"""Where the flange (the hand's mounting face) lies along link7's z axis (m)."""
FINGER_SLICE_M = 0.0045
"""Longest slice of the finger mesh that one collision box covers, along the finger (m)."""
_SHIPPED_FINGER_SCALE = (1.75, 1.0, 1.75)
_FINGER_MESHES = ("finger_col", "finger_viz")

# In the model, link7's frame has the hand 45 degrees about z; the TCP frame undoes that so its
# y axis is the fingers' slide axis (the model's own `end_effector` site uses the same rotation).
_TCP_QUAT_IN_FLANGE = np.array([np.cos(-np.pi / 8), 0.0, 0.0, np.sin(-np.pi / 8)])


def finger_hand(fingers: str) -> HandGeometry:
    """The hand record of a finger model (`FINGER_MODELS`); ValueError for another name."""
    check_fingers(fingers)
    return FINGER_HANDS[fingers]


def check_fingers(fingers: str) -> None:
    """ValueError, naming the options, unless `fingers` is one of `FINGER_MODELS`."""
    if fingers not in FINGER_MODELS:
        raise ValueError(f"unknown fingers {fingers!r}: use one of {FINGER_MODELS}")


@dataclass(frozen=True)
class WristCameraMount:
    """Pose of the wrist camera on the flange (metres), like a D415 on a Franka hand.

    A typical mount puts the camera on the side of the hand, just past the flange, with its
    optical axis parallel to the fingers; image x is the TCP's x, image y the TCP's y. The
    offset is from the flange's centre along the TCP's axes, so changing the fingers (and with
    them the TCP) does not move the camera.
    """

    offset_from_flange: tuple[float, float, float] = (0.065, 0.0, 0.023)


def gymnasium_robotics_franka_dir() -> Path:
    """Folder of the Franka assets inside the installed gymnasium-robotics package.

    Located without importing gymnasium_robotics (whose import registers many environments).
    """
    found = importlib.util.find_spec("gymnasium_robotics")
    if found is None or not found.submodule_search_locations:
        raise ImportError("gymnasium-robotics is not installed: pip install gymnasium-robotics")
    root = Path(next(iter(found.submodule_search_locations)))
    assets = root / "envs" / "assets" / "kitchen_franka" / "franka_assets"
    if not (assets / "chain.xml").is_file():
        raise FileNotFoundError(f"Franka assets not found in gymnasium-robotics at {assets}")
    return assets


def panda_spec(with_actuators: bool = True, fingers: str = DEFAULT_FINGERS) -> mujoco.MjSpec:
    """A fresh MjSpec of the Panda (base at the world origin) with the chosen fingers
    (`FINGER_MODELS`), plus our TCP site (placed for those fingers) and wrist camera."""
    hand = finger_hand(fingers)
    assets = gymnasium_robotics_franka_dir()
    actuators = f'<include file="{assets / "actuator.xml"}"/>' if with_actuators else ""
    xml = f"""
    <mujoco model="panda">
      <include file="{assets / "assets.xml"}"/>
      <compiler meshdir="{assets / "meshes"}"/>
      <worldbody><include file="{assets / "chain.xml"}"/></worldbody>
      {actuators}
    </mujoco>"""
    spec = mujoco.MjSpec.from_string(xml)
    if fingers == "franka":
        use_real_fingers(spec)
    add_tool_frames(spec.body(FLANGE_BODY), hand)
    return spec


def use_real_fingers(spec: mujoco.MjSpec) -> None:
    """Give the Panda of `spec` the Franka Hand's fingers: finger meshes at their real size, and
    collision boxes fitted to the unscaled mesh in place of the shipped capsules.

    The shipped capsules cannot follow: a capsule's radius sets its extent across and along the
    finger alike, so shrinking x and z by 1/1.75 with the thickness (y, which the model does not
    scale) kept is not a capsule. Boxes are: `finger_collision_boxes` slices the real mesh along
    the finger and bounds each slice, so the boxes hold the mesh to within a slice's taper
    (under 1.6 mm, on the outer face), keep its flat pad face at y = 0 (the fingers meet at
    joint 0 and the opening is the joint sum, as with the shipped fingers) and reach its tip.
    Several geoms per pad, as the capsules were, spread the contacts along it. The contact
    parameters are the model's `panda_finger` class; the finger bodies' inertia stays the
    model's (the kinematically held hand hardly feels it).
    """
    for name in _FINGER_MESHES:
        mesh = spec.mesh(name)
        if not np.allclose(mesh.scale, _SHIPPED_FINGER_SCALE):
            raise RuntimeError(f"gymnasium-robotics' {name} is no longer scaled 1.75x: check it")
        mesh.scale = [1.0, 1.0, 1.0]
    default = spec.find_default("panda_finger")
    boxes = finger_collision_boxes()
    for body_name, side in zip(FINGER_BODIES, (1.0, -1.0), strict=True):
        body = spec.body(body_name)
        for geom in [g for g in body.geoms if g.contype or g.conaffinity]:
            spec.delete(geom)
        # The right finger is the left one turned half a turn about z (its mesh has quat 0 0 0 1).
        for k, (centre, half) in enumerate(boxes):
            body.add_geom(
                default=default,
                name=f"{body_name}_box{k}",
                type=mujoco.mjtGeom.mjGEOM_BOX,
                pos=[side * centre[0], side * centre[1], centre[2]],
                size=half,
            )


@cache
def finger_collision_boxes(
    slice_m: float = FINGER_SLICE_M,
) -> tuple[tuple[tuple[float, float, float], tuple[float, float, float]], ...]:
    """((centre, half sizes), ...) of boxes that together bound the real Franka finger, in the
    left finger body's frame (metres; z along the finger from its base, y from the pad face
    outwards): the axis-aligned bounds of equal slices, at most `slice_m` long, of the
    collision mesh `meshes/collision/finger.stl` at scale 1.

    A slice's bounds are those of the mesh's vertices inside it and of the points where its
    edges cross the slice's two planes. The pad face is put at y = 0: the mesh's lies within
    0.2 mm of it.
    """
    mesh = trimesh.load(gymnasium_robotics_franka_dir() / "meshes" / "collision" / "finger.stl")
    vertices = np.asarray(mesh.vertices, dtype=float)
    a, b = vertices[mesh.edges_unique[:, 0]], vertices[mesh.edges_unique[:, 1]]
    z_low, z_high = vertices[:, 2].min(), vertices[:, 2].max()
    count = int(np.ceil((z_high - z_low) / slice_m))
    planes = np.linspace(z_low, z_high, count + 1)

    def crossings(z: float) -> np.ndarray:
        rise = b[:, 2] - a[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (z - a[:, 2]) / rise
        hit = (rise != 0) & (t >= 0) & (t <= 1)
        return a[hit] + t[hit, None] * (b[hit] - a[hit])

    boxes = []
    for z0, z1 in zip(planes[:-1], planes[1:], strict=True):
        inside = vertices[(vertices[:, 2] >= z0) & (vertices[:, 2] <= z1)]
        points = np.vstack([inside, crossings(z0), crossings(z1)])
        lower, upper = points.min(axis=0), points.max(axis=0)
        lower[1] = 0.0
        lower[2], upper[2] = z0, z1
        centre, half = 0.5 * (lower + upper), 0.5 * (upper - lower)
        boxes.append((tuple(centre.tolist()), tuple(half.tolist())))
    return tuple(boxes)


def finger_pad_length(tolerance: float = 0.0002, step: float = 0.0005) -> float:
    """Length (m) of the real Franka finger's pad, measured on its collision mesh at scale 1:
    how far back from the tip the inner face stays within `tolerance` of the pad plane (the
    innermost face), in sections `step` apart along the finger. What `PANDA_HAND.pad_length`
    holds; behind the pad the face recedes (2.5 mm at the finger's base). The environment's
    collision boxes put the whole inner face on the pad plane, so a contact behind the pads
    holds in the simulator where a real finger might not touch: planners keep to the pads."""
    mesh = trimesh.load(gymnasium_robotics_franka_dir() / "meshes" / "collision" / "finger.stl")
    z_low, z_tip = mesh.vertices[:, 2].min(), mesh.vertices[:, 2].max()
    pad_plane = mesh.vertices[:, 1].min()
    pad_start = z_tip
    for z in np.arange(z_tip - step, z_low, -step):
        section = trimesh.intersections.mesh_plane(mesh, [0.0, 0.0, 1.0], [0.0, 0.0, z])
        if len(section) == 0 or section[..., 1].min() > pad_plane + tolerance:
            break
        pad_start = z
    return float(z_tip - pad_start)


def add_tool_frames(
    flange: mujoco.MjsBody, hand: HandGeometry, mount: WristCameraMount = WristCameraMount()
) -> None:
    """Add the TCP site (at `hand.tcp_z_in_flange`), the wrist camera and its OpenCV-axes site
    to the flange body (link7)."""
    tcp_pos = np.array([0.0, 0.0, hand.tcp_z_in_flange])
    R_flange_tcp = quat_to_mat(_TCP_QUAT_IN_FLANGE)
    flange.add_site(name=TCP_SITE, pos=tcp_pos, quat=_TCP_QUAT_IN_FLANGE, size=[0.005] * 3)
    flange_pos = np.array([0.0, 0.0, FLANGE_Z_IN_LINK7])
    cam_pos = flange_pos + R_flange_tcp @ np.asarray(mount.offset_from_flange)
    # Camera axes (OpenCV) equal the TCP axes; MuJoCo's camera looks down -z, so flip y and z.
    flange.add_site(
        name=CAMERA_SITE, pos=cam_pos, quat=_TCP_QUAT_IN_FLANGE, size=[0.005] * 3, group=5
    )
    flange.add_camera(name=CAMERA_NAME, pos=cam_pos, quat=mat_to_quat(gl_from_cv(R_flange_tcp)))


@dataclass(frozen=True)
class IKConfig:
    """Settings of the differential IK solve (mink + DAQP)."""

    position_tolerance: float = 2e-3
    """Largest accepted position error of the solved frame (m)."""
    orientation_tolerance: float = 0.02
    """Largest accepted orientation error (rad)."""
    max_iterations: int = 300
    dt: float = 0.05
    """Integration step of each IK iteration (s)."""
    damping: float = 1e-3
    posture_cost: float = 1e-3
    """Weight of staying near the seed configuration, which keeps solutions smooth."""
    restarts: int = 2
    """Extra random seeds tried when the first solve fails."""


@dataclass(frozen=True)
class IKResult:
    q: np.ndarray
    """(7,) arm joint angles (rad), always within the joint limits."""
    success: bool
    position_error: float
    orientation_error: float


HOME_Q = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 0.35, 0.0])
"""A ready pose above the workspace (rad); the joint 6 and 7 zeros of this model differ from
Franka's by its link frames, so the usual ready pose does not apply literally."""


class PandaIK:
    """Inverse kinematics of the Panda arm for the TCP or the wrist camera, within joint limits,
    for the Panda with the given fingers (they place the TCP)."""

    def __init__(self, config: IKConfig = IKConfig(), fingers: str = DEFAULT_FINGERS) -> None:
        self.config = config
        self.fingers = fingers
        self.model = _ik_model(fingers)
        self._configuration = mink.Configuration(self.model)
        self._limits = [mink.ConfigurationLimit(self.model)]
        self.lower = self.model.jnt_range[:7, 0].copy()
        self.upper = self.model.jnt_range[:7, 1].copy()

    def forward(self, q: np.ndarray, frame: str = TCP_SITE) -> np.ndarray:
        """4x4 world pose of a site (`tcp` or the camera's OpenCV site) at arm angles `q`."""
        self._configuration.update(self._full_q(q))
        return self._configuration.get_transform_frame_to_world(frame, "site").as_matrix()

    def solve(
        self,
        T_world_target: np.ndarray,
        frame: str = TCP_SITE,
        q_seed: np.ndarray | None = None,
        rng: np.random.Generator | None = None,
    ) -> IKResult:
        """Arm angles that put `frame` at `T_world_target`; tries random restarts on failure."""
        seed = HOME_Q if q_seed is None else np.asarray(q_seed, dtype=float)
        best = self._solve_once(T_world_target, frame, seed)
        rng = rng if rng is not None else np.random.default_rng(0)
        # The ready pose first (it is where most solutions lie), then random configurations.
        seeds = [HOME_Q] + [
            rng.uniform(self.lower, self.upper) for _ in range(self.config.restarts)
        ]
        for restart_seed in seeds:
            if best.success:
                break
            trial = self._solve_once(T_world_target, frame, restart_seed)
            if trial.position_error + trial.orientation_error < (
                best.position_error + best.orientation_error
            ):
                best = trial
        return best

    def _full_q(self, q: np.ndarray) -> np.ndarray:
        full = np.zeros(self.model.nq)
        full[:7] = q
        return full

    def _solve_once(self, T_target: np.ndarray, frame: str, seed: np.ndarray) -> IKResult:
        cfg = self.config
        configuration = self._configuration
        configuration.update(self._full_q(np.clip(seed, self.lower, self.upper)))
        task = mink.FrameTask(frame, "site", position_cost=1.0, orientation_cost=0.5)
        task.set_target(mink.SE3.from_matrix(np.asarray(T_target, dtype=float)))
        posture = mink.PostureTask(self.model, cost=cfg.posture_cost)
        posture.set_target(configuration.q.copy())
        pos_err = rot_err = np.inf
        for _ in range(cfg.max_iterations):
            err = task.compute_error(configuration)
            pos_err, rot_err = float(np.linalg.norm(err[:3])), float(np.linalg.norm(err[3:]))
            if pos_err < cfg.position_tolerance and rot_err < cfg.orientation_tolerance:
                break
            vel = mink.solve_ik(
                configuration,
                [task, posture],
                cfg.dt,
                solver="daqp",
                damping=cfg.damping,
                limits=self._limits,
            )
            configuration.integrate_inplace(vel, cfg.dt)
        q = np.clip(configuration.q[:7].copy(), self.lower, self.upper)
        ok = pos_err < cfg.position_tolerance and rot_err < cfg.orientation_tolerance
        return IKResult(q, ok, pos_err, rot_err)


@cache
def _ik_model(fingers: str) -> mujoco.MjModel:
    return panda_spec(with_actuators=False, fingers=fingers).compile()
