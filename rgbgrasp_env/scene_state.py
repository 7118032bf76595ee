"""The state of a scene's objects, read from a `World` and put back into one: where each object
is (its free joint's position in metres and unit quaternion, w first, world frame) and whether it
is still in the scene.

This is what a frozen decision state holds (`rgbgrasp_env.protocol.decision_states`): the
environment builds a round's seeded scene (the same objects, materials and sizes) and then
`set_object_state` moves its objects to a logged state, so the state stays valid when the robot
or the hand model changes, which a replay of logged actions would not survive. Reading the free
joints' `qpos` (not the body poses as 4x4 matrices) keeps every bit: a restored scene renders
the same images as the one it was read from.
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np

from rgbgrasp_env.scene import World

QUATERNION_TOLERANCE = 1e-6
"""How far from 1 the norm of a present object's quaternion may be."""


class ObjectStateError(ValueError):
    """Object poses or a presence mask that cannot be a state of the scene (shape, count, NaN,
    a quaternion that is not a unit one, no object present)."""


def _qpos_address(world: World, i: int) -> int:
    model = world.model
    return int(model.jnt_qposadr[model.body_jntadr[world.body_ids[i]]])


def object_state(world: World) -> tuple[np.ndarray, np.ndarray]:
    """(poses, present) of the world's N objects: (N, 7) float64 free-joint positions (m) and
    quaternions (w, x, y, z), world frame; (N,) bool. Fresh copies. A removed object's row is
    where it is parked, which drifts by 1e-18 m under its cancelled weight: not part of the
    state."""
    count = len(world.objects)
    rows = [world.data.qpos[_qpos_address(world, i) + np.arange(7)] for i in range(count)]
    return np.array(rows, dtype=np.float64), world.present.copy()


def check_object_state(poses: Any, present: Any, count: int) -> tuple[np.ndarray, np.ndarray]:
    """`poses` as (count, 7) float64 and `present` as (count,) bool, or `ObjectStateError`
    naming what is wrong. Only the present objects' rows must be finite with unit quaternions
    (within `QUATERNION_TOLERANCE`); an absent object's row is not used."""
    try:
        poses = np.array(poses, dtype=np.float64)
        mask = np.array(present)
    except (TypeError, ValueError) as error:
        message = f"object poses and presence must be numeric arrays: {error}"
        raise ObjectStateError(message) from None
    if poses.shape != (count, 7):
        raise ObjectStateError(
            f"object_poses must be ({count}, 7) for this scene's {count} objects (position m, "
            f"quaternion w-first), got shape {poses.shape}"
        )
    if mask.shape != (count,):
        raise ObjectStateError(
            f"object_present must be a mask of this scene's {count} objects, got shape {mask.shape}"
        )
    if mask.dtype != bool and not np.isin(mask, (0, 1)).all():
        raise ObjectStateError(f"object_present must be booleans, got {mask.tolist()}")
    mask = mask.astype(bool)
    if not mask.any():
        raise ObjectStateError("object_present has no object present: that round is over")
    for i in np.flatnonzero(mask):
        if not np.isfinite(poses[i]).all():
            raise ObjectStateError(f"object_poses[{i}] is not finite: {poses[i].tolist()}")
        norm = float(np.linalg.norm(poses[i, 3:]))
        if abs(norm - 1.0) > QUATERNION_TOLERANCE:
            raise ObjectStateError(
                f"object_poses[{i}] has a quaternion of norm {norm:.9f}, not a unit one "
                "(w, x, y, z)"
            )
    return poses, mask


def set_object_state(world: World, poses: Any, present: Any) -> None:
    """Put the world's objects in a state (`object_state`'s arrays, checked with
    `check_object_state`): each present object at its pose with its contacts on, each absent one
    removed and parked as `World.remove_object` parks it; every object at rest. The robot and
    everything else stay as they are; no physics step runs."""
    poses, mask = check_object_state(poses, present, len(world.objects))
    for i in range(len(world.objects)):
        if mask[i]:
            world.restore_object(i, poses[i, :3], poses[i, 3:])
        else:
            world.remove_object(i)
    mujoco.mj_forward(world.model, world.data)
