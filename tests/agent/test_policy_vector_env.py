"""Agents in a Gymnasium vector environment: each sub-environment acts as it would alone, and a
sub-environment whose round ended is reset instead of planned for."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import rgbgrasp_env  # noqa: F401  (registers the environments)
from rgbgrasp_agent.grasping import SIMULATED_PANDA_HAND, make_detector
from rgbgrasp_agent.policy import VectorAgents, make_agent

TINY = dict(image_size=(48, 64), num_views=3, num_objects=2, robot="flying")
SEED = 1  # sub-environment 0 gets seed 1 (grasps to try), 1 gets seed 2 (none: ends at once)


def _agent(workspace):
    # Without the detector's second try, seed 2's tiny scene gives no grasp (its retry finds one).
    detector = make_detector("antipodal", hand=SIMULATED_PANDA_HAND, retry_contacts=0)
    return make_agent("gt-depth", workspace, detector=detector)


def test_sub_environments_act_as_they_would_alone_and_ended_ones_reset():
    envs = gym.make_vec("RGBGrasp/Pile-v1", num_envs=2, vectorization_mode="sync", **TINY)
    workspace = envs.envs[0].unwrapped.workspace
    agents = VectorAgents([_agent(workspace) for _ in range(2)])
    obs, info = envs.reset(seed=SEED)
    action = agents.act(obs, info)
    assert action["grasp_pose"].shape == (2, 7) and action["width"].shape == (2, 1)

    for i in range(2):
        env = gym.make("RGBGrasp/Pile-v1", **TINY)
        single_obs, single_info = env.reset(seed=SEED + i)
        alone = _agent(workspace).act(single_obs, single_info)
        env.close()
        np.testing.assert_array_equal(action["grasp_pose"][i], alone["grasp_pose"])
        np.testing.assert_array_equal(action["width"][i], alone["width"])
        assert action["no_grasp"][i] == alone["no_grasp"]
    assert action["no_grasp"].tolist() == [0, 1]

    obs, _, terminated, truncated, info = envs.step(action)
    ended = terminated | truncated
    assert ended.tolist() == [False, True]
    action = agents.act(obs, info, ended)
    assert agents.last_plans[1] is None and action["no_grasp"][1] == 1
    assert agents.last_plans[0] is not None
    obs, _, terminated, _, info = envs.step(action)
    assert not terminated[1] and info["objects_removed"][1] == 0  # a fresh round
    envs.close()


def test_bad_batches_are_clear_errors():
    workspace = ((0.30, -0.15, 0.0), (0.60, 0.15, 0.30))
    agent = _agent(workspace)
    with pytest.raises(ValueError, match="its own agent"):
        VectorAgents([agent, agent])
    agents = VectorAgents([agent, _agent(workspace)])
    with pytest.raises(ValueError, match="batched over 2"):
        agents.act({"rgb": np.zeros((3, 1, 4, 4, 3), np.uint8)})
    with pytest.raises(ValueError, match="ended"):
        agents.act({"rgb": np.zeros((2, 1, 4, 4, 3), np.uint8)}, ended=np.zeros(3, bool))
