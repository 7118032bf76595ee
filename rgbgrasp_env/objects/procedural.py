"""The built-in procedural object set, generated with trimesh from a seed in nine families
(`FAMILIES`: boxes, cylinders/cans, bottles, cups, bowls, spheres/ellipsoids, prisms, irregular
convex shapes, compound L/T/U shapes), sized like the hand-scaled objects of VGN so that most
fit the Panda's 8 cm opening. Convex families collide as one hull, revolved and compound shapes
as their exact convex pieces, cups and bowls as a CoACD decomposition. `procedural_object_set`
draws the train and test splits, one generator per (seed, split, family, index).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Literal

import numpy as np
import trimesh

from rgbgrasp_env.objects.geometry import _hull
from rgbgrasp_env.objects.mesh import ObjectMesh, _finish

Split = Literal["train", "test"]

FAMILIES: tuple[str, ...] = (
    "box",
    "cylinder",
    "bottle",
    "cup",
    "bowl",
    "ellipsoid",
    "prism",
    "irregular",
    "compound",
)
"""The procedural object families, in the order their seeds are derived."""

DEFAULT_PER_FAMILY: dict[Split, int] = {"train": 5, "test": 2}
"""Objects per family in each split: 45 train and 18 test objects."""

DENSITY_RANGE_KG_M3 = (400.0, 800.0)
"""Densities drawn for the procedural objects (wood, plastic, filled containers), kg/m^3."""


def _revolved(profile: Sequence[tuple[float, float]], sections: int) -> trimesh.Trimesh:
    """Solid of revolution about z of a closed (r, z) profile that starts and ends on the axis,
    listed counter-clockwise in the (r, z) plane so that the normals point outwards."""
    return trimesh.creation.revolve(np.asarray(profile, dtype=float), sections=sections)


def _revolved_convex_parts(outer: np.ndarray, sections: int) -> list[trimesh.Trimesh]:
    """Exact convex pieces of the solid bounded by the outer profile (r_i, z_i), z increasing.

    A solid of revolution is convex wherever r(z) is concave, i.e. while the slope dr/dz does not
    increase; the profile is cut at every vertex where it does.
    """
    r, z = outer[:, 0], outer[:, 1]
    slope = np.diff(r) / np.diff(z)
    cuts = [0] + [i for i in range(1, len(slope)) if slope[i] > slope[i - 1] + 1e-9]
    cuts.append(len(outer) - 1)
    parts = []
    for a, b in zip(cuts[:-1], cuts[1:], strict=True):
        run = outer[a : b + 1]
        ring = np.linspace(0.0, 2.0 * np.pi, sections, endpoint=False)
        pts = [
            (ri * np.cos(ring), ri * np.sin(ring), np.full(sections, zi))
            for ri, zi in run
            if ri > 0
        ]
        cloud = np.concatenate([np.stack(p, axis=-1) for p in pts])
        cloud = np.vstack([cloud, [[0.0, 0.0, run[0, 1]], [0.0, 0.0, run[-1, 1]]]])
        parts.append(_hull(cloud))
    return parts


def _box(lo: Sequence[float], hi: Sequence[float]) -> trimesh.Trimesh:
    lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    box = trimesh.creation.box(extents=hi - lo)
    box.apply_translation((lo + hi) / 2.0)
    return box


def _rotate_onto_nearest_face(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """Rotate a convex mesh so that it rests on the hull face nearest its centre of mass.

    For a point inside a convex body, the projection onto the nearest face plane lies inside
    that face, so the body stands statically stable on it.
    """
    hull = mesh.convex_hull
    com = hull.center_mass
    dist = np.einsum("fk,fk->f", hull.triangles[:, 0] - com, hull.face_normals)
    normal = hull.face_normals[int(np.argmin(dist))]
    mesh = mesh.copy()
    mesh.apply_transform(trimesh.geometry.align_vectors(normal, [0.0, 0.0, -1.0]))
    return mesh


# Procedural families. Each returns the solid mesh in an arbitrary frame with z up, and either its
# exact convex pieces, or None when it must be decomposed by CoACD. Dimensions are in metres.

Shape = tuple[trimesh.Trimesh, list[trimesh.Trimesh] | None]


def _make_box(rng: np.random.Generator) -> Shape:
    narrow = rng.uniform(0.025, 0.065)
    wide = rng.uniform(narrow, min(narrow * 2.0, 0.10))
    height = rng.uniform(0.03, 0.12)
    box = trimesh.creation.box(extents=[narrow, wide, height])
    return box, [box.copy()]


def _cylinder(radius: float, height: float, bevel: float) -> trimesh.Trimesh:
    """A solid cylinder standing on z = 0, its two rims bevelled by `bevel` (0: sharp)."""
    if bevel > 0.0:
        outer = [
            (radius - bevel, 0.0),
            (radius, bevel),
            (radius, height - bevel),
            (radius - bevel, height),
        ]
    else:
        outer = [(radius, 0.0), (radius, height)]
    return _revolved([(0.0, 0.0), *outer, (0.0, height)], sections=40)


def _make_cylinder(rng: np.random.Generator) -> Shape:
    radius = rng.uniform(0.0125, 0.035)
    height = rng.uniform(0.04, 0.14)
    bevel = rng.uniform(0.001, 0.003) if rng.random() < 0.5 else 0.0  # a can's rolled rims
    solid = _cylinder(radius, height, bevel)
    return solid, [solid.convex_hull]


def _make_bottle(rng: np.random.Generator) -> Shape:
    radius = rng.uniform(0.015, 0.034)
    height = rng.uniform(0.10, 0.15)
    neck_r = rng.uniform(0.008, min(0.015, 0.6 * radius))
    body_h = height * rng.uniform(0.5, 0.65)
    shoulder_h = height * rng.uniform(0.15, 0.25)
    lip_h = 0.006
    t = np.linspace(0.0, 1.0, 6)[1:]
    shoulder = [
        (neck_r + (radius - neck_r) * np.cos(0.5 * np.pi * ti), body_h + shoulder_h * ti)
        for ti in t
    ]
    outer = np.array(
        [
            (radius - 0.003, 0.0),
            (radius, 0.003),
            (radius, body_h),
            *shoulder,
            (neck_r, height - lip_h),
            (neck_r * 1.15, height - lip_h + 0.001),
            (neck_r * 1.15, height),
        ]
    )
    solid = _revolved([(0.0, 0.0), *map(tuple, outer), (0.0, height)], sections=32)
    return solid, _revolved_convex_parts(outer, sections=32)


def _make_cup(rng: np.random.Generator) -> Shape:
    bottom_r = rng.uniform(0.022, 0.030)
    top_r = min(bottom_r + rng.uniform(0.0, 0.008), 0.036)
    height = rng.uniform(0.06, 0.11)
    wall = rng.uniform(0.003, 0.005)
    base = 0.006
    profile = [
        (0.0, 0.0),
        (bottom_r, 0.0),
        (top_r, height),
        (top_r - wall, height),
        (bottom_r - wall, base),
        (0.0, base),
    ]
    return _revolved(profile, sections=24), None


def _make_bowl(rng: np.random.Generator) -> Shape:
    top_r = rng.uniform(0.035, 0.045)
    bottom_r = rng.uniform(0.018, 0.026)
    height = rng.uniform(0.03, 0.055)
    wall = rng.uniform(0.003, 0.005)
    base = 0.005
    t = np.linspace(0.0, 1.0, 5)
    outer = [(bottom_r + (top_r - bottom_r) * ti**0.6, height * ti) for ti in t]
    inner = [(r - wall, max(z, base)) for r, z in outer[::-1]]
    inner[-1] = (bottom_r - wall, base)
    profile = [(0.0, 0.0), *outer, *inner, (0.0, base)]
    return _revolved(profile, sections=24), None


def _make_ellipsoid(rng: np.random.Generator) -> Shape:
    if rng.random() < 0.3:
        axes = np.full(3, rng.uniform(0.015, 0.033))
    else:
        axes = np.array(
            [rng.uniform(0.015, 0.033), rng.uniform(0.015, 0.035), rng.uniform(0.015, 0.045)]
        )
    solid = trimesh.creation.icosphere(subdivisions=3)
    solid.apply_scale(axes)
    return solid, [solid.convex_hull]


def _make_prism(rng: np.random.Generator) -> Shape:
    sides = int(rng.choice([3, 4, 5, 6, 8]))
    circum_r = rng.uniform(0.015, 0.034)
    height = rng.uniform(0.03, 0.12)
    angles = rng.uniform(0, 2 * np.pi) + np.arange(sides) * 2 * np.pi / sides
    ring = np.stack([circum_r * np.cos(angles), circum_r * np.sin(angles)], axis=-1)
    points = np.vstack([np.c_[ring, np.zeros(sides)], np.c_[ring, np.full(sides, height)]])
    solid = _hull(points)
    if sides == 3 and rng.random() < 0.5:  # a lying triangular prism (like a chocolate bar)
        solid.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1.0, 0.0, 0.0]))
        solid = _rotate_onto_nearest_face(solid)
    return solid, [solid.copy()]


def _make_irregular(rng: np.random.Generator) -> Shape:
    axes = rng.uniform(0.022, 0.04, 3)
    count = int(rng.integers(10, 25))
    directions = rng.normal(size=(count, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    points = directions * axes * rng.uniform(0.8, 1.0, (count, 1))
    solid = _rotate_onto_nearest_face(_hull(points))
    return solid, [solid.copy()]


def _make_compound(rng: np.random.Generator) -> Shape:
    depth = rng.uniform(0.02, 0.05)  # the narrow graspable side, along y
    kind = ["L", "T", "inverted_T", "U"][int(rng.integers(4))]
    bar_len = rng.uniform(0.06, 0.10)
    bar_h = rng.uniform(0.015, 0.03)
    post_w = rng.uniform(0.015, 0.03)
    post_h = rng.uniform(0.03, 0.09)
    y0, y1 = -depth / 2, depth / 2
    if kind == "L":
        boxes = [
            _box((0, y0, 0), (bar_len, y1, bar_h)),
            _box((bar_len - post_w, y0, bar_h), (bar_len, y1, bar_h + post_h)),
        ]
    elif kind == "T":
        boxes = [
            _box((-post_w / 2, y0, 0), (post_w / 2, y1, post_h)),
            _box((-bar_len / 2, y0, post_h), (bar_len / 2, y1, post_h + bar_h)),
        ]
    elif kind == "inverted_T":
        boxes = [
            _box((-bar_len / 2, y0, 0), (bar_len / 2, y1, bar_h)),
            _box((-post_w / 2, y0, bar_h), (post_w / 2, y1, bar_h + post_h)),
        ]
    else:
        boxes = [
            _box((0, y0, 0), (bar_len, y1, bar_h)),
            _box((0, y0, bar_h), (post_w, y1, bar_h + post_h)),
            _box((bar_len - post_w, y0, bar_h), (bar_len, y1, bar_h + post_h)),
        ]
    # The boxes touch but do not overlap, so their summed volume is the solid's; the visual mesh
    # is their concatenation (coincident inner faces are never seen).
    return trimesh.util.concatenate(boxes), [b.copy() for b in boxes]


FAMILY_BUILDERS: dict[str, Callable[[np.random.Generator], Shape]] = {
    "box": _make_box,
    "cylinder": _make_cylinder,
    "bottle": _make_bottle,
    "cup": _make_cup,
    "bowl": _make_bowl,
    "ellipsoid": _make_ellipsoid,
    "prism": _make_prism,
    "irregular": _make_irregular,
    "compound": _make_compound,
}


def make_object(
    family: str, rng: np.random.Generator, name: str, cache: Path | None = None
) -> ObjectMesh:
    """One procedural object of `family`, drawn from `rng`."""
    if family not in FAMILY_BUILDERS:
        raise ValueError(f"unknown object family {family!r}; expected one of {FAMILIES}")
    solid, parts = FAMILY_BUILDERS[family](rng)
    density = float(rng.uniform(*DENSITY_RANGE_KG_M3))
    return _finish(name, family, solid, parts, density, cache=cache)


def procedural_object_set(
    split: Split = "train",
    seed: int = 0,
    per_family: int | None = None,
    families: Sequence[str] = FAMILIES,
    cache: Path | None = None,
) -> list[ObjectMesh]:
    """The built-in procedural objects of one split, named `<split>_<family>_<index>`.

    Object i of a family is drawn from its own generator, seeded with (seed, split, family, i),
    so the set is the same on every machine, the splits never share an object, and asking for
    fewer families or objects leaves the others unchanged. `per_family` defaults to
    `DEFAULT_PER_FAMILY[split]` (5 train, 2 test). The first call decomposes the cups and bowls
    with CoACD (about a second each); later calls read the cache.
    """
    if split not in DEFAULT_PER_FAMILY:
        raise ValueError(f"unknown split {split!r}; expected 'train' or 'test'")
    count = DEFAULT_PER_FAMILY[split] if per_family is None else per_family
    split_id = list(DEFAULT_PER_FAMILY).index(split)
    objects = []
    for family in families:
        if family not in FAMILY_BUILDERS:
            raise ValueError(f"unknown object family {family!r}; expected one of {FAMILIES}")
        family_id = FAMILIES.index(family)
        for i in range(count):
            rng = np.random.default_rng([seed, split_id, family_id, i])
            objects.append(make_object(family, rng, f"{split}_{family}_{i:02d}", cache=cache))
    return objects
