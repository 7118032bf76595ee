"""Reconstructors by name: the built-in ones and any a user registers.

`RECONSTRUCTORS` is a `rgbgrasp_task.registry.Registry` of factories taking keyword arguments
(the workspace among them, passed by the agent) or lazy "module:attribute" strings, so listing
them imports nothing heavy (the NeRF needs torch, and is imported on first use only).
"""

from __future__ import annotations

from typing import Any

from rgbgrasp_agent.reconstruction.base import Reconstructor
from rgbgrasp_task.registry import Registry
from rgbgrasp_task.workspace import WorkspaceLike

RECONSTRUCTORS: Registry = Registry(
    "reconstructor",
    {
        "rgbd-single": "rgbgrasp_agent.reconstruction.depth:single_view_sensor_depth",
        "rgbd-fused": "rgbgrasp_agent.reconstruction.depth:fused_sensor_depth",
        "gt-depth": "rgbgrasp_agent.reconstruction.depth:ground_truth_depth",
        "nerf": "rgbgrasp_agent.reconstruction.nerf:NerfReconstructor",
    },
)
"""Reconstructors by name. Each factory takes `workspace=` (depth maps ignore it) and its own
keyword arguments."""

register_reconstructor = RECONSTRUCTORS.register
unregister_reconstructor = RECONSTRUCTORS.unregister
available_reconstructors = RECONSTRUCTORS.names


def make_reconstructor(
    name: str, workspace: WorkspaceLike | None = None, **kwargs: Any
) -> Reconstructor:
    """A new reconstructor registered as `name` (or named by a "module:attribute" entry point),
    built with `workspace` and `kwargs`.

    `make_reconstructor("nerf", workspace, config="instant-ngp", steps=200)` fits a NeRF per
    observation; "rgbd-single", "rgbd-fused" and "gt-depth" take a `PointCloudConfig` as `config`,
    or its fields by name (`make_reconstructor("gt-depth", seed=1)`).
    """
    reconstructor = RECONSTRUCTORS.make(name, workspace=workspace, **kwargs)
    if not callable(getattr(reconstructor, "reconstruct", None)):
        raise TypeError(f"the factory of {name!r} returned {type(reconstructor).__name__}")
    return reconstructor
