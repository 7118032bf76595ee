"""The Franka Emika Panda: model composition, the wrist camera, the TCP, and inverse kinematics.

The arm and hand come unchanged from the Franka model that `gymnasium-robotics` ships (its
`kitchen_franka/franka_assets`, Apache-2.0, after Vikash Kumar's franka_sim). We compose it with
`mujoco.MjSpec` and add, on its last link, only frames of our own: the TCP site and a wrist
camera placed like a RealSense D415 on a Franka hand. Nothing in the original files is edited.

Frames (metres): the TCP frame has z along the approach direction (out of the palm, between the
fingers) and y along the finger closing direction; its origin lies between the finger pads,
`HandGeometry.tip_z` short of the fingertips. The wrist camera frame is OpenCV
(x right, y down, z forward) with its optical axis parallel to the TCP's z.
"""

from __future__ import annotations

import importlib.util
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import mink
import mujoco
import numpy as np

from rgbgrasp_env.rotations import mat_to_quat, quat_to_mat
from rgbgrasp_task.frames import gl_from_cv
from rgbgrasp_task.hand import SIMULATED_PANDA_HAND

ARM_JOINTS = tuple(f"robot:panda0_joint{i}" for i in range(1, 8))
FINGER_JOINTS = ("robot:panda0_finger_joint1", "robot:panda0_finger_joint2")
FINGER_ACTUATORS = ("r_gripper_finger_joint", "l_gripper_finger_joint")
FLANGE_BODY = "panda0_link7"
FINGER_BODIES = ("panda0_leftfinger", "panda0_rightfinger")
TCP_SITE = "tcp"
CAMERA_NAME = "wrist_camera"
CAMERA_SITE = "wrist_camera_cv"
"""A site at the wrist camera's pose with OpenCV axes, the frame IK aims."""

# In the model, link7's frame has the hand 45 degrees about z; the TCP frame undoes that so its
# y axis is the fingers' slide axis (the model's own `end_effector` site uses the same rotation).
_TCP_QUAT_IN_FLANGE = np.array([np.cos(-np.pi / 8), 0.0, 0.0, np.sin(-np.pi / 8)])


HAND = SIMULATED_PANDA_HAND
"""The hand as this model builds it: gymnasium-robotics' finger meshes are 1.75x the real ones,
so the fingers are longer and broader than the Franka Hand's (`rgbgrasp_task.hand`)."""


@dataclass(frozen=True)
class WristCameraMount:
    """Pose of the wrist camera relative to the TCP (metres), like a D415 on a Franka hand.

    A typical mount puts the camera on the side of the hand, just past the flange, with its
    optical axis parallel to the fingers; image x is the TCP's x, image y the TCP's y.
    """

    offset_in_tcp: tuple[float, float, float] = (0.065, 0.0, -0.09)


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


def panda_spec(with_actuators: bool = True) -> mujoco.MjSpec:
    """A fresh MjSpec of the Panda (base at the world origin) plus our TCP site and wrist camera."""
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
    add_tool_frames(spec.body(FLANGE_BODY))
    return spec


def add_tool_frames(flange: mujoco.MjsBody, mount: WristCameraMount = WristCameraMount()) -> None:
    """Add the TCP site, the wrist camera and its OpenCV-axes site to the flange body."""
    tcp_pos = np.array([0.0, 0.0, HAND.tcp_z_in_flange])
    R_flange_tcp = quat_to_mat(_TCP_QUAT_IN_FLANGE)
    flange.add_site(name=TCP_SITE, pos=tcp_pos, quat=_TCP_QUAT_IN_FLANGE, size=[0.005] * 3)
    cam_pos = tcp_pos + R_flange_tcp @ np.asarray(mount.offset_in_tcp)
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
    """Inverse kinematics of the Panda arm for the TCP or the wrist camera, within joint limits."""

    def __init__(self, config: IKConfig = IKConfig()) -> None:
        self.config = config
        self.model = _ik_model()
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
def _ik_model() -> mujoco.MjModel:
    spec = panda_spec(with_actuators=False)
    return spec.compile()
