"""The `--help` layout the benchmark commands share: a one-line usage, each option and its help
on one line of at most 100 columns, the description and epilog as written. The manuals are the
commands' module docstrings; `--help` is a screen.
"""

from __future__ import annotations

import argparse
from typing import Any

__all__ = [
    "CONFIG_HELP",
    "HELP_WIDTH",
    "CompactHelpFormatter",
    "add_config_option",
    "compact_parser",
]

HELP_WIDTH = 100
"""Columns the help is laid out for, whatever the terminal."""


class CompactHelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Options in a 36-column left column, help beside them, `HELP_WIDTH` columns wide."""

    def __init__(self, prog: str) -> None:
        super().__init__(prog, max_help_position=36, width=HELP_WIDTH)


def compact_parser(prog: str, description: str, **kwargs) -> argparse.ArgumentParser:
    """An `ArgumentParser` with `CompactHelpFormatter` and the usage line "<prog> [options]"
    (unless `usage` is given): the option list itself is in the help below it."""
    kwargs.setdefault("usage", "%(prog)s [options]")
    return argparse.ArgumentParser(
        prog=prog, description=description, formatter_class=CompactHelpFormatter, **kwargs
    )


CONFIG_HELP = {
    "scenes": "pile | packed",
    "materials": "diffuse | specular | transparent | mixed",
    "trajectories": "approach | approach-arc-<deg> | circular-<deg> | module:attr",
    "rounds": "rounds per cell",
    "seed": "scene seed of round 0; round r uses seed + r",
    "num_objects": "objects per scene",
    "num_views": "views per trajectory",
    "image_size": "height and width of the views, pixels",
    "robot": "panda (the arm, IK) | flying (a free hand)",
    "fingers": "franka | gymnasium-robotics",
    "object_set": "train | test | low | test+low | a folder of meshes",
    "rmse_stride": "depth RMSE over every N-th pixel of a view",
}
"""One-line help of the `ProtocolConfig` fields that are command-line options; the fields'
docstrings (`rgbgrasp_env.protocol.config`) are their manual."""
_METAVARS = {"image_size": ("H", "W"), "object_set": "SET", "robot": "NAME", "fingers": "NAME"}


def add_config_option(group: argparse._ActionsContainer, name: str, default: Any) -> None:
    """Add `--<name>` for the `ProtocolConfig` field `name` to `group`, with no default of its
    own (None when not given) and `CONFIG_HELP[name]` with the field's `default` as help. A
    tuple field takes several values (`image_size` two ints, the others one or more names)."""
    shown = " ".join(map(str, default)) if isinstance(default, tuple) else str(default)
    kwargs: dict[str, Any] = {"help": f"{CONFIG_HELP[name]} ({shown})"}
    kwargs["metavar"] = _METAVARS.get(name, "NAME" if isinstance(default, tuple) else "N")
    if isinstance(default, tuple):
        kwargs["type"] = int if name == "image_size" else str
        kwargs["nargs"] = 2 if name == "image_size" else "+"
    else:
        kwargs["type"] = type(default)
    group.add_argument("--" + name.replace("_", "-"), **kwargs)
