"""MuJoCo clutter-removal environments for RGBGrasp: a Franka Panda, a wrist RGB camera, piles
and packed scenes of diffuse, specular and transparent objects.

Importing the package registers `RGBGrasp/Pile-v1` and `RGBGrasp/Packed-v1` (the real Franka
Hand's fingers) and, for runs logged before them, `RGBGrasp/Pile-v0` and `RGBGrasp/Packed-v0`
(the same environment with the gymnasium-robotics model's 1.75x fingers); the environment class
`rgbgrasp_env.clutter_removal_env.ClutterRemovalEnv` documents everything.
"""

import os
import sys
import warnings

# Headless rendering by default; EGL uses the GPU where there is one and Mesa llvmpipe otherwise.
# MuJoCo picks its OpenGL backend when it is first imported, so this only helps if it comes first.
if "MUJOCO_GL" not in os.environ:
    if "mujoco" in sys.modules:
        warnings.warn(
            "mujoco was imported before rgbgrasp_env without MUJOCO_GL set; headless rendering "
            "may fail. Set MUJOCO_GL=egl (or osmesa) in the environment, or import rgbgrasp_env "
            "first.",
            stacklevel=2,
        )
    os.environ["MUJOCO_GL"] = "egl"

from gymnasium.envs.registration import register  # noqa: E402

from rgbgrasp_task.workspace import Workspace  # noqa: E402

_ENTRY = "rgbgrasp_env.clutter_removal_env:ClutterRemovalEnv"
for _scene in ("pile", "packed"):
    _name = _scene.capitalize()
    register(id=f"RGBGrasp/{_name}-v1", entry_point=_ENTRY, kwargs={"scene": _scene})
    register(
        id=f"RGBGrasp/{_name}-v0",
        entry_point=_ENTRY,
        kwargs={"scene": _scene, "fingers": "gymnasium-robotics"},
    )

__all__ = ["Workspace"]
