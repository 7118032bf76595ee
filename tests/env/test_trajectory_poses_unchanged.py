"""The built-in trajectories' poses, bit for bit, against poses saved before a refactor.

`trajectory_poses.npz` holds the (V, 4, 4) float64 camera-to-world poses (OpenCV) of every case
below, as `rgbgrasp_env.trajectories` built them at commit 96f0e41, before the approach arc's
geometry moved to `rgbgrasp_task.approach`. Run records name trajectories, not poses, so a run
resumed or verified on later code flies the same views only if these stay equal to the bit.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from rgbgrasp_env.trajectories import (
    TrajectoryConfig,
    approach_trajectory,
    circular_trajectory,
    make_trajectory,
)
from rgbgrasp_task.workspace import Workspace

FIXTURE = Path(__file__).with_name("trajectory_poses.npz")

SHIFTED_WS = Workspace(lower=(0.25, -0.10, 0.02), size=(0.30, 0.20, 0.25))
OTHER_CFG = TrajectoryConfig(
    radius=0.30,
    circle_height=0.50,
    approach_start_height=0.70,
    approach_end_height=0.35,
    approach_arc_deg=120.0,
    centre_azimuth_deg=150.0,
    azimuth_jitter_deg=10.0,
    target_height=0.02,
)

# name -> (spec, workspace, num_views, config, rng seed); built through `make_trajectory`, so the
# registry's jitter draw is covered as well as the geometry
REGISTRY_CASES = {
    "approach-v12-s0": ("approach", Workspace(), 12, TrajectoryConfig(), 0),
    "approach-v12-s1": ("approach", Workspace(), 12, TrajectoryConfig(), 1),
    "approach-v1-s2": ("approach", Workspace(), 1, TrajectoryConfig(), 2),
    "approach-v6-shifted-s3": ("approach", SHIFTED_WS, 6, TrajectoryConfig(), 3),
    "approach-other-cfg-v9-s4": ("approach", Workspace(), 9, OTHER_CFG, 4),
    "approach-arc-180-v12-s5": ("approach-arc-180", Workspace(), 12, TrajectoryConfig(), 5),
    "approach-arc-45-v12-s6": ("approach-arc-45", Workspace(), 12, TrajectoryConfig(), 6),
    "approach-arc-360-v8-s7": ("approach-arc-360", Workspace(), 8, TrajectoryConfig(), 7),
    "approach-arc-22.5-v5-other-s8": ("approach-arc-22.5", SHIFTED_WS, 5, OTHER_CFG, 8),
    "circular-90-v12-s9": ("circular-90", Workspace(), 12, TrajectoryConfig(), 9),
    "circular-180-v12-s10": ("circular-180", Workspace(), 12, TrajectoryConfig(), 10),
    "circular-270-v12-s11": ("circular-270", Workspace(), 12, TrajectoryConfig(), 11),
    "circular-360-v12-s12": ("circular-360", Workspace(), 12, TrajectoryConfig(), 12),
    "circular-360-v7-other-s13": ("circular-360", SHIFTED_WS, 7, OTHER_CFG, 13),
}

# name -> (builder, arguments): the public functions with a fixed azimuth shift (degrees)
DIRECT_CASES = {
    "approach_trajectory-no-shift": (approach_trajectory, (Workspace(), 12, TrajectoryConfig())),
    "approach_trajectory-shift-7.5": (
        approach_trajectory,
        (Workspace(), 12, TrajectoryConfig(), 7.5),
    ),
    "approach_trajectory-no-jitter-arc-200": (
        approach_trajectory,
        (
            Workspace(),
            10,
            dataclasses.replace(TrajectoryConfig(), approach_arc_deg=200.0, azimuth_jitter_deg=0),
        ),
    ),
    "circular_trajectory-135-shift-minus-20": (
        circular_trajectory,
        (SHIFTED_WS, 135.0, 11, OTHER_CFG, -20.0),
    ),
}


def build_case(name: str) -> np.ndarray:
    """The poses of the case `name` as the current code builds them."""
    if name in REGISTRY_CASES:
        spec, workspace, num_views, config, seed = REGISTRY_CASES[name]
        trajectory = make_trajectory(
            spec, workspace, num_views, config, np.random.default_rng(seed)
        )
    else:
        builder, arguments = DIRECT_CASES[name]
        trajectory = builder(*arguments)
    return trajectory.T_world_cam


def write_fixture(path: Path = FIXTURE) -> None:
    """Save every case's poses to `path` (run once, on the code the test pins)."""
    np.savez_compressed(
        path, **{name: build_case(name) for name in [*REGISTRY_CASES, *DIRECT_CASES]}
    )


def test_the_fixture_holds_every_case():
    with np.load(FIXTURE) as saved:
        assert sorted(saved.files) == sorted([*REGISTRY_CASES, *DIRECT_CASES])


@pytest.mark.parametrize("name", [*REGISTRY_CASES, *DIRECT_CASES])
def test_poses_equal_the_saved_ones_bit_for_bit(name):
    with np.load(FIXTURE) as saved:
        expected = saved[name]
    poses = build_case(name)
    assert poses.dtype == np.float64 and poses.shape == expected.shape
    assert poses.tobytes() == expected.tobytes()
