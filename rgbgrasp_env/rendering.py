"""Headless rendering of camera views: colour, ground-truth depth and segmentation.

Every view is rendered through one world camera of the model ("view_camera") whose pose is set
to the requested `T_world_cam` before each render, so a wrist-camera pose computed from the
arm's kinematics and an arbitrary pose a user asks for go through the same code.

Geom groups (MuJoCo `geom.group`): 0 robot visuals, 1 opaque scene visuals (table, objects),
2 transparent object visuals, 3 collision geoms, 4 scene-generation helpers. Views show groups
1 and 2 (the robot is hidden by default: the paper's renders show the scene only); the
simulated depth sensor also renders with group 2 hidden, because its infrared pattern passes
through glass and lands on what lies behind.

OpenGL contexts do not survive `fork`: a child process forked after its parent initialised EGL
blocks forever in its first `mjr_makeContext` (Mesa's driver threads and locks stay behind in
the parent), which is how `gymnasium.vector.AsyncVectorEnv` with the default "fork" start method
used to hang once any environment had rendered in the parent. So every renderer here is a
`ProcessLocalRenderer`: its `mujoco.Renderer` (and GL context) is made on first use, in the
process that uses it, and a hook that runs before every `os.fork` of the process closes them all
and, when no other MuJoCo GL context is still open, terminates MuJoCo's EGL display, so that
the child starts with no GL state and makes its own; the parent makes new contexts on its next
render (same images). When something else keeps a context open across the fork, a child that
tries to render raises `ForkedGLContextError` instead of hanging. Rendering in one thread while
another forks is not supported.
"""

from __future__ import annotations

import gc
import os
import sys
import weakref
from dataclasses import dataclass

import mujoco
import numpy as np

from rgbgrasp_env.camera import CameraIntrinsics
from rgbgrasp_env.rotations import mat_to_quat
from rgbgrasp_task.frames import gl_from_cv

VIEW_CAMERA = "view_camera"
GROUP_ROBOT, GROUP_OPAQUE, GROUP_TRANSPARENT, GROUP_COLLISION, GROUP_HELPER = 0, 1, 2, 3, 4


class ForkedGLContextError(RuntimeError):
    """Rendering was asked of a process forked while its parent held an OpenGL (EGL) display;
    making a context there would hang, so this is raised instead."""


_RENDERERS: weakref.WeakSet[ProcessLocalRenderer] = weakref.WeakSet()
"""Every live `ProcessLocalRenderer` of this process (closed before each fork)."""
_INHERITED_RENDERERS: list[mujoco.Renderer] = []
"""Renderers copied into this process by a fork that skipped the fork hooks: kept alive
forever, since freeing them would make GL calls on the parent's context (and hang)."""
_EGL_INHERITED = False
"""Whether this process was forked while MuJoCo's EGL display was initialised."""


class ProcessLocalRenderer:
    """A `mujoco.Renderer` of a fixed size, made on first use in the process that uses it.

    `get()` returns the renderer of the calling process: one made in another process (a
    forked parent) is never used or freed here. `release()` closes the GL context; the next
    `get()` makes a new one.
    """

    def __init__(self, model: mujoco.MjModel, height: int, width: int) -> None:
        self.model, self.height, self.width = model, height, width
        self._renderer: mujoco.Renderer | None = None
        self._pid: int | None = None
        _RENDERERS.add(self)

    def get(self) -> mujoco.Renderer:
        pid = os.getpid()
        forked_without_hooks = self._renderer is not None and self._pid != pid
        if forked_without_hooks:
            _INHERITED_RENDERERS.append(self._renderer)
            self._renderer = None
        if self._renderer is None:
            _check_gl_usable(forked_without_hooks)
            self._renderer = mujoco.Renderer(self.model, self.height, self.width)
            self._pid = pid
        return self._renderer

    def release(self) -> None:
        renderer, self._renderer = self._renderer, None
        if renderer is None:
            return
        if self._pid == os.getpid():
            renderer.close()
        else:
            _INHERITED_RENDERERS.append(renderer)

    close = release


def _check_gl_usable(forked_without_hooks: bool = False) -> None:
    if (_EGL_INHERITED or forked_without_hooks) and _egl_display_set():
        raise ForkedGLContextError(
            f"process {os.getpid()} was forked from one that still held an EGL display (a MuJoCo "
            "renderer that rgbgrasp_env does not own was open at the fork), and an OpenGL "
            "context made after such a fork hangs. Start worker processes with the 'spawn' or "
            "'forkserver' method (gym.make_vec(..., vectorization_mode='async', "
            "vector_kwargs={'context': 'spawn'}) or AsyncVectorEnv(..., context='spawn')), or "
            "close every other mujoco.Renderer before forking."
        )


def _egl_display_set() -> bool:
    egl = sys.modules.get("mujoco.egl")
    return egl is not None and getattr(egl, "EGL_DISPLAY", None) is not None


def _other_egl_contexts_open() -> bool:
    egl = sys.modules.get("mujoco.egl")
    context_type = getattr(egl, "GLContext", None)
    if not isinstance(context_type, type):
        return False
    return any(isinstance(o, context_type) and o._context for o in gc.get_objects())


def _release_gl_before_fork() -> None:
    for renderer in list(_RENDERERS):
        try:
            renderer.release()
        except Exception:  # a failed close must not stop the fork or the other closes
            pass
    # An inherited display cannot be terminated here either (that hangs like a new context).
    if not _EGL_INHERITED and _egl_display_set() and not _other_egl_contexts_open():
        egl = sys.modules["mujoco.egl"]
        egl.EGL.eglTerminate(egl.EGL_DISPLAY)
        egl.EGL_DISPLAY = None  # MuJoCo initialises a new display with the next context


def _note_fork_in_child() -> None:
    global _EGL_INHERITED
    _EGL_INHERITED = _egl_display_set()


os.register_at_fork(before=_release_gl_before_fork, after_in_child=_note_fork_in_child)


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
        self._renderer = ProcessLocalRenderer(model, intrinsics.height, intrinsics.width)
        self._geom_object_index = np.asarray(geom_object_index, dtype=np.int32)
        self._options = mujoco.MjvOption()
        self._options.geomgroup[:] = 0
        self._options.geomgroup[GROUP_OPAQUE] = 1
        self._options.geomgroup[GROUP_TRANSPARENT] = 1
        self._options.geomgroup[GROUP_ROBOT] = int(show_robot)
        # Sites are frames, not surfaces; MuJoCo draws groups 0-2 of them by default, which put
        # the model's 1 cm `end_effector` sphere into every view, its RGB and its depth.
        self._options.sitegroup[:] = 0
        self._no_transparent = mujoco.MjvOption()
        self._no_transparent.geomgroup[:] = self._options.geomgroup
        self._no_transparent.sitegroup[:] = 0
        self._no_transparent.geomgroup[GROUP_TRANSPARENT] = 0

    def close(self) -> None:
        self._renderer.close()

    def set_camera(self, data: mujoco.MjData, T_world_cam: np.ndarray) -> None:
        """Place the view camera at an OpenCV camera-to-world pose."""
        self.model.cam_pos[self._camera_id] = T_world_cam[:3, 3]
        self.model.cam_quat[self._camera_id] = mat_to_quat(gl_from_cv(T_world_cam[:3, :3]))
        mujoco.mj_camlight(self.model, data)

    def render(
        self, data: mujoco.MjData, T_world_cam: np.ndarray, behind_transparent: bool = False
    ) -> RenderedView:
        """Render one view; `behind_transparent` adds the depth pass the sensor model needs."""
        self.set_camera(data, T_world_cam)
        r = self._renderer.get()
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
