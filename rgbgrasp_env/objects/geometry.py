"""Geometry helpers on trimesh meshes, shared by the object modules and free of project state:
the convex hull of a point set, recentring to the object frame (origin at the centre of the
bounding box's bottom face), box-projected texture coordinates (`TEXTURE_TILE_M` metres per
unit) and the centre of mass and upright-stability test of a set of convex pieces. Lengths are
metres, z up.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import trimesh
from scipy.spatial import ConvexHull

TEXTURE_TILE_M = 0.10
"""Metres of surface per unit of texture coordinate (one texture repeat per 10 cm)."""


def _hull(points: np.ndarray) -> trimesh.Trimesh:
    return trimesh.Trimesh(vertices=np.asarray(points, dtype=float)).convex_hull


def _with_texcoords(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """A copy of `mesh` with normals and box-projected UVs, vertices split where needed.

    Vertices are first split along sharp edges (> 30 degrees) so that smooth surfaces keep smooth
    normals and boxes keep flat faces; then each face takes its texture coordinates from the two
    coordinates orthogonal to its dominant normal axis, so any shape, including user meshes,
    gets an undistorted texture without an unwrapping step.
    """
    smooth = trimesh.graph.smooth_shade(mesh, angle=np.radians(30.0), facet_minarea=None)
    normals = np.asarray(smooth.vertex_normals)
    axis = np.argmax(np.abs(smooth.face_normals), axis=1)
    keys = smooth.faces * 3 + axis[:, None]
    unique, inverse = np.unique(keys.ravel(), return_inverse=True)
    source, source_axis = unique // 3, unique % 3
    vertices = smooth.vertices[source]
    uv_axes = np.array([[1, 2], [0, 2], [0, 1]])[source_axis]
    uv = np.take_along_axis(vertices, uv_axes, axis=1) / TEXTURE_TILE_M
    return trimesh.Trimesh(
        vertices=vertices,
        faces=inverse.reshape(-1, 3),
        vertex_normals=normals[source],
        visual=trimesh.visual.TextureVisuals(uv=uv),
        process=False,
    )


def _recentre(meshes: Sequence[trimesh.Trimesh], bounds: np.ndarray) -> None:
    """Translate meshes in place so that the bottom-face centre of `bounds` is the origin."""
    offset = -np.array(
        [(bounds[0, 0] + bounds[1, 0]) / 2, (bounds[0, 1] + bounds[1, 1]) / 2, bounds[0, 2]]
    )
    for m in meshes:
        m.apply_translation(offset)


def _centre_of_mass(parts: Sequence[trimesh.Trimesh]) -> np.ndarray:
    volumes = np.array([p.volume for p in parts])
    centres = np.array([p.center_mass for p in parts])
    return (volumes[:, None] * centres).sum(axis=0) / volumes.sum()


def _rests_upright(parts: Sequence[trimesh.Trimesh], max_tilt_deg: float = 8.0) -> bool:
    """Whether the object stands on its z = 0 face and survives a tilt of `max_tilt_deg`.

    The support polygon is the hull of the vertices within 0.5 mm of z = 0; the object topples
    once tilted by atan(d / h), with d the distance from the centre of mass's projection to the
    polygon's nearest edge and h the centre of mass's height.
    """
    verts = np.concatenate([p.vertices for p in parts])
    support = verts[verts[:, 2] < 5e-4][:, :2]
    if len(support) < 3 or np.ptp(support, axis=0).min() < 1e-4:
        return False
    try:
        hull = ConvexHull(support)
    except Exception:  # collinear support points: a line, not a face
        return False
    com = _centre_of_mass(parts)
    inside = -(hull.equations[:, :2] @ com[:2] + hull.equations[:, 2])  # distance to each edge
    return bool(inside.min() > com[2] * np.tan(np.radians(max_tilt_deg)))
