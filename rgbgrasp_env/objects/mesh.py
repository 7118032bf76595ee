"""The object record: `ObjectMesh`, a textured visual mesh plus convex collision pieces in the
object frame, and `_finish`, the step every object source (procedural families, user mesh
folders) ends with: recentre to the object frame, decompose with CoACD where no exact pieces
are given, add texture coordinates, weigh, and test upright stability. Also `MeshLoadError`,
raised for mesh files that cannot become objects, and the gripper and mass limits objects are
sized to.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh

from rgbgrasp_env.objects.decomposition import convex_decomposition
from rgbgrasp_env.objects.geometry import _recentre, _rests_upright, _with_texcoords

GRIPPER_MAX_OPENING_M = 0.08
"""Maximum opening of the Panda hand between the fingers, metres."""

MASS_RANGE_KG = (0.03, 0.30)
"""Object masses are clipped into this range, kilograms."""


class MeshLoadError(ValueError):
    """A user mesh file that cannot serve as an object (unreadable, empty, degenerate)."""


@dataclass(frozen=True, eq=False)
class ObjectMesh:
    """One graspable object, in its object frame: metres, z up, origin at the centre of the
    bounding box's bottom face (z = 0 is the resting face when upright).

    Treat the meshes as read-only: the same instances may be shared between scenes.
    """

    name: str
    """Unique name, usable as a MuJoCo body name (letters, digits, underscores)."""
    family: str
    """One of `FAMILIES`, or "user" for meshes loaded with `load_mesh_folder`."""
    visual: trimesh.Trimesh
    """Render mesh with per-vertex normals and UV texture coordinates (`visual.visual.uv`, (V, 2),
    one unit per `TEXTURE_TILE_M` metres, projected along the dominant axis of each face)."""
    collision_parts: tuple[trimesh.Trimesh, ...]
    """Convex pieces whose union approximates the solid: one for a convex object."""
    mass: float
    """Mass in kilograms, from a density and the volume of the collision pieces."""
    upright_stable: bool
    """Whether the object stands on its z = 0 face and survives a tilt of 8 degrees (centre of
    mass well inside its support): packed scenes can place it upright."""

    @property
    def extents(self) -> np.ndarray:
        """Size (x, y, z) of the visual mesh's axis-aligned bounding box, metres."""
        return np.asarray(self.visual.extents, dtype=float)

    @property
    def graspable_width(self) -> float:
        """The narrower horizontal extent when upright, metres: the width a top-down grasp
        across the narrow side must open to."""
        ext = self.extents
        return float(min(ext[0], ext[1]))

    @property
    def collision_volume(self) -> float:
        """Summed volume of the collision pieces, m^3 (overlaps counted twice)."""
        return float(sum(p.volume for p in self.collision_parts))


def _finish(
    name: str,
    family: str,
    solid: trimesh.Trimesh,
    parts: list[trimesh.Trimesh] | None,
    density: float,
    manifold: bool = True,
    cache: Path | None = None,
) -> ObjectMesh:
    """Recentre to the object-frame convention, decompose if needed, texture, weigh."""
    solid = solid.copy()
    parts = [p.copy() for p in parts] if parts is not None else None
    _recentre([solid, *(parts or [])], solid.bounds)
    if parts is None:
        parts = convex_decomposition(solid, manifold=manifold, cache=cache)
    volume = sum(p.volume for p in parts)
    mass = float(np.clip(density * volume, *MASS_RANGE_KG))
    return ObjectMesh(
        name=name,
        family=family,
        visual=_with_texcoords(solid),
        collision_parts=tuple(parts),
        mass=mass,
        upright_stable=_rests_upright(parts),
    )
