"""Test-wide set-up: headless rendering must be chosen before anything imports mujoco; the
default workspace and a seeded generator as fixtures."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from rgbgrasp_task.workspace import Workspace  # noqa: E402


@pytest.fixture
def workspace() -> Workspace:
    return Workspace()


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)
