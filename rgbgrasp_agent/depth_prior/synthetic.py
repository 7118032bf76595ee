"""Procedural tabletop scenes rendered with MuJoCo: RGB / true depth / segmentation without the env.

Each scene is a textured table with a handful of random primitives (boxes, spheres, cylinders,
capsules, ellipsoids) in diffuse, specular or transparent materials, seen by a free camera looking
down at the workspace from a random pose. The depth of transparent objects is rendered with their
alpha set to 1, so it sees them as solid, like the environment's ground truth. The scenes serve
the tests (no dependency on the environment) and a pre-training set; the shipped prior is trained
on environment renders (see `benchmarks/depth_prior/depth_prior_data.py`).

Rendering is headless: set `MUJOCO_GL=egl` (or `osmesa`) before importing mujoco.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from rgbgrasp_task.workspace import Workspace, WorkspaceLike

MATERIALS = ("diffuse", "specular", "transparent")
_MAX_DEPTH_M = 3.0
_SHAPES = ("box", "sphere", "cylinder", "capsule", "ellipsoid")


@dataclass(frozen=True)
class SyntheticSceneConfig:
    """What the random scenes vary over."""

    min_objects: int = 2
    """Fewest primitives on the table."""
    max_objects: int = 8
    """Most primitives on the table."""
    materials: str = "mixed"
    """'diffuse', 'specular', 'transparent', or 'mixed' (each object draws one of the three)."""
    camera_distance_m: tuple[float, float] = (0.35, 0.75)
    """Range of the camera's distance to its look-at point, metres."""
    camera_elevation_deg: tuple[float, float] = (-85.0, -25.0)
    """Range of the camera's elevation (negative looks down), degrees."""
    fovy_deg: float = 45.0
    """Vertical field of view, degrees."""


def _rgba(rng: np.random.Generator, alpha: float = 1.0) -> str:
    c = rng.uniform(0.05, 0.95, 3)
    return f"{c[0]:.3f} {c[1]:.3f} {c[2]:.3f} {alpha:.3f}"


def _scene_xml(
    rng: np.random.Generator, cfg: SyntheticSceneConfig, lower: np.ndarray, size: np.ndarray
) -> str:
    """MJCF of one random scene; object geoms are named obj<i>, i = 1..n."""
    n = int(rng.integers(cfg.min_objects, cfg.max_objects + 1))
    table_tex = rng.choice(["checker", "gradient", "flat"])
    assets = [
        f'<texture name="table_tex" type="2d" builtin="{table_tex}" rgb1="{_rgba(rng)[:-6]}" '
        f'rgb2="{_rgba(rng)[:-6]}" width="256" height="256" mark="random" random="0.02" '
        f'markrgb="{_rgba(rng)[:-6]}"/>',
        f'<material name="table_mat" texture="table_tex" texrepeat="{rng.uniform(2, 12):.2f} '
        f'{rng.uniform(2, 12):.2f}" reflectance="{rng.uniform(0.0, 0.3):.2f}" '
        f'specular="{rng.uniform(0.0, 0.5):.2f}"/>',
    ]
    geoms = []
    for i in range(1, n + 1):
        material = cfg.materials if cfg.materials != "mixed" else rng.choice(MATERIALS)
        shape = rng.choice(_SHAPES)
        half = rng.uniform(0.012, 0.05, 3)
        if shape == "sphere":
            sz, hz = f"{half[0]:.4f}", half[0]
        elif shape in ("cylinder", "capsule"):
            sz, hz = (
                f"{half[0]:.4f} {half[2]:.4f}",
                half[2] + (half[0] if shape == "capsule" else 0),
            )
        else:
            sz, hz = " ".join(f"{h:.4f}" for h in half), half[2]
        xy = lower[:2] + rng.uniform(0.1, 0.9, 2) * size[:2]
        tilt = rng.uniform(-0.4, 0.4, 2) if rng.random() < 0.4 else np.zeros(2)
        euler = f"{tilt[0]:.3f} {tilt[1]:.3f} {rng.uniform(0, 2 * np.pi):.3f}"
        z = hz * (1.0 - 0.3 * rng.random()) + (0.0 if rng.random() < 0.8 else rng.uniform(0, 0.08))
        alpha = rng.uniform(0.12, 0.45) if material == "transparent" else 1.0
        if material == "specular":
            props = (
                f'specular="{rng.uniform(0.6, 1.0):.2f}" shininess="{rng.uniform(0.6, 1.0):.2f}" '
                f'reflectance="{rng.uniform(0.2, 0.7):.2f}"'
            )
        elif material == "transparent":
            props = (
                f'specular="{rng.uniform(0.3, 1.0):.2f}" shininess="{rng.uniform(0.5, 1.0):.2f}"'
            )
        else:
            props = (
                f'specular="{rng.uniform(0.0, 0.2):.2f}" shininess="{rng.uniform(0.0, 0.3):.2f}"'
            )
        tex = ""
        if material == "diffuse" and rng.random() < 0.3:
            assets.append(
                f'<texture name="t{i}" type="cube" builtin="checker" rgb1="{_rgba(rng)[:-6]}" '
                f'rgb2="{_rgba(rng)[:-6]}" width="64" height="64"/>'
            )
            tex = f'texture="t{i}"'
        assets.append(f'<material name="m{i}" rgba="{_rgba(rng, alpha)}" {props} {tex}/>')
        geoms.append(
            f'<geom name="obj{i}" type="{shape}" size="{sz}" pos="{xy[0]:.4f} {xy[1]:.4f} {z:.4f}" '
            f'euler="{euler}" material="m{i}"/>'
        )
    light_dir = rng.normal(size=3)
    light_dir[2] = -abs(light_dir[2]) - 1.0
    light_dir /= np.linalg.norm(light_dir)
    d = " ".join(f"{v:.3f}" for v in light_dir)
    amb = rng.uniform(0.1, 0.4)
    dif = rng.uniform(0.4, 0.8)
    return f"""<mujoco>
  <visual><global offwidth="640" offheight="480"/><quality shadowsize="0"/>
    <headlight ambient="{amb:.2f} {amb:.2f} {amb:.2f}" diffuse="{dif:.2f} {dif:.2f} {dif:.2f}"/>
  </visual>
  <asset>{"".join(assets)}</asset>
  <worldbody>
    <light directional="true" dir="{d}" castshadow="false" diffuse="0.5 0.5 0.5"/>
    <geom name="table" type="plane" size="1.5 1.5 0.1" material="table_mat"/>
    {"".join(geoms)}
  </worldbody>
</mujoco>"""


class SyntheticSceneRenderer:
    """Renders random scenes; one instance per (height, width), reused across scenes."""

    def __init__(
        self,
        workspace: WorkspaceLike,
        image_size: tuple[int, int] = (240, 320),
        config: SyntheticSceneConfig | None = None,
    ) -> None:
        """`workspace`: where the objects stand and the cameras aim (`.lower`/`.upper` in metres,
        world frame, or a (lower, upper) pair; lower z is the table top)."""
        self.height, self.width = image_size
        self.config = config or SyntheticSceneConfig()
        ws = Workspace.coerce(workspace)
        self.lower, upper = np.asarray(ws.lower), ws.upper
        self.size = upper - self.lower
        self.table_center = self.lower + np.array([0.5, 0.5, 0.0]) * self.size

    def render_scene(self, seed: int, num_views: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One random scene from `num_views` random cameras.

        Returns:
            rgb (V, H, W, 3) uint8; depth_m (V, H, W) float32 z-depth in metres (0 = invalid,
            transparent objects solid); segmentation (V, H, W) int32, object index 1..n, 0 = table.
        """
        rng = np.random.default_rng(seed)
        cfg = self.config
        model = mujoco.MjModel.from_xml_string(_scene_xml(rng, cfg, self.lower, self.size))
        model.vis.global_.fovy = cfg.fovy_deg
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        obj_ids = {
            mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"obj{i}"): i
            for i in range(1, model.ngeom)
        }
        geom_to_obj = np.zeros(model.ngeom + 1, dtype=np.int32)
        for gid, i in obj_ids.items():
            if gid >= 0:
                geom_to_obj[gid] = i
        rgbs, depths, segs = [], [], []
        with mujoco.Renderer(model, self.height, self.width) as renderer:
            for _ in range(num_views):
                cam = mujoco.MjvCamera()
                cam.type = mujoco.mjtCamera.mjCAMERA_FREE
                target = self.table_center + np.array(
                    [*rng.uniform(-0.1, 0.1, 2), rng.uniform(0.0, 0.06)]
                )
                cam.lookat[:] = target
                cam.distance = rng.uniform(*cfg.camera_distance_m)
                cam.elevation = rng.uniform(*cfg.camera_elevation_deg)
                cam.azimuth = rng.uniform(0.0, 360.0)
                renderer.update_scene(data, cam)
                rgbs.append(renderer.render().copy())
                alpha = model.mat_rgba[:, 3].copy()
                model.mat_rgba[:, 3] = 1.0  # depth and segmentation see transparent objects solid
                renderer.enable_depth_rendering()
                renderer.update_scene(data, cam)
                depths.append(renderer.render().astype(np.float32))
                renderer.disable_depth_rendering()
                renderer.enable_segmentation_rendering()
                renderer.update_scene(data, cam)
                seg = renderer.render()
                renderer.disable_segmentation_rendering()
                model.mat_rgba[:, 3] = alpha
                geom = np.where(seg[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM), seg[..., 0], -1)
                segs.append(np.where(geom >= 0, geom_to_obj[np.clip(geom, 0, None)], 0))
        depth = np.stack(depths)
        # Rays that miss the table end at the far clip plane: no valid depth there.
        depth[~np.isfinite(depth) | (depth > _MAX_DEPTH_M)] = 0.0
        return np.stack(rgbs), depth, np.stack(segs).astype(np.int32)
