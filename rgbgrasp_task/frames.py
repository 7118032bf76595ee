"""Camera frames: look-at poses, projection, back-projection, and the conversions between the
OpenCV camera convention this project uses and MuJoCo's and OpenGL's.

Conventions (design notes, section 2): a camera pose is `T_world_cam`, a 4x4 camera-to-world
matrix in the OpenCV convention (x right, y down, z forward), metres; intrinsics are a 3x3 `K` in
pixels, pixel (0, 0) the centre of the top-left pixel. MuJoCo and OpenGL cameras (nerfstudio's
`transform_matrix` too) look down their -z axis with y up; `cv_from_gl` and `gl_from_cv` are the
only places that flip between the two (the flip is its own inverse).
"""

from __future__ import annotations

import numpy as np

_FLIP_YZ = np.diag([1.0, -1.0, -1.0])


def gl_from_cv(R_or_T: np.ndarray) -> np.ndarray:
    """A camera rotation (3, 3) or pose (4, 4) in the OpenCV convention -> OpenGL / MuJoCo."""
    m = np.array(R_or_T, dtype=float)
    m[..., :3, :3] = m[..., :3, :3] @ _FLIP_YZ
    return m


def cv_from_gl(R_or_T: np.ndarray) -> np.ndarray:
    """A camera rotation (3, 3) or pose (4, 4) in the OpenGL / MuJoCo convention -> OpenCV."""
    return gl_from_cv(R_or_T)


def look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray = (0.0, 0.0, 1.0)) -> np.ndarray:
    """`T_world_cam` (OpenCV) of a camera at `eye` looking at `target`, image top towards `up`.

    Raises ValueError when eye and target coincide or the view is parallel to `up` (pass
    another `up` then: the image's roll is undefined).
    """
    eye = np.asarray(eye, dtype=float)
    forward = np.asarray(target, dtype=float) - eye
    norm = np.linalg.norm(forward)
    if norm < 1e-9:
        raise ValueError("look_at: eye and target coincide")
    z = forward / norm
    x = np.cross(z, np.asarray(up, dtype=float))
    if np.linalg.norm(x) < 1e-9:
        raise ValueError("look_at: viewing direction is parallel to `up`; pass another up vector")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, eye
    return T


def project(points_world: np.ndarray, T_world_cam: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Project (N, 3) world points to (N, 3) rows (u, v, z): pixel coordinates, z-depth (m)."""
    p = np.asarray(points_world, dtype=float)
    T_cam_world = np.linalg.inv(T_world_cam)
    pc = p @ T_cam_world[:3, :3].T + T_cam_world[:3, 3]
    uv = pc[:, :2] / pc[:, 2:3] * [K[0, 0], K[1, 1]] + [K[0, 2], K[1, 2]]
    return np.concatenate([uv, pc[:, 2:3]], axis=1)


def strided_intrinsics(K: np.ndarray, stride: int) -> np.ndarray:
    """Intrinsics of the image made of the pixels (stride * i, stride * j) of an image with `K`
    (what `depth[::stride, ::stride]` is): focal lengths and principal point divided by stride."""
    if stride < 1:
        raise ValueError(f"stride must be >= 1, got {stride}")
    k = np.array(K, dtype=float)
    k[:2, :] /= stride
    k[2] = [0.0, 0.0, 1.0]
    return k


def backproject(
    depth_m: np.ndarray, T_world_cam: np.ndarray, K: np.ndarray, stride: int = 1
) -> np.ndarray:
    """World points (N, 3) of the valid (> 0) pixels of a z-depth map (h, w) in metres, taken at
    pixels (stride * i, stride * j) of an OpenCV camera with intrinsics `K`; row-major order."""
    h, w = depth_m.shape
    v, u = np.mgrid[0:h, 0:w].astype(np.float64) * stride
    valid = depth_m > 0
    z = depth_m[valid].astype(np.float64)
    x_cam = np.stack(
        [(u[valid] - K[0, 2]) / K[0, 0] * z, (v[valid] - K[1, 2]) / K[1, 1] * z, z], -1
    )
    return x_cam @ T_world_cam[:3, :3].T + T_world_cam[:3, 3]


NERFSTUDIO_PIXEL_CENTER = 0.5
"""Where nerfstudio's (and COLMAP's, instant-ngp's) intrinsics put the centre of the top-left
pixel; this project's K puts it at 0."""


def intrinsic_cv_from_nerfstudio(fl_x: float, fl_y: float, cx: float, cy: float) -> np.ndarray:
    """This project's 3x3 K (pixel (0, 0) the top-left pixel's centre) of nerfstudio's
    intrinsics `fl_x, fl_y, cx, cy` (that centre at (0.5, 0.5)), pixels."""
    c = NERFSTUDIO_PIXEL_CENTER
    return np.array([[fl_x, 0.0, cx - c], [0.0, fl_y, cy - c], [0.0, 0.0, 1.0]])


def nerfstudio_from_intrinsic_cv(K: np.ndarray) -> dict[str, float]:
    """nerfstudio's `fl_x, fl_y, cx, cy` of this project's K (the inverse of
    `intrinsic_cv_from_nerfstudio`)."""
    k = np.asarray(K, dtype=float)
    c = NERFSTUDIO_PIXEL_CENTER
    return {
        "fl_x": float(k[0, 0]),
        "fl_y": float(k[1, 1]),
        "cx": float(k[0, 2]) + c,
        "cy": float(k[1, 2]) + c,
    }
