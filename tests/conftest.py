"""Test-wide set-up: headless rendering must be chosen before anything imports mujoco; the
default workspace and a seeded generator as fixtures.

Markers (registered in pyproject.toml's `[tool.pytest.ini_options]`):

- `slow`: a test that takes more than about 5 s because it uses full-size images or training
  steps, or because it runs a study. The default suite (`pytest`, and so `.ci/run`) runs it;
  `pytest -m "not slow"` leaves it out, for a quick check while developing.
"""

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
