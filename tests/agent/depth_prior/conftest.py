"""Shared fixtures: a few small procedural scenes rendered once per test session."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from benchmarks.depth_prior.depth_prior_data import DatasetConfig, generate  # noqa: E402
from rgbgrasp_task.workspace import Workspace  # noqa: E402


@pytest.fixture(scope="session")
def small_shards(tmp_path_factory: pytest.TempPathFactory) -> list:
    """Three shards of 96x128 synthetic views (mixed / diffuse / transparent scenes)."""
    out = tmp_path_factory.mktemp("shards")
    cfg = DatasetConfig(
        out=str(out),
        source="synthetic",
        num_shards=3,
        scenes_per_shard=1,
        synthetic_views_per_scene=4,
        image_height=96,
        image_width=128,
        materials=("mixed", "diffuse", "transparent"),
        seed=7,
    )
    return generate(cfg, log=False)


@pytest.fixture(scope="session")
def scene_320x240() -> dict[str, np.ndarray]:
    """Two views of one full-size mixed-material synthetic scene."""
    from rgbgrasp_agent.depth_prior.synthetic import SyntheticSceneRenderer

    rgb, depth, seg = SyntheticSceneRenderer(Workspace(), (240, 320)).render_scene(
        seed=3, num_views=2
    )
    return {"rgb": rgb, "depth_m": depth, "segmentation": seg}
