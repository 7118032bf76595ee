"""The objects of the clutter scenes: a procedural train/test set, a low set, user meshes, and
MuJoCo bodies.

Every object is an `ObjectMesh` (`mesh`): a textured visual mesh plus convex collision pieces, both
in the object frame (metres; origin at the centre of the bounding box's bottom face, z up, so z = 0
is the face it rests on when upright). The built-in set (`procedural`) is generated with trimesh
from a seed in nine families; the low set (`low`), flat objects 5 to 20 mm tall, in four more;
`sets` names the built-in sets ("train", "test", "low", "test+low"); user meshes come from a folder
(`mesh_folder`); cups, bowls and concave user meshes are decomposed with CoACD (`decomposition`),
whose results are cached on disk (`$RGBGRASP_CACHE`, default `~/.cache/rgbgrasp`) because it takes
seconds per mesh; shared mesh operations live in `geometry`; `add_object_body` (`bodies`) puts an
object into a `mujoco.MjSpec` as a free body. Every public name of these modules is re-exported
here.
"""

from rgbgrasp_env.objects.bodies import (
    COLLISION_GEOM_GROUP,
    OBJECT_CONDIM,
    OBJECT_FRICTION,
    OBJECT_SOLIMP,
    OBJECT_SOLREF,
    add_object_body,
)
from rgbgrasp_env.objects.decomposition import (
    COACD_PARAMS,
    MAX_CONVEX_PARTS,
    REPAIR_RESOLUTION,
    cache_dir,
    convex_decomposition,
)
from rgbgrasp_env.objects.geometry import TEXTURE_TILE_M
from rgbgrasp_env.objects.geometry import _recentre as _recentre  # used by the tests
from rgbgrasp_env.objects.geometry import _rests_upright as _rests_upright  # used by the tests
from rgbgrasp_env.objects.low import (
    LOW_FAMILIES,
    LOW_FAMILY_BUILDERS,
    LOW_HEIGHT_RANGE_M,
    LOW_PER_FAMILY,
    low_object_set,
)
from rgbgrasp_env.objects.mesh import (
    GRIPPER_MAX_OPENING_M,
    MASS_RANGE_KG,
    MeshLoadError,
    ObjectMesh,
)
from rgbgrasp_env.objects.mesh_folder import (
    DEFAULT_FIT_SIZE_M,
    MESH_FIT_MODES,
    MESH_SUFFIXES,
    FitMode,
    load_mesh_folder,
    mesh_files,
)
from rgbgrasp_env.objects.procedural import (
    DEFAULT_PER_FAMILY,
    DENSITY_RANGE_KG_M3,
    FAMILIES,
    FAMILY_BUILDERS,
    Shape,
    Split,
    make_object,
    procedural_object_set,
)
from rgbgrasp_env.objects.procedural import _revolved as _revolved  # used by the tests
from rgbgrasp_env.objects.sets import (
    BUILT_IN_OBJECT_SETS,
    built_in_object_set,
    is_built_in_object_set,
)

__all__ = [
    "BUILT_IN_OBJECT_SETS",
    "LOW_FAMILIES",
    "LOW_FAMILY_BUILDERS",
    "LOW_HEIGHT_RANGE_M",
    "LOW_PER_FAMILY",
    "COACD_PARAMS",
    "COLLISION_GEOM_GROUP",
    "DEFAULT_FIT_SIZE_M",
    "DEFAULT_PER_FAMILY",
    "DENSITY_RANGE_KG_M3",
    "FAMILIES",
    "FAMILY_BUILDERS",
    "GRIPPER_MAX_OPENING_M",
    "MASS_RANGE_KG",
    "MAX_CONVEX_PARTS",
    "MESH_FIT_MODES",
    "MESH_SUFFIXES",
    "OBJECT_CONDIM",
    "OBJECT_FRICTION",
    "OBJECT_SOLIMP",
    "OBJECT_SOLREF",
    "REPAIR_RESOLUTION",
    "TEXTURE_TILE_M",
    "FitMode",
    "MeshLoadError",
    "ObjectMesh",
    "Shape",
    "Split",
    "add_object_body",
    "built_in_object_set",
    "is_built_in_object_set",
    "low_object_set",
    "cache_dir",
    "convex_decomposition",
    "load_mesh_folder",
    "mesh_files",
    "make_object",
    "procedural_object_set",
]
