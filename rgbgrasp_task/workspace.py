"""The tabletop workspace: the one place that says where the clutter lives in the world frame."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class Workspace:
    """An axis-aligned box on the table, in the world frame (z up, table top at z = 0), metres.

    The default is the 30 x 30 x 30 cm cube of VGN, GraspNeRF and RGBGrasp, in front of the
    Panda base (at the world origin) within comfortable reach. `size` is the cube's edge, or
    three edges (x, y, z) for a box.
    """

    lower: tuple[float, float, float] = (0.30, -0.15, 0.0)
    """Lower corner (x, y, z) in metres; its z is the table top."""
    size: float | tuple[float, float, float] = 0.30
    """Edge length in metres (one for a cube, or x, y, z)."""

    def __post_init__(self) -> None:
        lower = np.asarray(self.lower, dtype=float).reshape(-1)
        size = np.broadcast_to(np.asarray(self.size, dtype=float), (3,))
        if lower.shape != (3,) or not np.all(np.isfinite(lower)):
            raise ValueError(f"workspace lower corner must be 3 finite numbers, got {self.lower}")
        if not (np.all(np.isfinite(size)) and np.all(size > 0)):
            raise ValueError(f"workspace size must be positive and finite, got {self.size}")
        object.__setattr__(self, "lower", tuple(float(v) for v in lower))
        sizes = tuple(float(v) for v in size)
        object.__setattr__(self, "size", sizes[0] if len(set(sizes)) == 1 else sizes)

    @classmethod
    def from_corners(cls, lower: Any, upper: Any) -> Workspace:
        """The box between two corners (metres, world frame)."""
        lo = np.asarray(lower, dtype=float).reshape(-1)
        hi = np.asarray(upper, dtype=float).reshape(-1)
        if lo.shape != (3,) or hi.shape != (3,):
            raise ValueError("workspace corners must be 3-vectors")
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(hi > lo)):
            raise ValueError(f"workspace needs finite corners with upper > lower, got {lo}, {hi}")
        return cls(tuple(lo), tuple(hi - lo))

    @classmethod
    def coerce(cls, workspace: WorkspaceLike) -> Workspace:
        """A `Workspace` from a `Workspace`, anything with `.lower`/`.upper`, or a pair."""
        if isinstance(workspace, Workspace):
            return workspace
        if hasattr(workspace, "lower") and hasattr(workspace, "upper"):
            return cls.from_corners(workspace.lower, workspace.upper)
        try:
            lower, upper = workspace
        except (TypeError, ValueError):
            raise TypeError(
                "workspace must be a Workspace, have .lower and .upper, or be a (lower, upper) "
                f"pair; got {type(workspace).__name__}"
            ) from None
        return cls.from_corners(lower, upper)

    @property
    def edges(self) -> np.ndarray:
        """(3,) edge lengths along x, y, z, metres."""
        return np.broadcast_to(np.asarray(self.size, dtype=float), (3,)).copy()

    @property
    def upper(self) -> np.ndarray:
        """(3,) upper corner, metres."""
        return np.asarray(self.lower, dtype=float) + self.edges

    @property
    def center(self) -> np.ndarray:
        """Centre of the box (metres, world frame)."""
        return np.asarray(self.lower, dtype=float) + 0.5 * self.edges

    @property
    def table_center(self) -> np.ndarray:
        """Centre of the box's bottom face, on the table top."""
        c = self.center
        c[2] = self.lower[2]
        return c

    def contains(self, points: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """Boolean mask of the (..., 3) points inside the box grown by `margin` metres."""
        p = np.asarray(points, dtype=float)
        lo = np.asarray(self.lower) - margin
        hi = self.upper + margin
        return np.all((p >= lo) & (p <= hi), axis=-1)


WorkspaceLike = Any
"""What functions taking a workspace accept: a `Workspace`, anything with `.lower` and `.upper`
(metres, world), or a `(lower, upper)` pair; `Workspace.coerce` turns it into a `Workspace`."""
