"""Scene bookkeeping: removed objects stay parked, generated scenes say what they left out."""

from __future__ import annotations

import numpy as np

from rgbgrasp_env.clutter_removal_env import ClutterRemovalEnv

SMALL = dict(image_size=(24, 32), num_views=1, num_objects=2)


def test_a_removed_object_stays_where_it_was_parked():
    env = ClutterRemovalEnv(robot="flying", **SMALL)
    env.reset(seed=0)
    world = env.world
    i = int(np.flatnonzero(world.present)[0])
    world.remove_object(i)  # what a successful grasp does
    a, d = world._qpos[i], world._dof[i]
    parked = world.data.qpos[a : a + 7].copy()
    for _ in range(3):  # several steps' worth of simulation: 3 x 2 s
        env._robot.hold(2.0)
    np.testing.assert_allclose(world.data.qpos[a : a + 7], parked, atol=1e-6)
    np.testing.assert_allclose(world.data.qvel[d : d + 6], 0.0, atol=1e-6)
    np.testing.assert_array_equal(parked[:3], world.park_position(i))
    # Objects the scene never placed are parked the same way, from the start of the round.
    for j in np.flatnonzero(~world.present):
        a = world._qpos[j]
        np.testing.assert_allclose(world.data.qpos[a : a + 3], world.park_position(j), atol=1e-6)
    # And a restored object has its weight back: dropped from 0.5 m, it falls.
    world.restore_object(i, [0.45, 0.0, 0.5], [1.0, 0, 0, 0])
    env._robot.hold(0.2)
    assert world.data.qpos[world._qpos[i] + 2] < 0.4


def test_generated_scenes_name_the_objects_they_left_out():
    env = ClutterRemovalEnv(scene="packed", **{**SMALL, "num_objects": 5})
    for seed in range(3):
        _, info = env.reset(seed=seed)
        left_out = {e["name"] for e in info["objects_not_placed"]}
        names = np.array(info["object_names"])
        assert left_out == set(names[~info["gt_object_present"]])
        assert info["objects_at_start"] == 5 - len(left_out)
