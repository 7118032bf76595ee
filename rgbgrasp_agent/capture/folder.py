"""Reading and checking a capture folder in nerfstudio's format (`transforms.json` next to the
images), and turning it into this project's observation: the one place where the folder's
conventions become ours.

What is read (nerfstudio's data conventions; see `rgbgrasp_agent.from_images` for the whole
contract):
- `frames`: a list, each with `file_path` (relative to the folder; "./" allowed; a path with no
  suffix gets ".png") and `transform_matrix`, the 4x4 (or 3x4) camera-to-world pose in the
  OpenGL camera convention (x right, y up, z back: the camera looks down its -z). It becomes
  `cam2world_cv` through `rgbgrasp_task.frames.cv_from_gl` and nowhere else. Frames are used in
  the order the file lists them (rgbd-single's "last view" is the last listed).
- intrinsics `fl_x`, `fl_y`, `cx`, `cy`, `w`, `h`, at the top level or per frame (a frame's own
  values win); `fl_y` defaults to `fl_x`, `cx`/`cy` to the image centre, and Blender's
  `camera_angle_x` stands in for `fl_x`. nerfstudio (like COLMAP and instant-ngp) puts the
  centre of the top-left pixel at (0.5, 0.5); this project's K puts it at (0, 0), so
  `cx_cv = cx - 0.5` and `cy_cv = cy - 0.5` (`rgbgrasp_task.frames.intrinsic_cv_from_nerfstudio`).
  Frames whose K differs from the first frame's are resampled to it (a homography: same centre,
  same pose).
- `camera_model`: "PINHOLE", "SIMPLE_PINHOLE" or "OPENCV" (distortion `k1`, `k2`, `p1`, `p2`,
  `k3`; the images, and the depth with nearest neighbours, are undistorted with OpenCV to the
  same K), or absent: then, as nerfstudio's dataparser reads it, a perspective camera with
  whatever of `k1`, `k2`, `k3`, `p1`, `p2` the file gives, that is OPENCV (instant-ngp's COLMAP
  converter writes its `transforms.json` so: distortion and no `camera_model`). A PINHOLE
  model stated together with distortion contradicts itself and is refused, as are fisheye
  and other models (`UnsupportedCameraError`).
- `depth_file_path` per frame (on every frame or on none): a 16-bit (or 8-bit) PNG whose values
  times `depth_unit_scale_factor` (per frame or top level, metres per unit; default 0.001, mm,
  nerfstudio's default) are z-depth in metres, or a `.npy` of float depth (scale default 1.0,
  metres). 0, negative and non-finite values are invalid (0).
- `applied_transform` (nerfstudio writes it after COLMAP): information only. nerfstudio has
  already applied it to every `transform_matrix`, which is used as it is; it is kept in
  `Capture.applied_transform` and echoed in the outputs, never applied again.
- `rgbgrasp` (this project's optional key; `rgbgrasp_env.export` writes it): `workspace`
  (`lower`, `size`, metres) and `hand` ("panda" | "simulated"), the defaults of `from_images`.

Every problem is a `CaptureError` (a ValueError) of a named kind whose message says which frame
and why: `CaptureFormatError`, `MissingImageError`, `ImageSizeError`, `UnsupportedCameraError`,
`NotARotationError`, `DepthImageError`; and, once the workspace is known (`check_poses`),
`PoseNotMetricError` and `WorkspaceNotInViewError`.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from rgbgrasp_task.frames import cv_from_gl, intrinsic_cv_from_nerfstudio, project
from rgbgrasp_task.hand import HANDS
from rgbgrasp_task.workspace import Workspace

TRANSFORMS_FILE = "transforms.json"
DEFAULT_DEPTH_UNIT_SCALE = 0.001
"""Metres per unit of an integer depth image whose scale the capture does not state (mm)."""
ROTATION_TOLERANCE = 1e-3
"""Largest |R^T R - I| entry of a pose accepted as a rotation (then made exactly orthonormal):
poses printed with 6 decimals pass, a pose scaled by nerfstudio's auto-scale does not."""
MAX_CAMERA_DISTANCE_M = 2.0
"""A wrist camera is within an arm's reach of the workspace (a Panda reaches 0.855 m): a camera
farther than this from the workspace centre means the poses are not metric, or not in the
robot base frame."""
SUPPORTED_CAMERA_MODELS = ("PINHOLE", "SIMPLE_PINHOLE", "OPENCV")


class CaptureError(ValueError):
    """A capture folder (or arrays) the agent cannot use; `frame` (index in `frames`) and
    `file_path` say where, when the problem is one frame's."""

    def __init__(self, why: str, frame: int | None = None, file_path: str | None = None):
        where = "" if frame is None else f"frame {frame}"
        if file_path:
            where += f" ({file_path})" if where else file_path
        super().__init__(f"{where}: {why}" if where else why)
        self.frame, self.file_path, self.why = frame, file_path, why


class CaptureFormatError(CaptureError):
    """transforms.json is missing, not JSON, or lacks what it must hold."""


class MissingImageError(CaptureError):
    """A frame's image (or depth image) is not there or cannot be read."""


class ImageSizeError(CaptureError):
    """A frame's image is not the size it states, or not the size of the other frames."""


class UnsupportedCameraError(CaptureError):
    """A camera model this reader does not undistort (fisheye, ...)."""


class NotARotationError(CaptureError):
    """A frame's transform_matrix is not a rigid pose (rotation + translation)."""


class DepthImageError(CaptureError):
    """Depth images that cannot be used (on some frames only, wrong kind, bad scale)."""


class PoseNotMetricError(CaptureError):
    """A camera farther from the workspace than a wrist camera can be: poses not in metres or
    not in the robot base frame."""


class WorkspaceNotInViewError(CaptureError):
    """A camera that does not look at the workspace."""


@dataclass
class Capture:
    """A capture folder read into this project's conventions."""

    rgb: np.ndarray
    """(V, H, W, 3) uint8 views."""
    cam2world_cv: np.ndarray
    """(V, 4, 4) OpenCV camera-to-world poses `T_world_cam`, metres, the frame of the capture's
    poses (which must be the robot base frame)."""
    intrinsic_cv: np.ndarray
    """(3, 3) K in pixels, pixel (0, 0) the centre of the top-left pixel."""
    depth: np.ndarray | None = None
    """(V, H, W) float32 z-depth in metres, 0 = invalid; None without depth images."""
    file_paths: list[str] = field(default_factory=list)
    """Each frame's `file_path` as written."""
    folder: Path | None = None
    """The folder read (None for arrays)."""
    workspace: Workspace | None = None
    """The `rgbgrasp.workspace` the capture states, or None."""
    hand: str | None = None
    """The `rgbgrasp.hand` the capture states, or None."""
    applied_transform: np.ndarray | None = None
    """nerfstudio's `applied_transform` as found (already in the poses; never applied)."""
    notes: list[str] = field(default_factory=list)
    """What the reader did to the data on the way (resampled, undistorted, ...)."""

    @property
    def image_size(self) -> tuple[int, int]:
        """(H, W), pixels."""
        return int(self.rgb.shape[1]), int(self.rgb.shape[2])

    def observation(self) -> dict[str, np.ndarray]:
        """The environment-style observation the agent reads (`sensor_depth` with depth)."""
        obs = {
            "rgb": self.rgb,
            "cam2world_cv": self.cam2world_cv,
            "intrinsic_cv": self.intrinsic_cv,
        }
        if self.depth is not None:
            obs["sensor_depth"] = self.depth
        return obs


def read_capture(folder: str | Path, depth_unit_scale: float | None = None) -> Capture:
    """Read and check the capture in `folder` (its transforms.json, images, depth images).

    Args:
        folder: the folder holding transforms.json.
        depth_unit_scale: metres per depth-image unit, overriding what the capture states.

    Raises a `CaptureError` subclass naming the frame and why (see the module docstring).
    The poses are checked to be rigid here; against the workspace by `check_poses`.
    """
    folder = Path(folder)
    meta = _load_transforms(folder)
    frames = meta.get("frames")
    if not isinstance(frames, list) or not frames:
        raise CaptureFormatError(f"{TRANSFORMS_FILE} has no 'frames' list (or it is empty)")
    rgbgrasp = meta.get("rgbgrasp") or {}
    if not isinstance(rgbgrasp, dict):
        raise CaptureFormatError("'rgbgrasp' must be an object with 'workspace' and 'hand'")
    workspace, hand = _workspace(rgbgrasp.get("workspace")), _hand_name(rgbgrasp.get("hand"))
    notes: list[str] = []
    images, poses, intrinsics, paths, depths = [], [], [], [], []
    for i, frame in enumerate(frames):
        if not isinstance(frame, dict):
            raise CaptureFormatError("is not an object", i)
        path = frame.get("file_path")
        if not isinstance(path, str) or not path:
            raise CaptureFormatError("has no 'file_path'", i)
        paths.append(path)
        poses.append(_pose(frame.get("transform_matrix"), i, path))
        image = _read_rgb(folder, path, i, notes)
        h, w = image.shape[:2]
        k, dist, model = _frame_camera(meta, frame, w, h, i, path)
        intrinsics.append((k, dist, model))
        images.append(image)
        depths.append(_read_depth(folder, meta, frame, (h, w), i, path, depth_unit_scale))
    _check_sizes(images, paths)
    has_depth = [d is not None for d in depths]
    if any(has_depth) and not all(has_depth):
        missing = [i for i, d in enumerate(has_depth) if not d]
        raise DepthImageError(
            f"'depth_file_path' is on some frames only; frames without it: {missing}. Give "
            "every frame a depth image, or none"
        )
    k_ref = intrinsics[0][0]
    resampled = []
    for i, (k, dist, model) in enumerate(intrinsics):
        if np.any(dist != 0.0):
            images[i], depths[i] = _undistort(images[i], depths[i], k, dist)
            notes.append(f"frame {i}: undistorted ({model} {dist.tolist()})")
        if not np.allclose(k, k_ref, rtol=1e-9, atol=1e-9):
            images[i], depths[i] = _resample(images[i], depths[i], k, k_ref)
            resampled.append(i)
    if resampled:
        notes.append(f"frames {resampled}: resampled to frame 0's intrinsics")
    applied = meta.get("applied_transform")
    if applied is not None:
        notes.append(
            "applied_transform present: already in every transform_matrix (nerfstudio applied "
            "it), used as it is, not applied again"
        )
    return Capture(
        rgb=np.stack(images),
        cam2world_cv=np.stack(poses),
        intrinsic_cv=k_ref,
        depth=np.stack(depths) if all(has_depth) else None,
        file_paths=paths,
        folder=folder,
        workspace=workspace,
        hand=hand,
        applied_transform=None if applied is None else np.asarray(applied, dtype=float),
        notes=notes,
    )


def check_poses(
    cam2world_cv: np.ndarray,
    intrinsic_cv: np.ndarray,
    image_size: tuple[int, int],
    workspace: Workspace,
    file_paths: list[str] | None = None,
) -> None:
    """Check that every camera could be a wrist camera looking at `workspace`: within
    `MAX_CAMERA_DISTANCE_M` of its centre (else `PoseNotMetricError`), the centre in front of it
    (else `WorkspaceNotInViewError`, with the likely cause: OpenCV poses given as OpenGL), and
    some of the workspace box inside its image (else `WorkspaceNotInViewError`)."""
    h, w = image_size
    centre = workspace.center
    grid = np.stack(
        np.meshgrid(
            *[
                np.linspace(lo, hi, 5)
                for lo, hi in zip(workspace.lower, workspace.upper, strict=True)
            ]
        ),
        -1,
    ).reshape(-1, 3)
    for i, T in enumerate(np.asarray(cam2world_cv, dtype=float)):
        path = file_paths[i] if file_paths else None
        distance = float(np.linalg.norm(T[:3, 3] - centre))
        if distance > MAX_CAMERA_DISTANCE_M:
            raise PoseNotMetricError(
                f"the camera is {distance:.2f} away from the workspace centre "
                f"{np.round(centre, 3).tolist()}, more than {MAX_CAMERA_DISTANCE_M} m: the poses "
                "must be metric (metres; COLMAP's are up to scale, nerfstudio's auto-scaled ones "
                "are not metres) and in the robot base frame, the frame of --workspace",
                i,
                path,
            )
        z_centre = float(project(centre[None], T, intrinsic_cv)[0, 2])
        if z_centre <= 0.0:
            raise WorkspaceNotInViewError(
                "the workspace centre is behind the camera: transform_matrix must be OpenGL "
                "camera-to-world (the camera looks down its -z), and OpenCV poses (looking down "
                "+z) or world-to-camera matrices give this; or the workspace is not where the "
                "cameras look",
                i,
                path,
            )
        uvz = project(grid, T, intrinsic_cv)
        inside = (
            (uvz[:, 2] > 0)
            & (uvz[:, 0] >= -0.5)
            & (uvz[:, 0] <= w - 0.5)
            & (uvz[:, 1] >= -0.5)
            & (uvz[:, 1] <= h - 0.5)
        )
        if not inside.any():
            raise WorkspaceNotInViewError(
                f"no part of the workspace {list(workspace.lower)} + {workspace.size} m is in "
                "the image: the camera does not look at it (wrong workspace, or poses in another "
                "frame than the robot base's)",
                i,
                path,
            )


def check_arrays(
    rgb: np.ndarray,
    cam2world_cv: np.ndarray,
    intrinsic_cv: np.ndarray,
    depth: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
    """Checked copies of posed views given as arrays: rgb (V, H, W, 3) uint8, OpenCV poses
    (V, 4, 4) whose rotations are made exactly orthonormal, K (3, 3), depth (V, H, W) float32
    metres or None; a `CaptureError` naming the frame otherwise."""
    rgb = np.asarray(rgb)
    if rgb.ndim != 4 or rgb.shape[-1] != 3 or rgb.dtype != np.uint8:
        raise ImageSizeError(f"rgb must be (V, H, W, 3) uint8, got {rgb.shape} {rgb.dtype}")
    poses = np.asarray(cam2world_cv, dtype=float)
    if poses.shape != (len(rgb), 4, 4):
        raise CaptureFormatError(f"cam2world_cv must be ({len(rgb)}, 4, 4), got {poses.shape}")
    poses = np.stack([_rigid(T, i, None) for i, T in enumerate(poses)])
    k = np.asarray(intrinsic_cv, dtype=float)
    if k.shape != (3, 3) or not np.all(np.isfinite(k)) or k[0, 0] <= 0 or k[1, 1] <= 0:
        raise CaptureFormatError(f"intrinsic_cv must be a 3x3 K with positive focals, got {k}")
    if depth is not None:
        depth = np.asarray(depth, dtype=np.float32)
        if depth.shape != rgb.shape[:3]:
            raise ImageSizeError(f"depth must be {rgb.shape[:3]} like rgb, got {depth.shape}")
        depth = np.where(np.isfinite(depth) & (depth > 0), depth, 0.0).astype(np.float32)
    return rgb, poses, k, depth


# -- internals -----------------------------------------------------------------------------------


def _load_transforms(folder: Path) -> dict[str, Any]:
    path = folder / TRANSFORMS_FILE
    if not folder.is_dir():
        raise CaptureFormatError(f"{folder} is not a folder")
    if not path.is_file():
        raise CaptureFormatError(f"{folder} has no {TRANSFORMS_FILE}")
    try:
        meta = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise CaptureFormatError(f"{path} is not JSON: {error}") from None
    if not isinstance(meta, dict):
        raise CaptureFormatError(f"{path} must hold a JSON object")
    return meta


def _rigid(T: np.ndarray, i: int, path: str | None) -> np.ndarray:
    """A rigid 4x4 pose (rotation re-orthonormalised), or `NotARotationError`."""
    if not np.all(np.isfinite(T)):
        raise NotARotationError("the pose holds NaN or inf", i, path)
    if not np.allclose(T[3], [0.0, 0.0, 0.0, 1.0], atol=1e-6):
        raise NotARotationError(
            f"the pose's last row is {T[3].tolist()}, not [0, 0, 0, 1]", i, path
        )
    r = T[:3, :3]
    error = float(np.max(np.abs(r.T @ r - np.eye(3))))
    det = float(np.linalg.det(r))
    if error > ROTATION_TOLERANCE or det <= 0.0:
        scales = np.round(np.linalg.norm(r, axis=0), 4).tolist()
        raise NotARotationError(
            f"the pose's 3x3 block is not a rotation (|R^T R - I| = {error:.3g}, det = {det:.3g}, "
            f"column lengths {scales}): a scaled or mirrored pose is not a camera pose in metres",
            i,
            path,
        )
    out = np.array(T, dtype=float)
    if error > 1e-12:  # rounded digits: the nearest rotation (an exact one is kept bit for bit)
        u, _, vt = np.linalg.svd(r)
        out[:3, :3] = u @ vt
    out[3] = [0.0, 0.0, 0.0, 1.0]
    return out


def _pose(value: Any, i: int, path: str) -> np.ndarray:
    """`transform_matrix` (OpenGL camera-to-world) -> checked OpenCV camera-to-world."""
    try:
        m = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise NotARotationError("transform_matrix is not a matrix of numbers", i, path) from None
    if m.shape == (3, 4):
        m = np.vstack([m, [0.0, 0.0, 0.0, 1.0]])
    if m.shape != (4, 4):
        raise NotARotationError(f"transform_matrix must be 4x4 (or 3x4), got {m.shape}", i, path)
    # The one conversion between the capture's camera convention and ours.
    return cv_from_gl(_rigid(m, i, path))


def _resolve(folder: Path, path: str) -> Path:
    full = folder / path
    if not full.exists() and not full.suffix:
        full = full.with_suffix(".png")  # the Blender format leaves the suffix out
    return full


def _read_rgb(folder: Path, path: str, i: int, notes: list[str]) -> np.ndarray:
    full = _resolve(folder, path)
    if not full.is_file():
        raise MissingImageError(f"no image at {full}", i, path)
    image = cv2.imread(str(full), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise MissingImageError(f"{full} cannot be read as an image", i, path)
    if image.dtype != np.uint8:
        raise ImageSizeError(f"the image is {image.dtype}; 8-bit images are needed", i, path)
    if image.ndim == 2:
        image = np.repeat(image[..., None], 3, axis=-1)
    elif image.shape[2] == 4:
        image = image[..., :3]  # BGRA -> BGR
        notes.append(f"frame {i}: alpha channel dropped (the agent reads RGB only)")
    return np.ascontiguousarray(image[..., ::-1])  # OpenCV reads BGR


def _number(meta: dict, frame: dict, key: str) -> float | None:
    value = frame.get(key, meta.get(key))
    return None if value is None else float(value)


def _frame_camera(
    meta: dict, frame: dict, w: int, h: int, i: int, path: str
) -> tuple[np.ndarray, np.ndarray, str]:
    """(K (OpenCV pixel centres), OpenCV distortion (k1, k2, p1, p2, k3), model) of a frame,
    after checking its stated size against the image's (`ImageSizeError`)."""
    stated_w, stated_h = _number(meta, frame, "w"), _number(meta, frame, "h")
    if (stated_w is not None and int(stated_w) != w) or (
        stated_h is not None and int(stated_h) != h
    ):
        raise ImageSizeError(
            f"the image is {w}x{h} (w x h) but the capture states w={stated_w:g}, h={stated_h:g}"
            if stated_w is not None and stated_h is not None
            else f"the image is {w}x{h} (w x h), not the size the capture states",
            i,
            path,
        )
    stated_model = frame.get("camera_model", meta.get("camera_model"))
    # No model: a perspective camera with the distortion given, as nerfstudio reads it.
    model = "OPENCV" if stated_model is None else str(stated_model).upper()
    if model not in SUPPORTED_CAMERA_MODELS:
        raise UnsupportedCameraError(
            f"camera_model {model!r} is not supported (only {SUPPORTED_CAMERA_MODELS}): "
            "undistort the images to a pinhole camera first",
            i,
            path,
        )
    fl_x = _number(meta, frame, "fl_x")
    if fl_x is None and _number(meta, frame, "camera_angle_x") is not None:
        fl_x = 0.5 * w / np.tan(0.5 * _number(meta, frame, "camera_angle_x"))
    if fl_x is None:
        raise CaptureFormatError("no focal length: give 'fl_x' (and 'fl_y') in pixels", i, path)
    fl_y = _number(meta, frame, "fl_y") or fl_x
    cx = _number(meta, frame, "cx")
    cy = _number(meta, frame, "cy")
    cx = 0.5 * w if cx is None else cx
    cy = 0.5 * h if cy is None else cy
    if not (np.isfinite([fl_x, fl_y, cx, cy]).all() and fl_x > 0 and fl_y > 0):
        raise CaptureFormatError(f"bad intrinsics fl_x={fl_x}, fl_y={fl_y}", i, path)
    coeffs = {k: _number(meta, frame, k) or 0.0 for k in ("k1", "k2", "p1", "p2", "k3", "k4")}
    if model != "OPENCV" and any(coeffs.values()):
        raise UnsupportedCameraError(
            f"camera_model {model} has no distortion, yet distortion is given (leave "
            "camera_model out, or give OPENCV, to have it undistorted)",
            i,
            path,
        )
    if coeffs["k4"]:
        raise UnsupportedCameraError(
            "distortion k4 is not supported (OPENCV: k1-k3, p1, p2)", i, path
        )
    dist = np.array([coeffs[k] for k in ("k1", "k2", "p1", "p2", "k3")])
    if stated_model is None:
        model = "OPENCV, camera_model absent"
    return intrinsic_cv_from_nerfstudio(fl_x, fl_y, cx, cy), dist, model


def _check_sizes(images: list[np.ndarray], paths: list[str]) -> None:
    h, w = images[0].shape[:2]
    for i, image in enumerate(images):
        if image.shape[:2] != (h, w):
            raise ImageSizeError(
                f"the image is {image.shape[1]}x{image.shape[0]} (w x h), frame 0's is {w}x{h}: "
                "every view must have the same size",
                i,
                paths[i],
            )


def _read_depth(
    folder: Path,
    meta: dict,
    frame: dict,
    size: tuple[int, int],
    i: int,
    path: str,
    scale_override: float | None,
) -> np.ndarray | None:
    depth_path = frame.get("depth_file_path")
    if depth_path is None:
        return None
    full = _resolve(folder, str(depth_path))
    if not full.is_file():
        raise MissingImageError(f"no depth image at {full}", i, str(depth_path))
    if full.suffix == ".npy":
        raw = np.load(full).astype(np.float64)
        default_scale = 1.0
    else:
        image = cv2.imread(str(full), cv2.IMREAD_UNCHANGED)
        if image is None:
            raise MissingImageError(f"{full} cannot be read as an image", i, str(depth_path))
        if image.ndim != 2:
            raise DepthImageError(
                f"the depth image has {image.shape[2]} channels; one is needed", i, str(depth_path)
            )
        raw = image.astype(np.float64)
        default_scale = 1.0 if image.dtype.kind == "f" else DEFAULT_DEPTH_UNIT_SCALE
    if raw.shape != size:
        raise ImageSizeError(
            f"the depth image is {raw.shape[1]}x{raw.shape[0]} (w x h), its image "
            f"{size[1]}x{size[0]}",
            i,
            str(depth_path),
        )
    stated = _number(meta, frame, "depth_unit_scale_factor")
    scale = scale_override if scale_override is not None else stated
    scale = default_scale if scale is None else scale
    if not (np.isfinite(scale) and scale > 0):
        raise DepthImageError(f"depth_unit_scale_factor must be positive, got {scale}", i, path)
    depth = raw * scale
    return np.where(np.isfinite(depth) & (depth > 0), depth, 0.0).astype(np.float32)


def _undistort(
    image: np.ndarray, depth: np.ndarray | None, k: np.ndarray, dist: np.ndarray
) -> tuple[np.ndarray, np.ndarray | None]:
    h, w = image.shape[:2]
    maps = cv2.initUndistortRectifyMap(k, dist, None, k, (w, h), cv2.CV_32FC1)
    out = cv2.remap(image, *maps, cv2.INTER_LINEAR)
    if depth is not None:
        depth = cv2.remap(depth, *maps, cv2.INTER_NEAREST)
    return out, depth


def _resample(
    image: np.ndarray, depth: np.ndarray | None, k: np.ndarray, k_ref: np.ndarray
) -> tuple[np.ndarray, np.ndarray | None]:
    """The view as a camera with `k_ref` at the same pose would see it (pixels outside black)."""
    h, w = image.shape[:2]
    homography = k_ref @ np.linalg.inv(k)
    out = cv2.warpPerspective(image, homography, (w, h), flags=cv2.INTER_LINEAR)
    if depth is not None:
        depth = cv2.warpPerspective(depth, homography, (w, h), flags=cv2.INTER_NEAREST)
    return out, depth


def _workspace(value: Any) -> Workspace | None:
    if value is None:
        return None
    try:
        return Workspace(tuple(value["lower"]), value.get("size", 0.30))
    except (KeyError, TypeError, ValueError) as error:
        raise CaptureFormatError(
            f"rgbgrasp.workspace must be {{'lower': [x, y, z], 'size': s}} in metres: {error}"
        ) from None


def _hand_name(value: Any) -> str | None:
    if value is None:
        return None
    if value not in HANDS:
        raise CaptureFormatError(f"rgbgrasp.hand must be one of {sorted(HANDS)}, got {value!r}")
    return str(value)
