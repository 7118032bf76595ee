"""Rotations and poses, numpy only: quaternions are unit and w first (w, x, y, z), as in MuJoCo;
poses are 4x4 homogeneous matrices, metres."""

from __future__ import annotations

import numpy as np


def quaternion_from_matrix(rotation: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) with w >= 0 of a 3x3 rotation matrix."""
    r = np.asarray(rotation, dtype=float)
    if r.shape != (3, 3):
        raise ValueError(f"rotation must be 3x3, got shape {r.shape}")
    trace = r[0, 0] + r[1, 1] + r[2, 2]
    # Branch on the largest diagonal term so the square root never sees a tiny argument.
    if trace > 0.0:
        s = 2.0 * np.sqrt(1.0 + trace)
        q = [0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s]
    elif r[0, 0] > r[1, 1] and r[0, 0] > r[2, 2]:
        s = 2.0 * np.sqrt(1.0 + r[0, 0] - r[1, 1] - r[2, 2])
        q = [(r[2, 1] - r[1, 2]) / s, 0.25 * s, (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s]
    elif r[1, 1] > r[2, 2]:
        s = 2.0 * np.sqrt(1.0 + r[1, 1] - r[0, 0] - r[2, 2])
        q = [(r[0, 2] - r[2, 0]) / s, (r[0, 1] + r[1, 0]) / s, 0.25 * s, (r[1, 2] + r[2, 1]) / s]
    else:
        s = 2.0 * np.sqrt(1.0 + r[2, 2] - r[0, 0] - r[1, 1])
        q = [(r[1, 0] - r[0, 1]) / s, (r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s, 0.25 * s]
    q = np.asarray(q)
    q /= np.linalg.norm(q)
    return -q if q[0] < 0.0 else q


def matrix_from_quaternion(quaternion_wxyz: np.ndarray) -> np.ndarray:
    """3x3 rotation matrix of a quaternion (w, x, y, z); it is normalised first."""
    q = np.asarray(quaternion_wxyz, dtype=float)
    if q.shape != (4,):
        raise ValueError(f"quaternion must have shape (4,), got {q.shape}")
    n = np.linalg.norm(q)
    if not np.isfinite(n) or n < 1e-12:
        raise ValueError(f"quaternion must be finite and non-zero, got {q}")
    w, x, y, z = q / n
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def pose_from_position_quaternion(position: np.ndarray, quaternion_wxyz: np.ndarray) -> np.ndarray:
    """4x4 homogeneous pose from a position (metres) and a quaternion (w, x, y, z)."""
    pose = np.eye(4)
    pose[:3, :3] = matrix_from_quaternion(quaternion_wxyz)
    pose[:3, 3] = np.asarray(position, dtype=float).reshape(3)
    return pose


def position_quaternion_from_pose(pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(position (3,), quaternion (w, x, y, z) (4,)) of a 4x4 homogeneous pose."""
    pose = np.asarray(pose, dtype=float)
    if pose.shape != (4, 4):
        raise ValueError(f"pose must be 4x4, got shape {pose.shape}")
    return pose[:3, 3].copy(), quaternion_from_matrix(pose[:3, :3])


def frame_from_axes(approach: np.ndarray, closing: np.ndarray) -> np.ndarray:
    """Rotation whose z is `approach` and whose y is `closing` made orthogonal to it.

    Both are world-frame directions; `closing` must not be parallel to `approach`.
    """
    z = np.asarray(approach, dtype=float)
    z = z / np.linalg.norm(z)
    y = np.asarray(closing, dtype=float)
    y = y - np.dot(y, z) * z
    norm = np.linalg.norm(y)
    if norm < 1e-9:
        raise ValueError("closing direction is parallel to the approach direction")
    y = y / norm
    return np.column_stack([np.cross(y, z), y, z])


def pose_matrix(position: np.ndarray, quaternion_wxyz: np.ndarray) -> np.ndarray:
    """Alias of `pose_from_position_quaternion` (the quaternion is normalised)."""
    return pose_from_position_quaternion(position, quaternion_wxyz)
