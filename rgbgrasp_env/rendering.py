"""Headless rendering of camera views: colour, ground-truth depth and segmentation.

Every view is rendered through one world camera of the model ("view_camera") whose pose is set
to the requested `T_world_cam` before each render, so a wrist-camera pose computed from the
arm's kinematics and an arbitrary pose a user asks for go through the same code.

Geom groups (MuJoCo `geom.group`): 0 robot visuals, 1 opaque scene visuals (table, objects),
2 transparent object visuals, 3 collision geoms, 4 scene-generation helpers. Views show groups
1 and 2 (the robot is hidden by default: the paper's renders show the scene only); the
simulated depth sensor also renders with group 2 hidden, because its infrared pattern passes
through glass and lands on what lies behind.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from rgbgrasp_env.camera import CameraIntrinsics
from rgbgrasp_task.frames import gl_from_cv
from rgbgrasp_task.rotations import quaternion_from_matrix

VIEW_CAMERA = "view_camera"
GROUP_ROBOT, GROUP_OPAQUE, GROUP_TRANSPARENT, GROUP_COLLISION, GROUP_HELPER = 0, 1, 2, 3, 4


@dataclass
class RenderedView:
    """One view. Depth is z-depth in metres, 0 where nothing was hit."""

    rgb: np.ndarray
    """(H, W, 3) uint8."""
    gt_depth: np.ndarray
    """(H, W) float32 ground-truth z-depth; transparent objects are solid."""
    gt_segmentation: np.ndarray
    """(H, W) int32: 1 + index of the scene object seen at the pixel, 0 for anything else."""
    depth_behind_transparent: np.ndarray | None = None
    """(H, W) float32 z-depth with transparent objects removed (input of the sensor model)."""


class ViewRenderer:
    """Renders views of a compiled model with OpenGL (EGL or OSMesa), no shadows."""

    def __init__(
        self,
        model: mujoco.MjModel,
        intrinsics: CameraIntrinsics,
        geom_object_index: np.ndarray,
        show_robot: bool = False,
    ) -> None:
        """`geom_object_index[g]` is the scene-object index of geom g, or -1."""
        self.model = model
        self.intrinsics = intrinsics
        self._camera_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, VIEW_CAMERA)
        if self._camera_id < 0:
            raise ValueError(f"model has no camera named {VIEW_CAMERA!r}")
        model.cam_fovy[self._camera_id] = intrinsics.fovy_deg
        self._renderer = mujoco.Renderer(model, intrinsics.height, intrinsics.width)
        self._geom_object_index = np.asarray(geom_object_index, dtype=np.int32)
        self._options = mujoco.MjvOption()
        self._options.geomgroup[:] = 0
        self._options.geomgroup[GROUP_OPAQUE] = 1
        self._options.geomgroup[GROUP_TRANSPARENT] = 1
        self._options.geomgroup[GROUP_ROBOT] = int(show_robot)
        self._no_transparent = mujoco.MjvOption()
        self._no_transparent.geomgroup[:] = self._options.geomgroup
        self._no_transparent.geomgroup[GROUP_TRANSPARENT] = 0

    def close(self) -> None:
        self._renderer.close()

    def set_camera(self, data: mujoco.MjData, T_world_cam: np.ndarray) -> None:
        """Place the view camera at an OpenCV camera-to-world pose."""
        self.model.cam_pos[self._camera_id] = T_world_cam[:3, 3]
        self.model.cam_quat[self._camera_id] = quaternion_from_matrix(
            gl_from_cv(T_world_cam[:3, :3])
        )
        mujoco.mj_camlight(self.model, data)

    def render(
        self, data: mujoco.MjData, T_world_cam: np.ndarray, behind_transparent: bool = False
    ) -> RenderedView:
        """Render one view; `behind_transparent` adds the depth pass the sensor model needs."""
        self.set_camera(data, T_world_cam)
        r = self._renderer
        r.update_scene(data, self._camera_id, self._options)
        rgb = r.render().copy()
        # Blended (alpha < 1) geoms still write MuJoCo's depth buffer, so this ground truth
        # sees glass as solid, as the depth prior must learn to.
        r.enable_depth_rendering()
        gt_depth = self._clean_depth(r.render())
        r.disable_depth_rendering()
        r.enable_segmentation_rendering()
        seg = r.render()
        r.disable_segmentation_rendering()
        behind = None
        if behind_transparent:
            r.update_scene(data, self._camera_id, self._no_transparent)
            r.enable_depth_rendering()
            behind = self._clean_depth(r.render())
            r.disable_depth_rendering()
        return RenderedView(rgb, gt_depth, self._segmentation_to_objects(seg), behind)

    def _clean_depth(self, depth: np.ndarray) -> np.ndarray:
        far = self.model.vis.map.zfar * self.model.stat.extent
        depth = depth.astype(np.float32, copy=True)
        depth[(depth >= 0.99 * far) | ~np.isfinite(depth)] = 0.0
        return depth

    def _segmentation_to_objects(self, seg: np.ndarray) -> np.ndarray:
        ids, types = seg[..., 0], seg[..., 1]
        out = np.zeros(ids.shape, dtype=np.int32)
        is_geom = (types == int(mujoco.mjtObj.mjOBJ_GEOM)) & (ids >= 0)
        out[is_geom] = self._geom_object_index[ids[is_geom]] + 1
        return out
