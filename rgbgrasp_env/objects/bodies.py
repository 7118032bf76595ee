"""Objects into MuJoCo: `add_object_body` adds an `ObjectMesh` to a `mujoco.MjSpec` as a free
body, with a rendered visual mesh geom that carries the material and convex collision geoms
(group `COLLISION_GEOM_GROUP`) that carry the mass and the stiff, torsion-resisting contact
parameters defined here.
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np

from rgbgrasp_env.materials import Material, add_material
from rgbgrasp_env.objects.mesh import ObjectMesh

# Contact parameters of the collision geoms. Torsional friction (condim 4) stops a pinched object
# from spinning about the finger axis; the stiffer solref (time constant 10 ms, needs a timestep
# <= 5 ms) and solimp with a 1 mm transition make stiff contacts: objects at rest on a plane
# sink far less than that transition, whatever their mass in MASS_RANGE_KG.
OBJECT_FRICTION = (1.0, 0.01, 0.0001)
OBJECT_CONDIM = 4
OBJECT_SOLREF = (0.01, 1.0)
OBJECT_SOLIMP = (0.95, 0.99, 0.001, 0.5, 2.0)
COLLISION_GEOM_GROUP = 3
"""MuJoCo geom group of the collision pieces (not rendered by default)."""


def add_object_body(
    spec: mujoco.MjSpec,
    name: str,
    obj: ObjectMesh,
    material: Material,
    pos: Sequence[float],
    quat_wxyz: Sequence[float] = (1.0, 0.0, 0.0, 0.0),
) -> mujoco.MjsBody:
    """Add `obj` to `spec` as a world body `name` with a free joint `name`_joint.

    The body frame is the object frame, placed at `pos` (metres, world frame) with orientation
    `quat_wxyz`. It holds one visual mesh geom `name`_visual (no contacts, no mass, the material,
    group 1 when opaque and 2 when transparent) and collision mesh geoms `name`_collision_<k> in
    group 3 that carry the mass (a uniform density giving `obj.mass`) and the contact parameters
    `OBJECT_FRICTION`, `OBJECT_CONDIM`, `OBJECT_SOLREF`, `OBJECT_SOLIMP`. Assets (meshes,
    material, texture) are prefixed with `name`, which must be unique in the spec.
    """
    mat_name = f"{name}_material"
    add_material(spec, mat_name, material)

    vis = obj.visual
    vis_mesh = spec.add_mesh(name=f"{name}_visual")
    vis_mesh.uservert = np.asarray(vis.vertices, dtype=np.float64).ravel().tolist()
    vis_mesh.userface = np.asarray(vis.faces, dtype=np.int64).ravel().tolist()
    vis_mesh.usernormal = np.asarray(vis.vertex_normals, dtype=np.float64).ravel().tolist()
    vis_mesh.usertexcoord = np.asarray(vis.visual.uv, dtype=np.float64).ravel().tolist()
    # shell inertia accepts open and self-overlapping render meshes (user files, compounds)
    vis_mesh.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL

    body = spec.worldbody.add_body(name=name, pos=list(pos), quat=list(quat_wxyz))
    body.add_freejoint(name=f"{name}_joint")
    body.add_geom(
        name=f"{name}_visual",
        type=mujoco.mjtGeom.mjGEOM_MESH,
        meshname=f"{name}_visual",
        material=mat_name,
        contype=0,
        conaffinity=0,
        group=material.geom_group,
        mass=0.0,
    )
    density = obj.mass / obj.collision_volume
    for k, part in enumerate(obj.collision_parts):
        mesh_name = f"{name}_collision_{k}"
        mesh = spec.add_mesh(name=mesh_name)
        mesh.uservert = np.asarray(part.vertices, dtype=np.float64).ravel().tolist()
        mesh.userface = np.asarray(part.faces, dtype=np.int64).ravel().tolist()
        mesh.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_CONVEX
        body.add_geom(
            name=mesh_name,
            type=mujoco.mjtGeom.mjGEOM_MESH,
            meshname=mesh_name,
            group=COLLISION_GEOM_GROUP,
            density=density,
            friction=list(OBJECT_FRICTION),
            condim=OBJECT_CONDIM,
            solref=list(OBJECT_SOLREF),
            solimp=list(OBJECT_SOLIMP),
            rgba=[0.5, 0.5, 0.5, 1.0],
        )
    return body
