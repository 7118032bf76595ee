"""Analytic tabletop scenes rendered by ray casting, for tests and benchmarks without the simulator.

A scene is a textured table plane (z = 0) with textured boxes (yawed) and spheres on it, lit by one
directional light plus ambient. ``render`` returns exact RGB and z-depth for any OpenCV camera, so
tests can check reconstructed depth against ground truth. The approach views are the
environment's approach arc (`rgbgrasp_task.approach`, one definition for both); `circle` gives
views on a circle of a view range.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from rgbgrasp_task.approach import ApproachArc, approach_arc_poses
from rgbgrasp_task.frames import look_at

from .views import Views


@dataclass(frozen=True)
class SceneBox:
    """A box resting anywhere, yawed about world z."""

    center: tuple[float, float, float]
    """Centre (m)."""
    half: tuple[float, float, float]
    """Half extents (m) in the box frame."""
    yaw: float
    """Rotation about z (rad)."""
    color: tuple[float, float, float]
    """Base colour in [0, 1]."""


@dataclass(frozen=True)
class SceneSphere:
    center: tuple[float, float, float]
    """Centre (m)."""
    radius: float
    """Radius (m)."""
    color: tuple[float, float, float]
    """Base colour in [0, 1]."""


@dataclass(frozen=True)
class Scene:
    boxes: tuple[SceneBox, ...] = ()
    """Boxes in the scene."""
    spheres: tuple[SceneSphere, ...] = ()
    """Spheres in the scene."""
    light: tuple[float, float, float] = (0.3, -0.4, 0.87)
    """Direction towards the light (world)."""
    table_color: tuple[float, float, float] = field(default=(0.55, 0.45, 0.35))
    """Base colour of the table."""


def _texture(p: np.ndarray, base: np.ndarray, freq: float) -> np.ndarray:
    """Procedural texture (N, 3) at points (N, 3): checker times a two-frequency pattern."""
    # the offset keeps flat faces (the table at z = 0) off cell boundaries, where rounding noise
    # of the hit point would flip the checker from pixel to pixel
    q = p * freq + 0.377
    checker = (np.floor(q[:, 0]) + np.floor(q[:, 1]) + np.floor(q[:, 2])) % 2
    wave = 0.5 + 0.5 * np.sin(p[:, 0] * freq * 2.1 + 2 * np.sin(p[:, 1] * freq * 1.7)) * np.cos(
        p[:, 2] * freq * 1.9
    )
    shade = 0.55 + 0.3 * checker + 0.15 * wave
    return base[None, :] * shade[:, None]


def render(
    scene: Scene, cam2world_cv: np.ndarray, intrinsic_cv: np.ndarray, height: int, width: int
) -> tuple[np.ndarray, np.ndarray]:
    """RGB (H, W, 3) uint8 and z-depth (H, W) float32 in metres (0 where nothing is hit)."""
    v, u = np.mgrid[0:height, 0:width].astype(np.float64)
    k = intrinsic_cv
    d_cam = np.stack([(u - k[0, 2]) / k[0, 0], (v - k[1, 2]) / k[1, 1], np.ones_like(u)], -1)
    d_cam = d_cam.reshape(-1, 3)
    rot, o = cam2world_cv[:3, :3], cam2world_cv[:3, 3]
    d = d_cam @ rot.T  # (N, 3), t along d is camera z-depth
    n_rays = d.shape[0]
    t_best = np.full(n_rays, np.inf)
    normal = np.zeros((n_rays, 3))
    color = np.zeros((n_rays, 3))
    freq = np.zeros(n_rays)

    def take(t: np.ndarray, nrm: np.ndarray, col: np.ndarray, f: float) -> None:
        closer = (t > 1e-6) & (t < t_best)
        t_best[closer] = t[closer]
        normal[closer] = nrm[closer] if nrm.ndim == 2 else nrm
        color[closer] = col
        freq[closer] = f

    with np.errstate(divide="ignore", invalid="ignore"):
        t_plane = np.where(d[:, 2] < -1e-9, -o[2] / d[:, 2], np.inf)
    take(t_plane, np.array([0.0, 0.0, 1.0]), np.asarray(scene.table_color), 12.0)

    for b in scene.boxes:
        c, s = np.cos(b.yaw), np.sin(b.yaw)
        r = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        ol = (o - np.asarray(b.center)) @ r
        dl = d @ r
        half = np.asarray(b.half)
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / np.where(np.abs(dl) < 1e-12, 1e-12, dl)
            t0, t1 = (-half - ol) * inv, (half - ol) * inv
        tmin = np.minimum(t0, t1)
        t_in, t_out = tmin.max(-1), np.maximum(t0, t1).min(-1)
        hit = (t_out > t_in) & (t_in > 0)
        axis = tmin.argmax(-1)
        nl = np.zeros((n_rays, 3))
        nl[np.arange(n_rays), axis] = -np.sign(dl[np.arange(n_rays), axis])
        take(np.where(hit, t_in, np.inf), nl @ r.T, np.asarray(b.color), 30.0)

    for sp in scene.spheres:
        oc = o - np.asarray(sp.center)
        a = (d * d).sum(-1)
        bq = 2 * (d @ oc)
        cq = oc @ oc - sp.radius**2
        disc = bq * bq - 4 * a * cq
        with np.errstate(invalid="ignore"):
            t = np.where(disc > 0, (-bq - np.sqrt(np.maximum(disc, 0))) / (2 * a), np.inf)
        p = o + d * np.where(np.isfinite(t), t, 0)[:, None]
        nrm = (p - np.asarray(sp.center)) / sp.radius
        take(t, nrm, np.asarray(sp.color), 40.0)

    hit = np.isfinite(t_best)
    p = o + d * np.where(hit, t_best, 0)[:, None]
    light = np.asarray(scene.light) / np.linalg.norm(scene.light)
    lambert = 0.45 + 0.55 * np.clip(normal @ light, 0.0, 1.0)
    rgb = np.zeros((n_rays, 3))
    for f in np.unique(freq[hit]):
        m = hit & (freq == f)
        rgb[m] = _texture(p[m], np.ones(3), f) * color[m] * lambert[m, None]
    rgb[~hit] = (0.75, 0.8, 0.85)
    depth = np.where(hit, t_best, 0.0).astype(np.float32)
    img = (np.clip(rgb, 0, 1) * 255 + 0.5).astype(np.uint8)
    return img.reshape(height, width, 3), depth.reshape(height, width)


def random_scene(
    seed: int, num_objects: int = 5, lower=(0.30, -0.15, 0.0), size: float = 0.30
) -> Scene:
    """A pile-like scene: boxes and spheres of 3-8 cm scattered inside the workspace's footprint."""
    rng = np.random.default_rng(seed)
    lo = np.asarray(lower, dtype=float)
    boxes, spheres = [], []
    for _ in range(num_objects):
        xy = lo[:2] + size * (0.2 + 0.6 * rng.random(2))
        color = tuple(0.35 + 0.65 * rng.random(3))
        if rng.random() < 0.65:
            half = tuple(0.015 + 0.025 * rng.random(3))
            boxes.append(
                SceneBox((xy[0], xy[1], half[2]), half, float(rng.uniform(0, np.pi)), color)
            )
        else:
            r = float(0.015 + 0.02 * rng.random())
            spheres.append(SceneSphere((xy[0], xy[1], r), r, color))
    return Scene(tuple(boxes), tuple(spheres))


def intrinsics(width: int, height: int, fov_y_deg: float = 60.0) -> np.ndarray:
    """A (3, 3) pinhole matrix with square pixels and a centred principal point
    (OpenCV: pixel centres at integer coordinates)."""
    f = 0.5 * height / np.tan(np.deg2rad(fov_y_deg) / 2)
    return np.array([[f, 0, (width - 1) / 2], [0, f, (height - 1) / 2], [0, 0, 1.0]])


def approach_arc(
    center: np.ndarray, num_views: int = 12, arc: ApproachArc | None = None
) -> np.ndarray:
    """(V, 4, 4) `T_world_cam` (OpenCV) on the approach arc about the table point `center`.

    The same geometry as the environment's "approach" trajectory without its random azimuth
    shift: `rgbgrasp_task.approach.approach_arc_poses(center, num_views, arc)`, where `center`
    is the (3,) world point of the table top below the scene centre (the default
    `Workspace().table_center` is (0.45, 0, 0)) and `arc` is by default (None) the
    environment's arc, `ApproachArc()`.
    """
    arc = ApproachArc() if arc is None else arc
    return approach_arc_poses(np.asarray(center, dtype=float), num_views, arc)


def circle(
    center: np.ndarray,
    num_views: int = 12,
    view_range_deg: float = 360.0,
    radius: float = 0.35,
    height: float = 0.45,
    start_deg: float = 180.0,
) -> np.ndarray:
    """(V, 4, 4) poses on a circle of `view_range_deg` at constant height, looking at the centre."""
    span = np.deg2rad(view_range_deg)
    if view_range_deg >= 360.0:
        angles = np.deg2rad(start_deg) + np.linspace(0, span, num_views, endpoint=False)
    else:
        angles = np.deg2rad(start_deg) + np.linspace(-span / 2, span / 2, num_views)
    c = np.asarray(center, dtype=float)
    eyes = np.stack(
        [
            c[0] + radius * np.cos(angles),
            c[1] + radius * np.sin(angles),
            np.full_like(angles, height),
        ],
        -1,
    )
    return np.stack([look_at(e, c) for e in eyes])


def render_views(
    scene: Scene, cam2world_cv: np.ndarray, intrinsic_cv: np.ndarray, height: int, width: int
) -> tuple[Views, np.ndarray]:
    """Views and ground-truth z-depth (V, H, W) of a scene from the given poses."""
    out = [render(scene, p, intrinsic_cv, height, width) for p in cam2world_cv]
    rgb = np.stack([o[0] for o in out])
    depth = np.stack([o[1] for o in out])
    return Views(rgb, cam2world_cv, intrinsic_cv), depth
