"""The low object set: flat things a hand must pinch near the table (lids, phones, coasters,
dominoes, flat stones), 5 to 20 mm tall as they rest, in four procedural families
(`LOW_FAMILIES`). They are a set of their own (`low_object_set`), drawn from generators of
their own, so that the train and test splits, and every scene and state built from them, stay
as they were; `rgbgrasp_env.objects.sets` names the set ("low") and its mix with the test
split ("test+low"). Materials are the scene's, as for any object. Metres.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import trimesh

from rgbgrasp_env.objects.geometry import _hull
from rgbgrasp_env.objects.mesh import ObjectMesh, _finish
from rgbgrasp_env.objects.procedural import DENSITY_RANGE_KG_M3, Shape, _cylinder

LOW_FAMILIES: tuple[str, ...] = ("flat_box", "disc", "tile", "flat_irregular")
"""The low object families, in the order their seeds are derived."""

LOW_PER_FAMILY = 3
"""Objects per low family: 12 low objects."""

LOW_HEIGHT_RANGE_M = (0.005, 0.02)
"""Heights of the low objects as they rest (their thinnest extent), metres."""

LOW_SPLIT_ID = 2
"""The generators' split id: 0 and 1 are the procedural train and test splits."""


def _make_flat_box(rng: np.random.Generator) -> Shape:
    """A lid, a phone, a book: a box lying on its largest face, 8 to 20 mm tall."""
    narrow = rng.uniform(0.025, 0.06)
    wide = rng.uniform(narrow, min(2.0 * narrow, 0.09))
    box = trimesh.creation.box(extents=[narrow, wide, rng.uniform(0.008, 0.02)])
    return box, [box.copy()]


def _make_disc(rng: np.random.Generator) -> Shape:
    """A coaster, a lid, a puck: a flat cylinder 5 to 15 mm tall, its rim bevelled or not."""
    radius = rng.uniform(0.015, 0.035)
    height = rng.uniform(0.005, 0.015)
    bevel = min(rng.uniform(0.0005, 0.0015), 0.2 * height) if rng.random() < 0.5 else 0.0
    solid = _cylinder(radius, height, bevel)
    return solid, [solid.convex_hull]


def _make_tile(rng: np.random.Generator) -> Shape:
    """A domino, an eraser, a tile: a small slab 5 to 12 mm tall."""
    narrow = rng.uniform(0.018, 0.03)
    long = rng.uniform(max(1.6 * narrow, 0.04), 0.06)
    box = trimesh.creation.box(extents=[narrow, long, rng.uniform(0.005, 0.012)])
    return box, [box.copy()]


def _make_flat_irregular(rng: np.random.Generator) -> Shape:
    """A flat stone or a broken piece: a convex polygon of 5 to 9 corners, 6 to 18 mm tall."""
    corners = int(rng.integers(5, 10))
    angles = np.sort(rng.uniform(0.0, 2.0 * np.pi, corners))
    radii = rng.uniform(0.018, 0.035, corners)
    ring = np.stack([radii * np.cos(angles), radii * np.sin(angles)], axis=-1)
    height = rng.uniform(0.006, 0.018)
    points = np.vstack([np.c_[ring, np.zeros(corners)], np.c_[ring, np.full(corners, height)]])
    solid = _hull(points)
    return solid, [solid.copy()]


LOW_FAMILY_BUILDERS: dict[str, Callable[[np.random.Generator], Shape]] = {
    "flat_box": _make_flat_box,
    "disc": _make_disc,
    "tile": _make_tile,
    "flat_irregular": _make_flat_irregular,
}


def low_object_set(
    seed: int = 0,
    per_family: int = LOW_PER_FAMILY,
    families: Sequence[str] = LOW_FAMILIES,
    cache: Path | None = None,
) -> list[ObjectMesh]:
    """The low objects, named `low_<family>_<index>`, object i of a family drawn from its own
    generator seeded with (seed, `LOW_SPLIT_ID`, family, i), as `procedural_object_set` draws
    the splits: the same set on every machine, and fewer families or objects leave the others
    unchanged. Every one is convex (one collision hull)."""
    objects = []
    for family in families:
        if family not in LOW_FAMILY_BUILDERS:
            raise ValueError(
                f"unknown low object family {family!r}; expected one of {LOW_FAMILIES}"
            )
        family_id = LOW_FAMILIES.index(family)
        for i in range(per_family):
            rng = np.random.default_rng([seed, LOW_SPLIT_ID, family_id, i])
            solid, parts = LOW_FAMILY_BUILDERS[family](rng)
            density = float(rng.uniform(*DENSITY_RANGE_KG_M3))
            name = f"low_{family}_{i:02d}"
            objects.append(_finish(name, family, solid, parts, density, cache=cache))
    return objects
