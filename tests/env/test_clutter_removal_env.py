"""The clutter-removal environment through its Gymnasium interface (small images, few views)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import rgbgrasp_env  # noqa: F401  (registers the ids)
from rgbgrasp_task.frames import backproject, look_at
from rgbgrasp_env.clutter_removal_env import TrajectoryUnreachableError
from rgbgrasp_task.grasp import grasp_action
from rgbgrasp_env.oracle_grasps import top_down_grasp

IDS = ["RGBGrasp/Pile-v0", "RGBGrasp/Packed-v0"]
SMALL = dict(image_size=(48, 64), num_views=3, num_objects=2)


def make(env_id: str = "RGBGrasp/Packed-v0", **kwargs) -> gym.Env:
    return gym.make(env_id, **{**SMALL, **kwargs})


@pytest.mark.parametrize("env_id", IDS)
def test_check_env_passes(env_id):
    env = make(env_id, robot="flying", sensor_depth=True)
    check_env(env.unwrapped, skip_render_check=True)
    env.close()


@pytest.mark.parametrize("env_id", IDS)
def test_same_seed_same_scene_and_observations(env_id):
    a, b = make(env_id), make(env_id)
    obs_a, info_a = a.reset(seed=3)
    obs_b, info_b = b.reset(seed=3)
    for key in obs_a:
        np.testing.assert_array_equal(obs_a[key], obs_b[key])
    np.testing.assert_array_equal(info_a["gt_object_poses"], info_b["gt_object_poses"])
    assert info_a["object_names"] == info_b["object_names"]
    obs_c, _ = a.reset(seed=4)
    assert not np.array_equal(obs_a["rgb"], obs_c["rgb"])


def test_observation_layout_and_ground_truth():
    env = make(materials="transparent", sensor_depth=True, num_views=2)
    obs, info = env.reset(seed=1)
    assert obs["rgb"].shape == (2, 48, 64, 3) and obs["rgb"].dtype == np.uint8
    assert obs["cam2world_cv"].shape == (2, 4, 4)
    assert obs["sensor_depth"].shape == (2, 48, 64) and obs["sensor_depth"].dtype == np.float32
    assert info["gt_depth"].shape == (2, 48, 64)
    assert set(info["object_materials"]) == {"transparent"}
    # The sensor sees through glass: where a transparent object is, its depth lies behind it
    # (or is a hole), while ground truth sees the glass itself.
    glass = info["gt_segmentation"] > 0
    assert glass.any()
    sensed = obs["sensor_depth"][glass]
    truth = info["gt_depth"][glass]
    valid = sensed > 0
    assert np.median(sensed[valid] - truth[valid]) > 0.01


def test_views_project_table_pixels_onto_the_table():
    """Pose and intrinsics conventions: back-projected table pixels must land on z = 0."""
    env = make()
    obs, info = env.reset(seed=0)
    K = obs["intrinsic_cv"]
    for v in range(len(obs["rgb"])):
        table = (info["gt_segmentation"][v] == 0) & (info["gt_depth"][v] > 0)
        depth = np.where(table, info["gt_depth"][v], 0.0)
        points = backproject(depth, obs["cam2world_cv"][v], K)
        near = np.linalg.norm(points[:, :2] - env.unwrapped.workspace.table_center[:2], axis=1)
        assert np.abs(points[near < 0.3, 2]).max() < 2e-3


def test_render_views_depth_of_the_table_from_straight_above():
    env = make(num_objects=1)
    env.reset(seed=0)
    ws = env.unwrapped.workspace
    corner = np.array([ws.lower[0] - 0.1, ws.lower[1] - 0.1, 0.0])  # a bare table spot
    T = look_at(corner + [0, 0, 0.5], corner, up=(1.0, 0.0, 0.0))
    out = env.unwrapped.render_views(T[None])
    centre = out["gt_depth"][0, 20:28, 28:36]
    np.testing.assert_allclose(centre, 0.5, atol=1e-3)


def test_camera_pose_follows_arm_kinematics_near_the_requested_views():
    env = make(num_views=4, trajectory="circular-180")
    obs, info = env.reset(seed=2)
    reached = obs["cam2world_cv"]
    target = info["target_cam2world_cv"]
    np.testing.assert_allclose(reached[:, :3, 3], target[:, :3, 3], atol=3e-3)
    # The optical axis is the requested one (the roll about it is free).
    cosines = np.einsum("vi,vi->v", reached[:, :3, 2], target[:, :3, 2])
    assert cosines.min() > np.cos(0.03)


def test_unreachable_user_trajectory_is_reported():
    far = look_at([2.0, 0.0, 0.5], [2.5, 0.0, 0.0])
    env = make(trajectory=far[None])
    with pytest.raises(TrajectoryUnreachableError, match="outside the Panda's reach"):
        env.reset(seed=0)
    flying = make(trajectory=far[None], robot="flying")
    obs, _ = flying.reset(seed=0)
    np.testing.assert_allclose(obs["cam2world_cv"][0], far, atol=1e-6)


def _grasp_action(position, width=0.05, quat=(0.0, 1.0, 0.0, 0.0)):
    return {"grasp_pose": np.array([*position, *quat]), "width": np.array([width]), "no_grasp": 0}


def test_bad_actions():
    env = make(robot="flying")
    env.reset(seed=0)
    centre = env.unwrapped.workspace.center
    with pytest.raises(ValueError, match="NaN"):
        env.step(_grasp_action([np.nan, 0, 0]))
    with pytest.raises(ValueError, match="7 numbers"):
        env.step({"grasp_pose": np.zeros(6), "width": np.array([0.05]), "no_grasp": 0})
    with pytest.raises(ValueError, match="missing"):
        env.step({"grasp_pose": np.zeros(7)})
    _, reward, terminated, _, info = env.step(_grasp_action(centre, quat=(0.5, 0.5, 0.0, 0.0)))
    assert reward == 0 and info["failure_reason"] == "invalid_action"
    assert "not a rotation" in info["invalid_action"] and not terminated
    _, reward, terminated, _, info = env.step(_grasp_action(centre + [1.0, 0, 0]))
    assert (
        info["failure_reason"] == "invalid_action"
        and "outside the workspace" in info["invalid_action"]
    )
    assert terminated and info["attempts"] == 2  # two consecutive failures end the round


def test_no_grasp_ends_the_round_without_an_attempt():
    env = make(robot="flying")
    env.reset(seed=0)
    action = _grasp_action([0.4, 0.0, 0.05])
    action["no_grasp"] = 1
    _, reward, terminated, _, info = env.step(action)
    assert terminated and reward == 0 and info["outcome"] == "no_grasp" and info["attempts"] == 0


@pytest.mark.parametrize("robot", ["panda", "flying"])
def test_oracle_grasps_clear_isolated_objects(robot):
    env = make(num_objects=1, num_views=1, robot=robot)
    successes = 0
    for seed in range(4):
        env.reset(seed=seed)
        world = env.unwrapped.world
        i = int(np.flatnonzero(world.present)[0])
        grasp = top_down_grasp(world, i)
        assert grasp is not None
        _, reward, terminated, _, info = env.step(grasp_action(grasp.T_world_tcp, grasp.width))
        successes += reward
        if reward:
            assert terminated and info["objects_remaining"] == 0 and info["objects_removed"] == 1
    assert successes >= 3


def test_a_grasp_in_empty_space_fails_with_a_reason():
    env = make(num_objects=1, robot="flying")
    env.reset(seed=0)
    ws = env.unwrapped.workspace
    _, reward, _, _, info = env.step(_grasp_action([ws.lower[0] + 0.01, ws.lower[1] + 0.01, 0.05]))
    assert reward == 0 and info["failure_reason"] == "nothing_grasped"


def test_user_mesh_folder(tmp_path):
    import trimesh

    trimesh.creation.box((0.04, 0.05, 0.06)).export(tmp_path / "block.stl")
    trimesh.creation.cylinder(0.02, 0.08).export(tmp_path / "can.obj")
    env = make(object_set=str(tmp_path), num_objects=2)
    _, info = env.reset(seed=0)
    assert set(info["object_names"]) <= {"user_block", "user_can"}


def test_bad_arguments_have_clear_errors():
    with pytest.raises(ValueError, match="unknown trajectory"):
        make(trajectory="spiral")
    with pytest.raises(ValueError, match="unknown materials"):
        make(materials="wood")
    with pytest.raises(ValueError, match="unknown robot"):
        make(robot="ur5")


def test_overview_render_for_videos():
    env = make(render_mode="rgb_array", robot="flying")
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (480, 640, 3) and frame.dtype == np.uint8 and frame.std() > 5
    env.close()


def test_runs_in_a_vector_env():
    envs = gym.make_vec("RGBGrasp/Packed-v0", num_envs=2, vectorization_mode="sync", **SMALL)
    obs, info = envs.reset(seed=0)
    assert obs["rgb"].shape == (2, 3, 48, 64, 3)
    action = {
        "grasp_pose": np.tile([0.45, 0.0, 0.05, 0.0, 1.0, 0.0, 0.0], (2, 1)),
        "width": np.full((2, 1), 0.05),
        "no_grasp": np.array([0, 1]),
    }
    _, _, terminated, _, info = envs.step(action)
    assert terminated[1] and info["outcome"][1] == "no_grasp"
    envs.close()


def test_record_video_wrapper_writes_a_video(tmp_path):
    from gymnasium.wrappers import RecordVideo

    env = RecordVideo(
        make(render_mode="rgb_array", robot="flying"), str(tmp_path), episode_trigger=lambda e: True
    )
    env.reset(seed=0)
    for _ in range(3):
        if env.step(_grasp_action([0.45, 0.0, 0.05]))[2]:
            break
    env.close()
    videos = list(tmp_path.glob("*.mp4"))
    assert len(videos) == 1 and videos[0].stat().st_size > 1000
