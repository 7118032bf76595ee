"""What a grasp detector is: the `GraspDetector` protocol, and the validation of a point cloud
handed to a detector that works on clouds.

A detector takes the `SceneEstimate` of one observation (`grasping.scene`: the cleaned cloud,
built lazily on first access; the depth maps it came from with their cameras; the workspace; the
hand that executes the grasps) and returns grasps ranked best first. The agent never imports the
environment package: everything here is in the world frame (z up, table top at the workspace's
lower z), metres.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from rgbgrasp_agent.grasping.scene import SceneEstimate
from rgbgrasp_task.grasp import Grasp


@runtime_checkable
class GraspDetector(Protocol):
    """Scene estimate in, ranked grasps out.

    What a detector receives (`SceneEstimate`; world frame, metres):

    - `scene.depth_maps(stride)`: `{view index: (ceil(H / stride), ceil(W / stride)) float32
      z-depth}` for the views the reconstruction estimates, which need not be all of them
      (`rgbd-single` gives the last view only; the NeRF, `rgbd-fused` and `gt-depth` every
      view). 0 marks a pixel without an estimate; a map never holds NaN, an infinity or a
      negative value (the scene turns those of a user's reconstruction into 0).
    - `scene.cam2world_cv[i]`: view i's OpenCV camera-to-world pose `T_world_cam` (x right,
      y down, z forward). `scene.intrinsics(stride)`: the one (3, 3) K, pixels, that every
      view shares (the environment has one wrist camera; a capture folder's frames are
      resampled to its first frame's K), at that stride. Pixel (0, 0) is the centre of the
      top-left pixel: the map's entry [i, j] is the depth along the ray through
      `K^-1 (j, i, 1)`, as `rgbgrasp_task.frames.backproject` reads it (nerfstudio, COLMAP and
      instant-ngp put that centre at (0.5, 0.5): `frames.intrinsic_cv_from_nerfstudio`).
    - `scene.cloud`: the cleaned cloud of those maps in the workspace, built on first access
      (a detector that reads only the depth maps never pays for it); `scene.rgb`,
      `scene.workspace`, `scene.hand` (plan with its boxes; the agent's selection checks its
      opening).

    What it returns: `Grasp` records (`rgbgrasp_task.grasp`), best first. The agent's default
    rule (`rgbgrasp_agent.policy.select_best_feasible`) executes the highest-scored feasible
    one: the TCP pose `T_world_tcp` and `width` are what the robot executes; `Grasp.depth` is
    information only (`from_images` writes it), read by neither the selection nor the
    environment.

    What the records keep of it: a run directory stores each policy's record
    (`rgbgrasp_task.config_record`), which holds the detector's class and every public
    attribute, recursively (arrays, tensors and long lists of numbers by a SHA-256 of their
    values), and refuses a resume when it changed. Name attributes that are state rather than
    configuration (counters, caches, timings) in a class attribute,
    `record_excludes = ("last_counts",)`, or define `config_record()` to return the JSON that
    says what the detector is.
    """

    def detect(self, scene: SceneEstimate, *, seed: int | None = None) -> list[Grasp]:
        """Grasps on the scene, best first; an empty list when nothing is graspable.

        Args:
            scene: the observation's reconstruction (see the class docstring).
            seed: seeds any sampling; the same inputs and seed must give the same grasps
                (`rgbgrasp-decisions verify` replays decisions on it). The agent
                (`GraspingAgent`) passes its `detect_seed`, 0, on every call, so a detector's
                own choice for `seed=None` (a random draw, say) never takes effect there.
        """
        ...


def validate_point_cloud(
    points: np.ndarray, normals: np.ndarray | None = None, colors: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    """Check a detector's inputs and return them as float arrays, or raise a clear ValueError.

    An empty cloud or one with a NaN or an infinity is an error rather than "no grasp": either
    means the perception stage upstream failed, and hiding that would score it as a declutter
    decision. Crop or filter the cloud before detection if it may legitimately hold such points.
    """
    p = np.asarray(points)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"points must have shape (N, 3), got {p.shape}")
    if p.shape[0] == 0:
        raise ValueError("points is empty: the point cloud has no points to detect grasps on")
    p = p.astype(float, copy=False)
    finite = np.isfinite(p).all(axis=1)
    if not finite.all():
        raise ValueError(
            f"points holds {int((~finite).sum())} non-finite (NaN or inf) rows out of {len(p)}; "
            "drop invalid points (e.g. zero-depth pixels) before detection"
        )
    n = None
    if normals is not None:
        n = np.asarray(normals, dtype=float)
        if n.shape != p.shape:
            raise ValueError(f"normals must have the shape of points {p.shape}, got {n.shape}")
        if not np.isfinite(n).all():
            raise ValueError("normals holds non-finite values")
        length = np.linalg.norm(n, axis=1, keepdims=True)
        if np.any(length < 1e-9):
            raise ValueError("normals holds zero vectors")
        n = n / length
    c = None
    if colors is not None:
        c = np.asarray(colors)
        if c.shape != p.shape:
            raise ValueError(f"colors must have the shape of points {p.shape}, got {c.shape}")
    return p, n, c
