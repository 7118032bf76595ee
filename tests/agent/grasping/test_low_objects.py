"""Low objects (5 to 20 mm tall as they rest): the detector pinches them on its pads with the
hand's lowest point above the table, the exact hand check agrees with it, and the grasp holds in
the environment with true depth."""

from __future__ import annotations

import numpy as np
import pytest

from rgbgrasp_agent.grasping.antipodal import AntipodalGraspDetector
from rgbgrasp_agent.grasping.antipodal.candidates import Candidates, lowest_point_offsets
from rgbgrasp_agent.grasping.antipodal.evaluate import corner_heights
from rgbgrasp_agent.grasping.synthetic import Primitive, sample_scene
from rgbgrasp_task.hand import PANDA_HAND, SIMULATED_PANDA_HAND
from rgbgrasp_task.hand_collision import hand_below_table, in_collision

YAW = np.deg2rad(30.0)
NARROW = np.array([np.cos(YAW), np.sin(YAW), 0.0])


@pytest.mark.parametrize(("height", "seed"), [(0.006, 0), (0.009, 1), (0.014, 2)])
def test_a_low_tile_is_pinched_on_the_pads_clear_of_the_table(workspace, height, seed):
    tile = Primitive("box", (0.025, 0.05, height), (0.45, 0.0), YAW)
    cloud = sample_scene([tile], 15000, np.random.default_rng(seed), table_fraction=0.7)
    detector = AntipodalGraspDetector()
    grasps = detector.detect_points(cloud, workspace)
    assert grasps, detector.last_counts
    clearance = detector.config.table_clearance
    tile_points = cloud[cloud[:, 2] > 1e-4]
    for g in grasps:
        # The hand's lowest corner keeps the clearance; no part of the hand enters the tile.
        assert not hand_below_table(g, 0.0, clearance=clearance - 1e-4)
        assert not in_collision(tile_points, g, table_z=0.0, sweep=0.10, margin=-0.001)
        # The pads hold the tile: their span along the approach takes in its top.
        tips_z = g.position[2] + PANDA_HAND.tip_z * g.approach[2]
        assert tips_z < height - 0.0015
    # Closing square to the tile's faces (across its 25 mm or its 50 mm: both fit the hand).
    axes = np.abs([grasps[0].closing @ NARROW, grasps[0].closing @ np.cross([0, 0, 1], NARROW)])
    assert axes.max() > np.cos(np.deg2rad(10.0))


def test_the_former_detector_grasps_nothing_that_low(workspace):
    tile = Primitive("box", (0.025, 0.05, 0.009), (0.45, 0.0), YAW)
    cloud = sample_scene([tile], 15000, np.random.default_rng(1), table_fraction=0.7)
    assert AntipodalGraspDetector(plan_on_pads=False).detect_points(cloud, workspace) == []


@pytest.mark.parametrize("hand", [PANDA_HAND, SIMULATED_PANDA_HAND])
def test_the_lowest_point_is_the_lowest_corner_the_table_check_reads(hand):
    """`lowest_point_offsets` (the floor candidate's depth) against `corner_heights` (the
    table check) on random hand poses, fingers at their widest."""
    rng = np.random.default_rng(0)
    n = 200
    z = rng.normal(size=(n, 3))
    z[:, 2] = -np.abs(z[:, 2]) - 0.3
    z /= np.linalg.norm(z, axis=1, keepdims=True)
    y = np.cross(z, rng.normal(size=(n, 3)))
    y /= np.linalg.norm(y, axis=1, keepdims=True)
    x = np.cross(y, z)
    zeros = np.zeros(n)
    c = Candidates(
        tcp=np.zeros((n, 3)), z=z, y=y, x=x, di=zeros.astype(int), c_depth=zeros,
        cu=zeros, cv=zeros, yu=zeros, yv=zeros, xu=zeros, xv=zeros,
        width=np.full(n, hand.max_width), position=np.zeros((n, 3)),
    )  # fmt: skip
    expected = corner_heights(c, hand).min(axis=1)
    np.testing.assert_allclose(lowest_point_offsets(x, y, z, hand), expected, atol=1e-12)


@pytest.mark.parametrize("seed", [1, 4])  # a 6.1 mm disc, an 8.7 mm tile
def test_a_grasp_the_detector_accepts_on_a_low_object_is_free_and_holds(seed):
    """With true depth: the grasp is collision-free by the exact hand check against the true
    surfaces, and the environment's Franka hand lifts the object with it."""
    import gymnasium as gym

    import rgbgrasp_env  # noqa: F401
    from rgbgrasp_agent.policy import make_agent
    from rgbgrasp_env.oracle_grasps import object_surface_points

    env = gym.make("RGBGrasp/Packed-v1", object_set="low", num_objects=1, materials="diffuse",
                   image_size=(120, 160))  # fmt: skip
    obs, info = env.reset(seed=seed)
    hand, world = env.unwrapped.hand, env.unwrapped.world
    assert world.objects[0].mesh.extents[2] < 0.009
    agent = make_agent("gt-depth", env.unwrapped.workspace, hand=hand)
    plan = agent.decide(obs, info)
    assert plan.grasp is not None, agent.detector.last_counts
    surface = object_surface_points(world, 0, 4000)
    pregrasp = env.unwrapped.grasp_config.pregrasp_distance
    assert not in_collision(surface, plan.grasp, table_z=0.0, hand=hand, sweep=pregrasp)
    tips_z = plan.grasp.position[2] + hand.tip_z * plan.grasp.approach[2]
    assert tips_z < surface[:, 2].max() - 0.002  # the pads reach down the object's side
    _, reward, _, _, step_info = env.step(plan.action)
    assert reward == 1.0, step_info.get("failure_reason")
    env.close()
