"""The registry of grasp detectors: pick one by name, register your own.

`DETECTORS` is a `rgbgrasp_task.registry.Registry`: entries are factories (callables taking
keyword arguments and returning a `GraspDetector`) or lazy "module:attribute" strings resolved on
first use, so that listing detectors imports none of them. `make_detector` also takes a
"module:attribute" entry point that is not registered (a user's detector on the command line).
"""

from __future__ import annotations

from typing import Any

from rgbgrasp_agent.grasping.detector import GraspDetector
from rgbgrasp_task.registry import Registry

DETECTORS: Registry = Registry(
    "grasp detector",
    {
        "antipodal": "rgbgrasp_agent.grasping.antipodal:AntipodalGraspDetector",
        "vgn": "rgbgrasp_agent.grasping.vgn:VGNDetector",
    },
)
"""Grasp detectors by name: `antipodal` (built in, on the cloud), `vgn` (VGN's network on a
TSDF of the depth maps; needs `checkpoint=<path>`)."""

register_detector = DETECTORS.register
unregister_detector = DETECTORS.unregister
available_detectors = DETECTORS.names


def make_detector(name: str, **kwargs: Any) -> GraspDetector:
    """A new detector registered as `name` (or named by a "module:attribute" entry point),
    built with `kwargs`; TypeError when the factory returns something without `detect`."""
    detector = DETECTORS.make(name, **kwargs)
    if not callable(getattr(detector, "detect", None)):
        raise TypeError(f"the factory of {name!r} returned {type(detector).__name__}, no detect()")
    return detector


def base_detector(
    base: str | GraspDetector, base_options: dict[str, Any], wrapper: str
) -> GraspDetector:
    """The base of a detector that wraps another (`wrapper`, its class name, for the errors):
    `base` built with `base_options` where it is a name or entry point, else `base` itself,
    which then takes no options; TypeError where it has no `detect`."""
    if isinstance(base, str):
        return make_detector(base, **base_options)
    if base_options:
        raise ValueError(
            f"{wrapper}: base_options {sorted(base_options)} are for a base given by name; "
            f"{type(base).__name__} is already built"
        )
    if not callable(getattr(base, "detect", None)):
        raise TypeError(
            f"{wrapper}: base must be a grasp detector (with detect()), got {type(base)}"
        )
    return base
