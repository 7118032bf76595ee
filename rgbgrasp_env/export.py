"""Exporting an observation of the clutter-removal environment as a folder in nerfstudio's format,
for nerfstudio, instant-ngp, your own detector, or `python -m rgbgrasp_agent.from_images`; with
the ground truth alongside, for evaluation.

    from rgbgrasp_env.export import export_observation

    obs, info = env.reset(seed=0)
    export_observation(obs, info, "capture/", workspace=env.unwrapped.workspace)

The folder::

    transforms.json          camera_model OPENCV (no distortion), fl_x fl_y cx cy w h, frames
    images/frame_00000.png   the views, RGB, lossless (the uint8 pixels exactly)
    depth/frame_00000.png    sensor depth (when the observation has it): 16-bit, millimetres
    ground_truth/            never read by the agent: gt_depth.npy (V, H, W) float32 metres,
                             gt_segmentation.npy (V, H, W) int32, scene.json (object names,
                             materials, world poses, which are present; the trajectory)

Conventions: each frame's `transform_matrix` is the view's camera-to-world pose in the OpenGL
camera convention (x right, y up, z back), `rgbgrasp_task.frames.gl_from_cv` of the
observation's `cam2world_cv`, in the world frame of the environment (the robot base frame, z
up, table top at z = 0, metres). `cx`, `cy` are nerfstudio's (the top-left pixel's centre at
0.5): this project's K plus half a pixel; `rgbgrasp_agent.capture.folder` subtracts it again.
Depth is written as `depth_file_path` with `depth_unit_scale_factor` 0.001 (metres per unit):
rounded to the millimetre, so up to 0.5 mm is lost (0 stays invalid; beyond 65.535 m clips).
The optional key `rgbgrasp` holds the workspace and the hand's name, which `from_images` takes
as its defaults.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from rgbgrasp_task.frames import gl_from_cv, nerfstudio_from_intrinsic_cv
from rgbgrasp_task.hand import HANDS, HandGeometry, hand_name
from rgbgrasp_task.workspace import Workspace, WorkspaceLike

DEPTH_UNIT_SCALE = 0.001
"""Metres per unit of the depth PNGs (millimetres)."""
HAND_NAMES = tuple(HANDS)
"""The hands `rgbgrasp_agent.from_images` knows by name (`rgbgrasp_task.hand.HANDS`)."""


def hand_name_of(hand: HandGeometry) -> str:
    """The `HAND_NAMES` name of an environment's hand (`env.unwrapped.hand`)."""
    name = hand_name(hand)
    if name is None:
        raise ValueError(f"no export name for the hand {hand}: use one of {HAND_NAMES}")
    return name


def depth_to_mm_png(depth_m: np.ndarray) -> np.ndarray:
    """(H, W) uint16 millimetres of a z-depth map in metres (0 and non-finite stay 0)."""
    depth = np.where(np.isfinite(depth_m) & (depth_m > 0), depth_m, 0.0)
    return np.clip(np.round(depth / DEPTH_UNIT_SCALE), 0, 65535).astype(np.uint16)


def export_observation(
    obs: Mapping[str, np.ndarray],
    info: Mapping[str, Any] | None,
    folder: str | Path,
    *,
    workspace: WorkspaceLike,
    hand_name: str = "panda",
) -> Path:
    """Write `obs` (the environment's observation) into `folder` in nerfstudio's format, and the
    ground truth of `info` (when given) into `folder/ground_truth/`; returns the path of
    transforms.json.

    Args:
        obs: `rgb` (V, H, W, 3) uint8, `cam2world_cv` (V, 4, 4), `intrinsic_cv` (3, 3), and
            optionally `sensor_depth` (V, H, W) float32 metres.
        info: the environment's info of that observation (`gt_depth`, `gt_segmentation`,
            `gt_object_poses`, ...), or None to write no ground truth.
        folder: created if needed; files already there are overwritten.
        workspace: the environment's workspace (`env.unwrapped.workspace`).
        hand_name: the hand that executes grasps: "panda" (the real Franka hand, which the
            environment has by default) or "simulated" (the environment's former 1.75x fingers,
            `fingers="gymnasium-robotics"`); `hand_name_of(env.unwrapped.hand)` names an
            environment's.
    """
    if hand_name not in HAND_NAMES:
        raise ValueError(f"hand_name must be one of {HAND_NAMES}, got {hand_name!r}")
    rgb = np.asarray(obs["rgb"])
    poses = np.asarray(obs["cam2world_cv"], dtype=float)
    k = np.asarray(obs["intrinsic_cv"], dtype=float)
    if rgb.ndim != 4 or rgb.dtype != np.uint8 or poses.shape != (len(rgb), 4, 4):
        raise ValueError(
            f"expected rgb (V, H, W, 3) uint8 and cam2world_cv (V, 4, 4), got {rgb.shape} "
            f"{rgb.dtype} and {poses.shape}"
        )
    if abs(k[0, 1]) > 0 or not np.allclose(k[2], [0.0, 0.0, 1.0]):
        raise ValueError(f"intrinsic_cv must be a pinhole K without skew, got {k.tolist()}")
    ws = Workspace.coerce(workspace)
    folder = Path(folder)
    (folder / "images").mkdir(parents=True, exist_ok=True)
    depth = obs.get("sensor_depth")
    if depth is not None:
        (folder / "depth").mkdir(exist_ok=True)
    _, h, w, _ = rgb.shape
    meta: dict[str, Any] = {
        "camera_model": "OPENCV",
        **nerfstudio_from_intrinsic_cv(k),
        "w": int(w),
        "h": int(h),
        "k1": 0.0,
        "k2": 0.0,
        "p1": 0.0,
        "p2": 0.0,
    }
    if depth is not None:
        meta["depth_unit_scale_factor"] = DEPTH_UNIT_SCALE
    frames = []
    for i, (image, T) in enumerate(zip(rgb, poses, strict=True)):
        name = f"frame_{i:05d}.png"
        _imwrite(folder / "images" / name, np.ascontiguousarray(image[..., ::-1]))
        frame: dict[str, Any] = {
            "file_path": f"images/{name}",
            "transform_matrix": gl_from_cv(T).tolist(),
        }
        if depth is not None:
            _imwrite(folder / "depth" / name, depth_to_mm_png(np.asarray(depth[i])))
            frame["depth_file_path"] = f"depth/{name}"
        frames.append(frame)
    meta["frames"] = frames
    meta["rgbgrasp"] = {
        "workspace": {"lower": list(ws.lower), "size": ws.size},
        "hand": hand_name,
        "world_frame": "robot base: z up, table top at z = 0, metres",
        "source": "rgbgrasp_env.export.export_observation",
        "ground_truth": "ground_truth/" if info is not None else None,
    }
    path = folder / "transforms.json"
    path.write_text(json.dumps(meta, indent=1) + "\n")
    if info is not None:
        _write_ground_truth(folder / "ground_truth", info)
    return path


def _imwrite(path: Path, image: np.ndarray) -> None:
    if not cv2.imwrite(str(path), image):
        raise OSError(f"could not write {path}")


def _write_ground_truth(folder: Path, info: Mapping[str, Any]) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    for key in ("gt_depth", "gt_segmentation"):
        if key in info:
            np.save(folder / f"{key}.npy", np.asarray(info[key]))
    scene: dict[str, Any] = {
        "note": "ground truth of the simulator, for evaluation; the agent never reads it",
        "depth": "gt_depth.npy: (V, H, W) float32 z-depth in metres of each view, 0 = nothing",
        "segmentation": "gt_segmentation.npy: (V, H, W) int32, 1 + object index, 0 elsewhere",
    }
    if "gt_object_poses" in info:
        scene["objects"] = [
            {
                "index": i,
                "name": _item(info.get("object_names"), i),
                "material": _item(info.get("object_materials"), i),
                "T_world_object": np.asarray(pose, dtype=float).tolist(),
                "present": bool(_item(info.get("gt_object_present"), i, True)),
            }
            for i, pose in enumerate(np.asarray(info["gt_object_poses"]))
        ]
    for key in ("trajectory", "view_range_deg", "objects_remaining", "attempts"):
        if key in info:
            value = info[key]
            scene[key] = value.item() if isinstance(value, np.generic) else value
    if "target_cam2world_cv" in info:
        scene["target_cam2world_cv"] = np.asarray(info["target_cam2world_cv"]).tolist()
    (folder / "scene.json").write_text(json.dumps(scene, indent=1) + "\n")


def _item(values: Any, i: int, default: Any = None) -> Any:
    if values is None:
        return default
    value = values[i]
    return value.item() if isinstance(value, np.generic) else value
