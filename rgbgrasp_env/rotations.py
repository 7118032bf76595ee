"""MuJoCo's own rotation conversions (`mju_quat2Mat`, `mju_mat2Quat`), for the values the
environment hands to MuJoCo: camera and mocap orientations, grasp targets.

The project's rotations are defined once, in numpy, in `rgbgrasp_task.rotations`, and everything
else uses those. These wrappers exist because MuJoCo's compiled conversions round differently
in the last bit (fused multiply-adds), and the arm's contact dynamics are chaotic enough that a
last-bit difference in a grasp target changes how a grasp ends: going through MuJoCo keeps the
simulation bit-identical to the logged benchmark rounds. Quaternions are (w, x, y, z).
"""

from __future__ import annotations

import mujoco
import numpy as np


def quat_to_mat(quat_wxyz: np.ndarray) -> np.ndarray:
    """3x3 rotation matrix of a unit quaternion (w, x, y, z)."""
    m = np.zeros(9)
    mujoco.mju_quat2Mat(m, np.asarray(quat_wxyz, dtype=float))
    return m.reshape(3, 3)


def mat_to_quat(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of a 3x3 rotation matrix."""
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R, dtype=float).reshape(9))
    return q


def pose_matrix(position: np.ndarray, quat_wxyz: np.ndarray) -> np.ndarray:
    """4x4 pose from a position and a quaternion (normalised here), MuJoCo's rounding."""
    q = np.asarray(quat_wxyz, dtype=float)
    T = np.eye(4)
    T[:3, :3] = quat_to_mat(q / np.linalg.norm(q))
    T[:3, 3] = position
    return T
