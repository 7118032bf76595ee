"""User objects from a folder of `.obj`/`.stl` files: `load_mesh_folder` reads and validates
each file (`MeshLoadError` names a bad one), rescales it uniformly to a target graspable size,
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

FitMode = Literal["longest", "narrow"]

MESH_SUFFIXES = (".obj", ".stl")


def load_mesh_folder(
    path: str | os.PathLike[str],
    target_size: float = 0.05,
    fit: FitMode = "narrow",
    density: float = 600.0,
    cache: Path | None = None,
) -> list[ObjectMesh]:
    """Every `.obj`/`.stl` file in folder `path` (sorted by name) as an object of family "user".

    Meshes are taken as z up and rescaled uniformly: with `fit="narrow"` so that the narrower
    horizontal extent is `target_size` metres (what the gripper must span; keep it under
    `GRIPPER_MAX_OPENING_M`), with `fit="longest"` so that the longest side is `target_size`.
    They are recentred to the object-frame convention; a mesh whose volume is less than 97% of
    its convex hull's (or that is not watertight) is decomposed with CoACD, otherwise it collides
    as its hull. Their own textures are replaced by box-projected texture coordinates.

    Raises FileNotFoundError for a missing folder and `MeshLoadError` naming the file for one that
    cannot be read, holds no triangles, has non-finite vertices or encloses no volume, or when
    the folder holds no mesh file.
    """
    folder = Path(path)
    if not folder.is_dir():
        raise FileNotFoundError(f"mesh folder {folder} does not exist")
    if fit not in ("narrow", "longest"):
        raise ValueError(f"unknown fit {fit!r}; expected 'narrow' or 'longest'")
    if not 0.0 < target_size:
        raise ValueError(f"target_size must be positive metres, got {target_size}")
    files = sorted(p for p in folder.iterdir() if p.suffix.lower() in MESH_SUFFIXES)
    if not files:
        raise MeshLoadError(f"no {'/'.join(MESH_SUFFIXES)} files in {folder}")
    objects, names = [], set()
    for file in files:
        mesh = _read_user_mesh(file)
        ext = mesh.extents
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
