"""The `Grasp` record and the pose conversions around it.

A grasp is a pose of the hand's TCP frame in the world frame (z up, table top at z = 0,
metres): origin at the TCP, between the centres of the two fingertip pads, where the object sits
when grasped (`rgbgrasp_task.hand.HandGeometry` places the hand's boxes around it); z along the
approach direction (from the hand towards the object); y along the finger closing direction;
x = y x z. Quaternions are unit and w first (w, x, y, z), as in MuJoCo.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rgbgrasp_task.rotations import pose_from_position_quaternion, quaternion_from_matrix


@dataclass(frozen=True)
class Grasp:
    """One 6-DoF parallel-jaw grasp, in the world frame.

    The pose is held as a 4x4 matrix `T_world_tcp`; `position` and `quaternion_wxyz` are views of
    it, and `from_position_quaternion` builds one from those. The matrix is copied and made
    read-only, so a `Grasp` never shares or changes its caller's array.
    """

    T_world_tcp: np.ndarray
    """(4, 4) pose of the TCP frame in the world frame: z approach, y closing, metres."""
    width: float
    """Finger opening before closing, metres, in (0, max opening of the hand]."""
    score: float
    """Quality, higher is better; the built-in detector's lies in [0, 1]."""
    depth: float = 0.0
    """How far the fingertips reach past the first surface met along the approach, metres, as
    the detector reckons it. Information only: `rgbgrasp_agent.from_images` writes it
    (`depth_m`), and neither the agent's selection nor the environment reads it; the
    environment executes `T_world_tcp` and `width`, so a detector puts the TCP where the grasp
    closes."""
    info: dict = field(default_factory=dict, compare=False, hash=False)
    """Detector-specific extras (e.g. score terms); not part of equality."""

    def __post_init__(self) -> None:
        pose = np.array(self.T_world_tcp, dtype=float)
        if pose.shape != (4, 4) or not np.all(np.isfinite(pose)):
            raise ValueError("T_world_tcp must be a finite 4x4 matrix")
        rotation = pose[:3, :3]
        if (
            not np.allclose(rotation.T @ rotation, np.eye(3), atol=1e-6)
            or np.linalg.det(rotation) < 0.0
        ):
            raise ValueError("T_world_tcp[:3, :3] must be a proper rotation")
        if not np.allclose(pose[3], [0.0, 0.0, 0.0, 1.0]):
            raise ValueError("T_world_tcp's last row must be (0, 0, 0, 1)")
        if not (np.isfinite(self.width) and self.width > 0.0):
            raise ValueError(f"width must be positive and finite, got {self.width}")
        pose.setflags(write=False)
        object.__setattr__(self, "T_world_tcp", pose)
        object.__setattr__(self, "width", float(self.width))
        object.__setattr__(self, "score", float(self.score))
        object.__setattr__(self, "depth", float(self.depth))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Grasp):
            return NotImplemented
        return (
            np.array_equal(self.T_world_tcp, other.T_world_tcp)
            and self.width == other.width
            and self.score == other.score
            and self.depth == other.depth
        )

    def __hash__(self) -> int:
        return hash((self.T_world_tcp.tobytes(), self.width, self.score, self.depth))

    @classmethod
    def from_position_quaternion(
        cls,
        position: np.ndarray,
        quaternion_wxyz: np.ndarray,
        width: float,
        score: float = 0.0,
        depth: float = 0.0,
    ) -> Grasp:
        """A grasp from a TCP position (metres, world) and a quaternion (w, x, y, z)."""
        return cls(pose_from_position_quaternion(position, quaternion_wxyz), width, score, depth)

    @property
    def position(self) -> np.ndarray:
        """(3,) TCP position in the world frame, metres."""
        return self.T_world_tcp[:3, 3].copy()

    @property
    def rotation(self) -> np.ndarray:
        """(3, 3) rotation of the TCP frame in the world frame (columns x, y, z)."""
        return self.T_world_tcp[:3, :3].copy()

    @property
    def quaternion_wxyz(self) -> np.ndarray:
        """(4,) unit quaternion (w, x, y, z), w >= 0, of the TCP orientation."""
        return quaternion_from_matrix(self.T_world_tcp[:3, :3])

    @property
    def approach(self) -> np.ndarray:
        """(3,) unit approach direction (TCP z) in the world frame."""
        return self.T_world_tcp[:3, 2].copy()

    @property
    def closing(self) -> np.ndarray:
        """(3,) unit finger closing direction (TCP y) in the world frame."""
        return self.T_world_tcp[:3, 1].copy()

    def pose7(self) -> np.ndarray:
        """(7,) position xyz then quaternion wxyz: the env's `grasp_pose` action."""
        return np.concatenate([self.position, self.quaternion_wxyz])

    def flipped(self) -> Grasp:
        """The same grasp with the fingers swapped: rotated by pi about the approach axis."""
        pose = self.T_world_tcp.copy()
        pose[:3, 0:2] *= -1.0
        return Grasp(pose, self.width, self.score, self.depth, dict(self.info))


# -- the environment's action --------------------------------------------------------------------
# The clutter-removal action is a dict: `grasp_pose` (7,) TCP position (m, world) + quaternion
# wxyz, `width` (1,) opening in metres, `no_grasp` 0 | 1 (1: the policy found no grasp, which
# ends the round).


def grasp_action(grasp: Grasp | np.ndarray, width: float | None = None) -> dict[str, Any]:
    """The action that executes `grasp` (a `Grasp`, or a 4x4 `T_world_tcp` and a `width`)."""
    if isinstance(grasp, Grasp):
        return {"grasp_pose": grasp.pose7(), "width": np.array([grasp.width]), "no_grasp": 0}
    if width is None:
        raise ValueError("grasp_action(T_world_tcp, width): give the opening width in metres")
    T = np.asarray(grasp, dtype=float)
    if T.shape != (4, 4):
        raise ValueError(f"T_world_tcp must be 4x4, got {T.shape}")
    pose7 = np.concatenate([T[:3, 3], quaternion_from_matrix(T[:3, :3])])
    return {"grasp_pose": pose7, "width": np.array([float(width)]), "no_grasp": 0}


def no_grasp_action() -> dict[str, Any]:
    """The action that tells the environment there is nothing left to grasp (ends the round)."""
    return {
        "grasp_pose": np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]),
        "width": np.zeros(1),
        "no_grasp": 1,
    }


def parse_action(action: Any) -> tuple[np.ndarray, float, bool]:
    """(grasp_pose (7,), width m, no_grasp) of an action, or a ValueError naming what is wrong."""
    if not isinstance(action, dict):
        raise ValueError(
            f"action must be a dict with keys grasp_pose, width, no_grasp; got {type(action)}"
        )
    missing = {"grasp_pose", "width", "no_grasp"} - set(action)
    if missing:
        raise ValueError(f"action is missing {sorted(missing)}")
    flag = np.asarray(action["no_grasp"])
    if flag.size != 1 or flag.item() not in (0, 1):
        raise ValueError(f"no_grasp must be 0 or 1, got {action['no_grasp']!r}")
    no_grasp = bool(flag.item())
    pose = np.asarray(action["grasp_pose"], dtype=float).reshape(-1)
    width = np.asarray(action["width"], dtype=float).reshape(-1)
    if pose.shape != (7,):
        raise ValueError(f"grasp_pose must have 7 numbers (xyz + wxyz), got {pose.shape}")
    if width.shape != (1,):
        raise ValueError(f"width must be one number, got shape {width.shape}")
    if not no_grasp and not (np.all(np.isfinite(pose)) and np.isfinite(width[0])):
        raise ValueError(f"action contains NaN or inf: grasp_pose={pose}, width={width}")
    return pose, float(width[0]), no_grasp
