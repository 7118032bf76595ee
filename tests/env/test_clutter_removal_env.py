"""The clutter-removal environment through its Gymnasium interface (small images, few views)."""

from __future__ import annotations

import inspect
import warnings

import gymnasium as gym
import mujoco
import numpy as np
import pytest
import trimesh
from gymnasium.utils.env_checker import check_env
from gymnasium.utils.passive_env_checker import data_shares_objects

import rgbgrasp_env  # noqa: F401  (registers the ids)
from rgbgrasp_env.clutter_removal_env import (
    CAPTURE_MOVE_TOLERANCE,
    ClutterRemovalEnv,
    TrajectoryClearanceError,
    TrajectoryUnreachableError,
)
from rgbgrasp_env.oracle_grasps import top_down_grasp
from rgbgrasp_env.robot import ARM_JOINTS, HOME_Q
from rgbgrasp_task.frames import backproject, look_at
from rgbgrasp_task.grasp import grasp_action
from rgbgrasp_task.workspace import Workspace

IDS = ["RGBGrasp/Pile-v1", "RGBGrasp/Packed-v1"]
SMALL = dict(image_size=(48, 64), num_views=3, num_objects=2)


def make(env_id: str = "RGBGrasp/Packed-v1", **kwargs) -> gym.Env:
    return gym.make(env_id, **{**SMALL, **kwargs})


def test_the_argument_check_defaults_to_what_the_environment_defaults_to():
    """`check_env_arguments` (what a run checks before its first round) and the constructor
    list their defaults apart: they must stay the same, or a check would pass for another
    environment than the one built."""
    from rgbgrasp_env.clutter_removal_env import check_env_arguments

    checked = inspect.signature(check_env_arguments).parameters
    built = inspect.signature(ClutterRemovalEnv.__init__).parameters
    assert set(checked) <= set(built)
    assert {n: p.default for n, p in checked.items()} == {n: built[n].default for n in checked}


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


def test_the_hidden_robot_leaves_no_trace_in_the_views():
    # Neither its geoms nor its sites (the model's 1 cm `end_effector` sphere once showed in
    # every view, RGB and depth) may depend on where the arm is.
    env = make(num_objects=2)
    obs, _ = env.reset(seed=0)
    world = env.unwrapped.world
    before = env.unwrapped.render_views(obs["cam2world_cv"])
    for name in ARM_JOINTS:
        world.data.qpos[world.model.joint(name).qposadr[0]] += 0.3
    mujoco.mj_forward(world.model, world.data)
    after = env.unwrapped.render_views(obs["cam2world_cv"])
    for key in ("rgb", "gt_depth", "gt_segmentation"):
        np.testing.assert_array_equal(before[key], after[key], err_msg=key)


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


def test_a_capture_refused_after_an_attempt_truncates_the_round(monkeypatch):
    """An attempt that leaves an object in the next trajectory's way ends the round there: the
    step still reports the attempt, the observation is the last one captured, and
    `capture_refused` says why; no exception escapes the step."""
    env = make("RGBGrasp/Pile-v1", num_objects=2, max_consecutive_failures=3)
    _, info = env.reset(seed=0)
    assert "capture_refused" not in info
    ws = env.unwrapped.workspace
    empty = _grasp_action([ws.lower[0] + 0.01, ws.lower[1] + 0.01, 0.05])
    _, _, terminated, truncated, info = env.step(empty)
    assert not terminated and not truncated and info["capture_refused"] == ""

    def refuse(traj, plans):
        raise TrajectoryClearanceError(
            "1 of 3 views of trajectory 'approach' cannot be captured: view 0 too close",
            {0: "capture clearance"},
        )

    last = env.unwrapped._obs
    monkeypatch.setattr(env.unwrapped, "_refuse_bad_views", refuse)
    next_obs, reward, terminated, truncated, info = env.step(empty)
    assert truncated and not terminated and reward == 0.0
    assert "view 0 too close" in info["capture_refused"]
    assert info["outcome"] == "failure" and info["attempts"] == 2
    assert info["capture_moved_objects"] == [] and "capture_s" in info["timing"]
    np.testing.assert_array_equal(next_obs["rgb"], last["rgb"])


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
    envs = gym.make_vec("RGBGrasp/Packed-v1", num_envs=2, vectorization_mode="sync", **SMALL)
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


# -- captures never move the clutter (issue 22) -------------------------------------------------


def _into_the_pile(workspace: Workspace) -> np.ndarray:
    """A safe view, then the issue's view: the camera 4 cm above the table, beside the pile."""
    c = workspace.table_center + [0.0, 0.0, 0.05]
    return np.stack(
        [
            look_at(c + [-0.22, 0.0, 0.40], c),
            look_at([c[0] - 0.15, c[1] + 0.05, 0.04], c + [0.1, 0.0, -0.03]),
        ]
    )


def _object_poses(env: gym.Env) -> np.ndarray:
    world = env.unwrapped.world
    return np.stack([world.object_pose(i) for i in np.flatnonzero(world.present)])


def test_a_view_inside_the_clutter_is_refused_before_the_arm_moves():
    poses = _into_the_pile(Workspace())
    safe = make("RGBGrasp/Pile-v1", num_objects=4, trajectory=poses[:1])
    safe.reset(seed=0)  # the same scene: user poses draw nothing from the generator
    env = make("RGBGrasp/Pile-v1", num_objects=4, trajectory=poses)
    with pytest.raises(TrajectoryClearanceError, match="view 1 ") as error:
        env.reset(seed=0)
    assert set(error.value.problems) == {1} and "capture clearance" in error.value.problems[1]
    assert isinstance(error.value, TrajectoryUnreachableError)  # caught where those are
    # Nothing moved: the objects lie as the scene left them and the arm is at its ready pose.
    np.testing.assert_array_equal(_object_poses(env), _object_poses(safe))
    data = env.unwrapped.world.data
    arm = [env.unwrapped.world.model.joint(j).qposadr[0] for j in ARM_JOINTS]
    np.testing.assert_array_equal(data.qpos[arm], HOME_Q)


def test_objects_a_capture_moves_are_reported(monkeypatch):
    # With the clearance check switched off, the arm ploughs through the pile on its way to the
    # low view; the capture says which objects moved, and by how much.
    monkeypatch.setattr(ClutterRemovalEnv, "_capture_obstacles", lambda self: None)
    env = make("RGBGrasp/Pile-v1", num_objects=4, trajectory=_into_the_pile(Workspace()))
    _, info = env.reset(seed=0)
    moved = info["capture_moved_objects"]
    assert moved, "the arm swept the pile, so objects moved"
    tolerance_m, tolerance_deg = CAPTURE_MOVE_TOLERANCE
    for entry in moved:
        assert entry["name"] == info["object_names"][entry["index"]]
        assert entry["distance_m"] > tolerance_m or entry["rotation_deg"] > tolerance_deg


def test_built_in_captures_move_nothing():
    for trajectory in ("approach", "circular-360"):
        env = make("RGBGrasp/Pile-v1", num_objects=4, num_views=4, trajectory=trajectory)
        _, info = env.reset(seed=1)
        assert info["capture_moved_objects"] == []


def test_every_unreachable_view_is_named():
    ws = Workspace()
    centre = ws.table_center + [0.0, 0.0, 0.05]
    poses = np.stack(
        [
            look_at([2.0, 0.0, 0.5], [2.5, 0.0, 0.0]),
            look_at(centre + [-0.22, 0.0, 0.40], centre),
            look_at([0.0, 2.0, 0.5], [0.0, 2.5, 0.0]),
        ]
    )
    env = make(trajectory=poses)
    with pytest.raises(TrajectoryUnreachableError) as error:
        env.reset(seed=0)
    assert set(error.value.problems) == {0, 2}
    message = str(error.value)
    assert "view 0 " in message and "view 2 " in message and "view 1 " not in message
    assert message.count("outside the Panda's reach") == 2


def _invalid_action() -> dict:
    """A grasp the env refuses without moving the robot (a failed attempt)."""
    centre = Workspace().center
    return _grasp_action(centre, quat=(0.5, 0.5, 0.0, 0.0))


def _counts_add_up(info: dict) -> bool:
    return info["objects_at_start"] == (
        info["objects_removed"] + info["objects_lost"] + info["objects_remaining"]
    )


def test_an_object_pushed_out_during_a_capture_is_lost(monkeypatch):
    env = make(robot="flying", num_objects=2)
    _, start = env.reset(seed=0)
    assert start["objects_lost"] == 0 and _counts_add_up(start)
    unwrapped = env.unwrapped
    world = unwrapped.world
    i = int(np.flatnonzero(world.present)[0])
    move = unwrapped._robot.move_to_view

    def push_out_then_move(plan):  # stands for an arm that shoved object i off the workspace
        world.set_object_pose(i, [0.45, 0.45, 0.0], [1.0, 0.0, 0.0, 0.0])
        mujoco.mj_forward(world.model, world.data)
        return move(plan)

    monkeypatch.setattr(unwrapped._robot, "move_to_view", push_out_then_move)
    _, _, terminated, _, info = env.step(_invalid_action())
    assert not terminated
    assert [e["index"] for e in info["capture_moved_objects"]] == [i]
    assert info["capture_moved_objects"][0]["lost"]
    assert info["objects_lost"] == 1 and info["objects_removed"] == 0
    assert info["objects_remaining"] == start["objects_at_start"] - 1
    assert not info["gt_object_present"][i] and _counts_add_up(info)


def test_objects_a_grasp_attempt_moves_are_reported(monkeypatch):
    import rgbgrasp_env.clutter_removal_env as module

    env = make(robot="flying", num_objects=2)
    env.reset(seed=0)
    world = env.unwrapped.world
    i, j = (int(k) for k in np.flatnonzero(world.present)[:2])
    still = world.object_pose(j)
    execute = module.execute_grasp

    def shove_then_execute(robot, world, *args, **kwargs):  # a hand that knocked object i
        pose = world.object_pose(i)
        world.set_object_pose(i, pose[:3, 3] + [0.03, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0])
        mujoco.mj_forward(world.model, world.data)
        return execute(robot, world, *args, **kwargs)

    monkeypatch.setattr(module, "execute_grasp", shove_then_execute)
    high = env.unwrapped.workspace.center + [0.0, 0.0, 0.12]  # closes on air
    _, _, _, _, info = env.step(_grasp_action(high))
    assert info["outcome"] == "failure"
    moved = {e["index"]: e for e in info["grasp_moved_objects"]}
    assert i in moved and not moved[i]["lost"] and moved[i]["distance_m"] > 0.02
    if j not in moved:  # untouched neighbours are not reported
        np.testing.assert_allclose(world.object_pose(j)[:3, 3], still[:3, 3], atol=0.002)
    _, _, _, _, info = env.step(_invalid_action())  # refused: nothing moves
    assert info["grasp_moved_objects"] == []


def test_an_object_that_leaves_the_workspace_between_steps_is_lost():
    env = make(robot="flying", num_objects=2)
    _, start = env.reset(seed=0)
    world = env.unwrapped.world
    i = int(np.flatnonzero(world.present)[0])
    world.set_object_pose(i, [0.45, 0.45, 0.0], [1.0, 0.0, 0.0, 0.0])  # on the table, outside
    _, reward, _, _, info = env.step(_invalid_action())
    assert reward == 0 and info["objects_lost"] == 1 and info["objects_removed"] == 0
    assert info["objects_remaining"] == start["objects_at_start"] - 1 and _counts_add_up(info)


# -- info holds fresh arrays (issue 22) ---------------------------------------------------------


@pytest.mark.parametrize("source", ["user_array", "stored_trajectory"])
def test_info_arrays_are_fresh_copies(source, monkeypatch):
    import rgbgrasp_env.clutter_removal_env as env_module
    from rgbgrasp_env.trajectories import CameraTrajectory

    centre = Workspace().table_center + [0.0, 0.0, 0.05]
    poses = np.stack(
        [look_at(centre + [0.22 * np.cos(a), 0.22 * np.sin(a), 0.45], centre) for a in (2.5, 3.5)]
    )
    original = poses.copy()
    if source == "stored_trajectory":  # a trajectory source that hands out the same arrays
        stored = CameraTrajectory("stored", poses, 57.3)
        monkeypatch.setattr(env_module, "make_trajectory", lambda *args: stored)
    env = make(robot="flying", trajectory=poses)
    obs, info = env.reset(seed=0)
    target = info["target_cam2world_cv"]
    assert not np.shares_memory(target, poses)
    target[:, :3, 3] += 1.0  # editing what the env returned must not move the camera later
    obs2, _, terminated, _, info2 = env.step(_invalid_action())
    assert not terminated
    np.testing.assert_array_equal(info2["target_cam2world_cv"], original)
    np.testing.assert_allclose(obs2["cam2world_cv"][:, :3, 3], original[:, :3, 3], atol=1e-9)
    assert not data_shares_objects(info, info2) and not data_shares_objects(obs, obs2)
    obs3, info3 = env.reset(seed=0)
    assert not data_shares_objects(info2, info3) and not data_shares_objects(obs2, obs3)


# -- actions (issue 22) ---------------------------------------------------------------------------


@pytest.mark.parametrize("flag", [2, 0.5, -1])
def test_no_grasp_other_than_0_or_1_is_refused(flag):
    env = make(robot="flying")
    env.reset(seed=0)
    action = _grasp_action(Workspace().center)
    action["no_grasp"] = flag
    with pytest.raises(ValueError, match="no_grasp"):
        env.step(action)


# -- user meshes and the objects a scene holds (issue 22) ----------------------------------------


def _thin_and_flat_meshes(folder) -> None:
    """Files in metres: a standing domino, a lying plank, a flat tile, a slab, a short bar."""
    for name, extents in {
        "domino": (0.02, 0.005, 0.04),
        "plank": (0.10, 0.02, 0.01),
        "tile": (0.06, 0.04, 0.006),
        "slab": (0.05, 0.012, 0.03),
        "bar": (0.07, 0.015, 0.015),
    }.items():
        trimesh.creation.box(extents).export(folder / f"{name}.stl")


def test_mesh_fit_modes(tmp_path):
    _thin_and_flat_meshes(tmp_path)
    sizes = {}
    for fit in ("longest", "narrow", "metres"):
        env = ClutterRemovalEnv(object_set=str(tmp_path), mesh_fit=fit, **SMALL)
        sizes[fit] = {m.name: m.extents for m in env.object_set}
    domino = "user_domino"
    np.testing.assert_allclose(sizes["metres"][domino], [0.02, 0.005, 0.04], atol=1e-9)
    np.testing.assert_allclose(sizes["narrow"][domino], [0.2, 0.05, 0.4], atol=1e-9)  # the bug
    np.testing.assert_allclose(sizes["longest"][domino], [0.0325, 0.008125, 0.065], atol=1e-9)
    assert all(ext.max() == pytest.approx(0.065) for ext in sizes["longest"].values())
    default = ClutterRemovalEnv(object_set=str(tmp_path), **SMALL)
    assert default.mesh_fit == "longest"
    assert {m.name: tuple(m.extents) for m in default.object_set} == {
        k: tuple(v) for k, v in sizes["longest"].items()
    }
    with pytest.raises(ValueError, match="mesh_fit"):
        ClutterRemovalEnv(object_set=str(tmp_path), mesh_fit="inches", **SMALL)


def test_fewer_objects_than_asked_are_reported_and_warned_once(tmp_path):
    _thin_and_flat_meshes(tmp_path)
    kwargs = {**SMALL, "num_objects": 5, "robot": "flying", "object_set": str(tmp_path)}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        fits = make("RGBGrasp/Packed-v1", **kwargs)  # mesh_fit="longest"
        _, info = fits.reset(seed=0)
    assert info["objects_requested"] == 5 and info["objects_at_start"] == 5
    assert info["objects_not_placed"] == [] and not caught
    narrow = make("RGBGrasp/Packed-v1", mesh_fit="narrow", **kwargs)
    with pytest.warns(UserWarning, match=r"of 5 requested objects were placed"):
        _, info = narrow.reset(seed=0)
    assert info["objects_requested"] == 5 and info["objects_at_start"] < 5
    assert len(info["objects_not_placed"]) == 5 - info["objects_at_start"]
    assert {e["reason"] for e in info["objects_not_placed"]} <= {"no_free_place", "left_workspace"}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for seed in (1, 2):
            _, info = narrow.reset(seed=seed)
            assert info["objects_at_start"] < 5
    assert not caught, "warned once per environment"
