"""Shared scenes for the grasping tests: primitives on the table of the default workspace."""

from __future__ import annotations

import numpy as np
import pytest

from rgbgrasp_task.workspace import Workspace


@pytest.fixture
def workspace() -> Workspace:
    return Workspace()


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)
