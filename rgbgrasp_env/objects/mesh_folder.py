"""User objects from a folder of `.obj`/`.stl` files: `load_mesh_folder` reads and validates
each file (`MeshLoadError` names a bad one), rescales it uniformly by a fit rule (`FitMode`),
recentres it to the object frame and lets it collide as its convex hull when it is convex and
as a CoACD decomposition otherwise.
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Literal

import numpy as np
import trimesh

from rgbgrasp_env.objects.mesh import MeshLoadError, ObjectMesh, _finish

FitMode = Literal["longest", "narrow", "metres"]
"""How user meshes are scaled: "longest" (the largest extent becomes the target size),
"narrow" (the narrower horizontal extent does), "metres" (the file's units are metres; kept)."""

MESH_FIT_MODES: tuple[str, ...] = ("longest", "narrow", "metres")

DEFAULT_FIT_SIZE_M: dict[str, float] = {"longest": 0.065, "narrow": 0.05}
"""Default target size of each scaling fit, metres. "longest" gets 6.5 cm: the Panda's 8 cm
opening (`GRIPPER_MAX_OPENING_M`) less 1.5 cm of finger clearance, so an object of any shape
can be grasped across any of its sides and stands well inside the 30 cm workspace (a packed
scene fits 5 of them). "narrow" keeps the former rule's 5 cm; it scales a thin or flat object
(a domino, a plate) up until its thin side is 5 cm, making it many times larger than the hand
and the workspace."""

MESH_SUFFIXES = (".obj", ".stl")


def mesh_files(path: str | os.PathLike[str]) -> list[Path]:
    """The mesh files (`MESH_SUFFIXES`) of folder `path`, sorted by name, without reading them:
    FileNotFoundError for a missing folder, `MeshLoadError` for one that holds no mesh file."""
    folder = Path(path)
    if not folder.is_dir():
        raise FileNotFoundError(f"mesh folder {folder} does not exist")
    files = sorted(p for p in folder.iterdir() if p.suffix.lower() in MESH_SUFFIXES)
    if not files:
        raise MeshLoadError(f"no {'/'.join(MESH_SUFFIXES)} files in {folder}")
    return files


def load_mesh_folder(
    path: str | os.PathLike[str],
    target_size: float | None = None,
    fit: FitMode = "longest",
    density: float = 600.0,
    cache: Path | None = None,
) -> list[ObjectMesh]:
    """Every `.obj`/`.stl` file in folder `path` (sorted by name) as an object of family "user".

    Meshes are taken as z up and rescaled uniformly: with `fit="longest"` (the default) so that
    the longest side is `target_size` metres, with `fit="narrow"` so that the narrower
    horizontal extent is (what a grasp across the narrow side must span; keep it under
    `GRIPPER_MAX_OPENING_M`; thin and flat objects grow huge), or with `fit="metres"` not at all
    (the file is in metres; `target_size` must then be None). `target_size` defaults to
    `DEFAULT_FIT_SIZE_M[fit]`. They are recentred to the object-frame convention; a mesh whose
    volume is less than 97% of its convex hull's (or that is not watertight) is decomposed with
    CoACD, otherwise it collides as its hull. Their own textures are replaced by box-projected
    texture coordinates.

    Raises FileNotFoundError for a missing folder and `MeshLoadError` naming the file for one that
    cannot be read, holds no triangles, has non-finite vertices or encloses no volume, or when
    the folder holds no mesh file.
    """
    folder = Path(path)
    files = mesh_files(folder)
    if fit not in MESH_FIT_MODES:
        raise ValueError(f"unknown fit {fit!r}; expected one of {MESH_FIT_MODES}")
    if fit == "metres":
        if target_size is not None:
            raise ValueError("fit='metres' keeps the file's size: give no target_size")
    else:
        target_size = DEFAULT_FIT_SIZE_M[fit] if target_size is None else float(target_size)
        if not 0.0 < target_size < np.inf:
            raise ValueError(f"target_size must be positive metres, got {target_size}")
    objects, names = [], set()
    for file in files:
        mesh = _read_user_mesh(file)
        ext = mesh.extents
        if fit != "metres":
            size = min(ext[0], ext[1]) if fit == "narrow" else ext.max()
            mesh.apply_scale(target_size / size)
        concave = not mesh.is_watertight or abs(mesh.volume) < 0.97 * mesh.convex_hull.volume
        parts = None if concave else [mesh.convex_hull]
        name = "user_" + re.sub(r"[^A-Za-z0-9_]", "_", file.stem)
        while name in names:  # a.obj and a.stl
            name += "_"
        names.add(name)
        objects.append(_finish(name, "user", mesh, parts, density, manifold=False, cache=cache))
    return objects


def _read_user_mesh(file: Path) -> trimesh.Trimesh:
    try:
        mesh = trimesh.load(file, force="mesh", process=True)
    except Exception as err:  # trimesh raises many types for malformed files
        raise MeshLoadError(f"{file}: cannot be read as a mesh ({err})") from err
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise MeshLoadError(f"{file}: contains no triangles")
    if not np.all(np.isfinite(mesh.vertices)):
        raise MeshLoadError(f"{file}: has non-finite vertex coordinates")
    ext = mesh.extents
    if ext.min() <= 1e-6 * max(ext.max(), 1e-12):
        raise MeshLoadError(f"{file}: is flat or degenerate (extents {ext}), it encloses no volume")
    try:
        hull_volume = mesh.convex_hull.volume
    except Exception as err:  # qhull fails on degenerate point sets
        raise MeshLoadError(f"{file}: encloses no volume ({err})") from err
    if hull_volume <= 1e-9 * ext.max() ** 3:
        raise MeshLoadError(f"{file}: encloses no volume")
    if mesh.is_watertight:
        mesh.fix_normals()
    return mesh
