"""The built-in object sets by name: what `object_set="..."` and `--object-set ...` take
besides a folder of meshes.

- "train", "test": the procedural splits (`procedural_object_set`), 45 and 18 objects;
- "low": the 12 low objects (`low_object_set`), 5 to 20 mm tall as they rest;
- "test+low": the test split and the low objects together (30 objects; a scene draws its
  objects from all of them, so a 5-object scene holds two low ones on average).

Every scene, seed and state of "train" and "test" is as it was before the low set existed.
"""

from __future__ import annotations

from collections.abc import Callable

from rgbgrasp_env.objects.low import low_object_set
from rgbgrasp_env.objects.mesh import ObjectMesh
from rgbgrasp_env.objects.procedural import procedural_object_set

BUILT_IN_OBJECT_SETS: dict[str, Callable[[], list[ObjectMesh]]] = {
    "train": lambda: procedural_object_set("train"),
    "test": lambda: procedural_object_set("test"),
    "low": low_object_set,
    "test+low": lambda: procedural_object_set("test") + low_object_set(),
}
"""The built-in object sets by name, each a function that makes the set."""


def is_built_in_object_set(name: object) -> bool:
    """Whether `name` names a built-in set (rather than a folder of meshes)."""
    return isinstance(name, str) and name in BUILT_IN_OBJECT_SETS


def built_in_object_set(name: str) -> list[ObjectMesh]:
    """The objects of the built-in set `name`; ValueError naming the sets for another name."""
    if not is_built_in_object_set(name):
        raise ValueError(f"unknown object set {name!r}: use one of {sorted(BUILT_IN_OBJECT_SETS)}")
    return BUILT_IN_OBJECT_SETS[name]()
