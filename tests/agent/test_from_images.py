"""Grasps from a folder of posed images: a capture written by hand in nerfstudio's format loads
with the right conventions and gives a grasp on its box; every named validation error says
which frame and why; the command writes its outputs; and the round trip through an exported
observation is the same agent as in the simulator, to the bit, with the same outcome."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from rgbgrasp_agent.capture import (
    CaptureError,
    CaptureFormatError,
    DepthImageError,
    ImageSizeError,
    MissingImageError,
    NotARotationError,
    PoseNotMetricError,
    UnsupportedCameraError,
    WorkspaceNotInViewError,
    read_capture,
)
from rgbgrasp_agent.capture.outputs import read_ply
from rgbgrasp_agent.from_images import grasps_from_arrays, grasps_from_folder, main
from rgbgrasp_agent.policy import feasible
from rgbgrasp_task.frames import cv_from_gl, project
from rgbgrasp_task.hand import PANDA_HAND, SIMULATED_PANDA_HAND
from rgbgrasp_task.rotations import matrix_from_quaternion
from rgbgrasp_task.workspace import Workspace

FIXTURE = Path(__file__).parents[1] / "fixtures" / "nerfstudio_capture"
WORKSPACE = Workspace((0.30, -0.15, 0.0), 0.30)
BOX_CENTRE, BOX_HALF, BOX_YAW = np.array([0.45, 0.0, 0.03]), np.array([0.025, 0.04, 0.03]), 0.3


def _edited(tmp_path: Path, edit) -> Path:
    """A copy of the fixture whose transforms.json `edit(meta)` changed."""
    folder = tmp_path / "capture"
    shutil.copytree(FIXTURE, folder)
    meta = json.loads((folder / "transforms.json").read_text())
    edit(meta)
    (folder / "transforms.json").write_text(json.dumps(meta))
    return folder


# -- a capture from elsewhere ----------------------------------------------------------------------


def test_the_hand_written_capture_loads_in_this_projects_conventions():
    capture = read_capture(FIXTURE)
    meta = json.loads((FIXTURE / "transforms.json").read_text())
    assert capture.rgb.shape == (4, 48, 64, 3) and capture.rgb.dtype == np.uint8
    # nerfstudio's cx = 32 (image centre, pixel centres at +0.5) is 31.5 in OpenCV's
    np.testing.assert_array_equal(
        capture.intrinsic_cv, [[55.0, 0.0, 31.5], [0.0, 55.0, 23.5], [0.0, 0.0, 1.0]]
    )
    for T, frame in zip(capture.cam2world_cv, meta["frames"], strict=True):
        np.testing.assert_allclose(T, cv_from_gl(np.array(frame["transform_matrix"])), atol=2e-6)
        np.testing.assert_allclose(T[:3, :3].T @ T[:3, :3], np.eye(3), atol=1e-12)
    assert capture.file_paths[1] == "./images/0002.png"
    mm = cv2.imread(str(FIXTURE / "depth" / "0001.png"), cv2.IMREAD_UNCHANGED)
    np.testing.assert_array_equal(capture.depth[0], (mm * 0.001).astype(np.float32))
    assert capture.depth.dtype == np.float32 and 0.3 < capture.depth.min() < 0.8
    assert capture.workspace is None and capture.hand is None and capture.applied_transform is None
    assert capture.notes == []


def test_the_box_top_projects_where_the_depth_image_sees_it():
    """Poses (OpenGL -> OpenCV) and intrinsics (half a pixel) together: the top face's centre
    of the box lands on a pixel whose depth is that point's depth."""
    capture = read_capture(FIXTURE)
    top = BOX_CENTRE + [0.0, 0.0, BOX_HALF[2]]
    for T, depth in zip(capture.cam2world_cv, capture.depth, strict=True):
        u, v, z = project(top[None], T, capture.intrinsic_cv)[0]
        assert 0 <= u < 64 and 0 <= v < 48
        assert abs(depth[int(round(v)), int(round(u))] - z) < 0.004


def test_the_hand_written_capture_gives_a_grasp_on_its_box():
    grasps, plan = grasps_from_folder(FIXTURE, WORKSPACE, method="rgbd-fused")
    assert plan.grasp is not None and grasps[0] == plan.grasp
    c, s = np.cos(BOX_YAW), np.sin(BOX_YAW)
    local = np.array([[c, s], [-s, c]]) @ (plan.grasp.position[:2] - BOX_CENTRE[:2])
    assert np.all(np.abs(local) <= BOX_HALF[:2] + 0.01)  # within the box's footprint
    assert 0.0 < plan.grasp.position[2] < 2 * BOX_HALF[2]
    assert plan.grasp.width <= PANDA_HAND.max_width  # the real hand by default
    ranks = [(not feasible(g, WORKSPACE), -g.score) for g in grasps]
    assert ranks == sorted(ranks)  # feasible first, each group by score


@pytest.mark.parametrize(
    "method", ["rgbgrasp", "rgbgrasp-no-rank", "instant-ngp", "rgbd-single", "rgbd-fused"]
)
def test_every_method_that_a_capture_can_serve_runs_on_it(method):
    options = {"steps": 5} if "rgbd" not in method else {}
    grasps, plan = grasps_from_folder(
        FIXTURE, WORKSPACE, method=method, reconstructor_options=options
    )
    assert plan.timing["reconstruct_s"] > 0 and plan.reconstruction is not None
    assert (plan.grasp is None) == bool(plan.no_grasp_reason)
    assert all(isinstance(g.score, float) for g in grasps)


def test_arrays_give_what_the_folder_gives():
    capture = read_capture(FIXTURE)
    from_folder, plan_folder = grasps_from_folder(FIXTURE, WORKSPACE, method="rgbd-fused")
    from_arrays, plan_arrays = grasps_from_arrays(
        capture.rgb,
        capture.cam2world_cv,
        capture.intrinsic_cv,
        WORKSPACE,
        method="rgbd-fused",
        depth=capture.depth,
    )
    assert from_arrays == from_folder and plan_arrays.grasp == plan_folder.grasp


def test_the_command_writes_grasps_cloud_and_picture(tmp_path: Path, capsys):
    argv = [str(FIXTURE), "--workspace", "0.30", "-0.15", "0.0", "0.30", "--method"]
    main([*argv, "rgbd-fused", "--detector-option", "top_k=8", "--out", str(tmp_path)])
    assert "selected: position" in capsys.readouterr().out
    result = json.loads((tmp_path / "grasps.json").read_text())
    assert result["method"] == "rgbd-fused" and result["hand"] == "panda"
    assert result["selected_rank"] == 1 and 1 <= len(result["grasps"]) <= 8
    assert {"reconstruct_s", "detect_s", "load_s", "write_s"} <= set(result["timing"])
    for record in result["grasps"]:
        T = np.array(record["T_world_tcp"])
        np.testing.assert_allclose(T[:3, 3], record["position_m"])
        np.testing.assert_allclose(
            matrix_from_quaternion(np.array(record["quaternion_wxyz"])), T[:3, :3], atol=1e-12
        )
    points, colors = read_ply(tmp_path / "cloud.ply")
    assert len(points) == result["num_points"] > 100 and colors.shape == (len(points), 3)
    on_box = np.linalg.norm(points[:, :2] - BOX_CENTRE[:2], axis=1) < 0.02
    assert colors[on_box & (points[:, 2] > 0.05)].mean(axis=0)[2] > 100  # the box is blue
    picture = cv2.imread(str(tmp_path / "views_with_grasps.png"))
    assert picture.shape == (48 * 5, 2 * 64 * 5, 3)  # two views, enlarged to >= 320 px wide


def test_workspace_and_hand_come_from_the_capture_when_it_states_them(tmp_path: Path):
    def state(meta):
        meta["rgbgrasp"] = {
            "workspace": {"lower": [0.3, -0.15, 0.0], "size": 0.3},
            "hand": "simulated",
        }

    folder = _edited(tmp_path, state)
    capture = read_capture(folder)
    assert capture.workspace == WORKSPACE and capture.hand == "simulated"
    grasps, plan = grasps_from_folder(folder, method="rgbd-fused")
    assert plan.scene.hand == SIMULATED_PANDA_HAND and plan.scene.workspace == WORKSPACE
    _, plan_panda = grasps_from_folder(folder, method="rgbd-fused", hand="panda")
    assert plan_panda.scene.hand == PANDA_HAND  # the caller's choice wins


def test_applied_transform_is_reported_not_applied(tmp_path: Path):
    def add(meta):
        meta["applied_transform"] = [[0.0, 1.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0], [0, 0, -1, 0]]

    capture = read_capture(_edited(tmp_path, add))
    np.testing.assert_array_equal(capture.cam2world_cv, read_capture(FIXTURE).cam2world_cv)
    assert capture.applied_transform.shape == (3, 4)
    assert any("applied_transform" in note for note in capture.notes)


def test_frames_with_other_intrinsics_are_resampled_to_the_first(tmp_path: Path):
    def zoom(meta):
        meta["frames"][2].update(fl_x=60.0, fl_y=60.0)

    capture = read_capture(_edited(tmp_path, zoom))
    assert capture.intrinsic_cv[0, 0] == 55.0
    assert any("resampled" in note and "[2]" in note for note in capture.notes)
    assert not np.array_equal(capture.rgb[2], read_capture(FIXTURE).rgb[2])
    np.testing.assert_array_equal(capture.rgb[1], read_capture(FIXTURE).rgb[1])


def test_opencv_distortion_is_undistorted(tmp_path: Path):
    capture = read_capture(_edited(tmp_path, lambda meta: meta.update(k1=-0.05)))
    assert any("undistorted" in note for note in capture.notes)
    assert capture.rgb.shape == (4, 48, 64, 3)


def test_grey_and_rgba_images_are_read_as_rgb(tmp_path: Path):
    folder = _edited(tmp_path, lambda meta: None)
    bgr = cv2.imread(str(folder / "images" / "0001.png"))
    cv2.imwrite(str(folder / "images" / "0001.png"), cv2.cvtColor(bgr, cv2.COLOR_BGR2BGRA))
    cv2.imwrite(str(folder / "images" / "0002.png"), np.full((48, 64), 77, np.uint8))
    capture = read_capture(folder)
    np.testing.assert_array_equal(capture.rgb[0], read_capture(FIXTURE).rgb[0])
    assert np.all(capture.rgb[1] == 77) and capture.rgb.shape == (4, 48, 64, 3)
    assert any("alpha" in note for note in capture.notes)


def test_the_depth_scale_can_be_stated_or_overridden(tmp_path: Path):
    base = read_capture(FIXTURE).depth  # no scale stated: millimetres
    stated = read_capture(_edited(tmp_path, lambda m: m.update(depth_unit_scale_factor=0.0001)))
    np.testing.assert_allclose(stated.depth, base / 10, rtol=1e-6)
    np.testing.assert_allclose(read_capture(FIXTURE, 0.002).depth, 2 * base, rtol=1e-6)


# -- named errors: which frame, and why ------------------------------------------------------------


def _frame(index: int, **changes):
    def edit(meta):
        meta["frames"][index].update(changes)

    return edit


def test_a_missing_image_names_its_frame(tmp_path: Path):
    folder = _edited(tmp_path, _frame(2, file_path="images/nope.png"))
    with pytest.raises(MissingImageError, match=r"frame 2 \(images/nope.png\): no image at"):
        read_capture(folder)
    (folder / "images" / "nope.png").write_bytes(b"not a png")
    with pytest.raises(MissingImageError, match="frame 2 .* cannot be read as an image"):
        read_capture(folder)


def test_mismatched_sizes_name_their_frame(tmp_path: Path):
    with pytest.raises(ImageSizeError, match=r"frame 1 .*image is 64x48 .* states w=80, h=48"):
        read_capture(_edited(tmp_path / "a", _frame(1, w=80)))

    def small_frame_no_depth(meta):
        meta["frames"][3].update(w=32, h=24)
        for frame in meta["frames"]:
            del frame["depth_file_path"]

    folder = _edited(tmp_path / "b", small_frame_no_depth)
    small = cv2.resize(cv2.imread(str(folder / "images" / "0004.png")), (32, 24))
    cv2.imwrite(str(folder / "images" / "0004.png"), small)
    with pytest.raises(ImageSizeError, match="frame 3 .* 32x24 .* frame 0's is 64x48"):
        read_capture(folder)
    folder = _edited(tmp_path / "c", lambda meta: None)
    depth = cv2.imread(str(folder / "depth" / "0001.png"), cv2.IMREAD_UNCHANGED)
    cv2.imwrite(str(folder / "depth" / "0001.png"), depth[:20])
    with pytest.raises(ImageSizeError, match=r"frame 0 \(depth/0001.png\): the depth image"):
        read_capture(folder)


def test_a_scaled_pose_is_not_a_rotation(tmp_path: Path):
    meta = json.loads((FIXTURE / "transforms.json").read_text())
    scaled = np.array(meta["frames"][1]["transform_matrix"])
    scaled[:3, :3] *= 2.0  # what a similarity transform (nerfstudio's auto-scale) does
    with pytest.raises(NotARotationError, match="frame 1 .* not a rotation .* column lengths"):
        read_capture(_edited(tmp_path / "a", _frame(1, transform_matrix=scaled.tolist())))
    mirrored = np.array(meta["frames"][1]["transform_matrix"])
    mirrored[:3, 0] *= -1.0
    with pytest.raises(NotARotationError, match="det = -1"):
        read_capture(_edited(tmp_path / "b", _frame(1, transform_matrix=mirrored.tolist())))
    with pytest.raises(NotARotationError, match="must be 4x4"):
        read_capture(_edited(tmp_path / "c", _frame(0, transform_matrix=[[1, 0], [0, 1]])))


def test_poses_that_are_not_metric_are_refused(tmp_path: Path):
    def colmap_scale(meta):  # poses up to scale: the cameras 10x farther out
        for frame in meta["frames"]:
            T = np.array(frame["transform_matrix"])
            T[:3, 3] *= 10.0
            frame["transform_matrix"] = T.tolist()

    with pytest.raises(PoseNotMetricError, match="frame 0 .* more than 2.0 m: the poses must be"):
        grasps_from_folder(_edited(tmp_path, colmap_scale), WORKSPACE, method="rgbd-fused")


def test_opencv_poses_given_as_opengl_look_away_from_the_workspace(tmp_path: Path):
    def as_opencv(meta):
        for frame in meta["frames"]:
            frame["transform_matrix"] = cv_from_gl(np.array(frame["transform_matrix"])).tolist()

    folder = _edited(tmp_path, as_opencv)
    with pytest.raises(WorkspaceNotInViewError, match="frame 0 .* behind the camera.*OpenGL"):
        grasps_from_folder(folder, WORKSPACE, method="rgbd-fused")


def test_a_camera_turned_away_from_the_workspace_is_refused(tmp_path: Path):
    meta = json.loads((FIXTURE / "transforms.json").read_text())
    T = np.array(meta["frames"][3]["transform_matrix"])
    a = np.radians(75.0)  # about the camera's own y (up) axis: the view swings sideways
    T[:3, :3] = T[:3, :3] @ np.array(
        [[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]]
    )
    folder = _edited(tmp_path, _frame(3, transform_matrix=T.tolist()))
    with pytest.raises(WorkspaceNotInViewError, match=r"frame 3 \(images/0004.png\): no part of"):
        grasps_from_folder(folder, WORKSPACE, method="rgbd-fused")
    elsewhere = Workspace((1.2, -0.15, 0.0), 0.30)
    with pytest.raises(WorkspaceNotInViewError, match="frame 0"):
        grasps_from_folder(FIXTURE, elsewhere, method="rgbd-fused")


def test_format_errors_say_what_is_missing(tmp_path: Path):
    with pytest.raises(CaptureFormatError, match="has no transforms.json"):
        read_capture(tmp_path)
    with pytest.raises(CaptureFormatError, match="no 'frames' list"):
        read_capture(_edited(tmp_path / "a", lambda meta: meta.update(frames=[])))

    def no_focal(meta):
        del meta["frames"][1]["fl_x"], meta["frames"][1]["fl_y"]

    with pytest.raises(CaptureFormatError, match="frame 1 .* no focal length"):
        read_capture(_edited(tmp_path / "b", no_focal))
    with pytest.raises(CaptureFormatError, match="frame 2: has no 'file_path'"):
        read_capture(_edited(tmp_path / "c", _frame(2, file_path="")))
    with pytest.raises(CaptureError, match="no workspace"):
        grasps_from_folder(FIXTURE, method="rgbd-fused")


def test_a_fisheye_camera_is_refused(tmp_path: Path):
    folder = _edited(tmp_path, lambda meta: meta.update(camera_model="OPENCV_FISHEYE"))
    with pytest.raises(UnsupportedCameraError, match="frame 0 .* 'OPENCV_FISHEYE' is not"):
        read_capture(folder)


def test_depth_must_be_on_every_frame_and_depth_methods_need_it(tmp_path: Path):
    def drop(meta):
        del meta["frames"][1]["depth_file_path"], meta["frames"][3]["depth_file_path"]

    with pytest.raises(DepthImageError, match=r"frames without it: \[1, 3\]"):
        read_capture(_edited(tmp_path / "a", drop))

    def no_depth(meta):
        for frame in meta["frames"]:
            del frame["depth_file_path"]

    folder = _edited(tmp_path / "b", no_depth)
    assert read_capture(folder).depth is None
    with pytest.raises(DepthImageError, match="'rgbd-single' reads depth images"):
        grasps_from_folder(folder, WORKSPACE, method="rgbd-single")
    with pytest.raises(ValueError, match="ground-truth ORACLE"):
        grasps_from_folder(FIXTURE, WORKSPACE, method="gt-depth")


def test_the_command_line_reports_a_bad_capture_without_a_traceback(tmp_path: Path):
    folder = _edited(tmp_path, _frame(0, file_path="images/gone.png"))
    with pytest.raises(SystemExit, match="error: frame 0 .* no image at"):
        main([str(folder), "--workspace", "0.3", "-0.15", "0", "0.3", "--out", str(tmp_path)])


# -- the round trip: an exported observation is the same agent's input -----------------------------


ROUND_TRIP_ENV = {"num_objects": 3, "num_views": 6, "image_size": (60, 80), "robot": "flying"}
ROUND_TRIP_SEED = 1
NERF_OPTIONS = {"steps": 60, "cloud_stride": 1}  # few steps; every pixel, for the small views


@pytest.fixture(scope="module")
def round_trip(tmp_path_factory):
    import gymnasium as gym

    import rgbgrasp_env  # noqa: F401  (registers the environments)
    from rgbgrasp_env.export import export_observation

    env = gym.make("RGBGrasp/Pile-v1", sensor_depth=True, **ROUND_TRIP_ENV)
    obs, info = env.reset(seed=ROUND_TRIP_SEED)
    folder = tmp_path_factory.mktemp("exported")
    export_observation(obs, info, folder, workspace=env.unwrapped.workspace)
    yield env, obs, folder
    env.close()


def _outcome(env, grasp) -> str:
    from rgbgrasp_task.grasp import grasp_action

    env.reset(seed=ROUND_TRIP_SEED)
    return env.step(grasp_action(grasp))[4]["outcome"]


def _same_grasp(a, b) -> None:
    assert np.linalg.norm(a.position - b.position) <= 1e-3
    cos = (np.trace(a.rotation.T @ b.rotation) - 1.0) / 2.0
    assert np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))) <= 1.0
    assert a.width == pytest.approx(b.width, abs=1e-3)


@pytest.mark.slow
@pytest.mark.parametrize(
    "method, options",
    [("rgbd-fused", {}), ("rgbgrasp", NERF_OPTIONS)],
    ids=["rgbd-fused", "rgbgrasp"],
)
def test_the_exported_observation_gives_the_simulators_grasp(round_trip, method, options):
    import torch

    from rgbgrasp_agent.policy import make_agent

    env, obs, folder = round_trip
    agent = make_agent(
        method, env.unwrapped.workspace, hand=env.unwrapped.hand, reconstructor_options=options
    )
    torch.manual_seed(0)
    in_simulator = agent.decide(obs)
    torch.manual_seed(0)
    grasps, plan = grasps_from_folder(folder, method=method, reconstructor_options=options)
    assert plan.scene.hand == env.unwrapped.hand  # from the folder's rgbgrasp key
    assert in_simulator.grasp is not None and plan.grasp is not None
    _same_grasp(plan.grasp, in_simulator.grasp)
    # PNG images and JSON poses come back exactly: the same input, the same grasp to the bit.
    # Depth goes through millimetre PNGs, which lose up to 0.5 mm, except that the simulated
    # D415 reports whole millimetres already (its depth unit), so it too comes back exactly.
    if np.array_equal(plan.scene.depth_maps(1).get(0), in_simulator.scene.depth_maps(1).get(0)):
        np.testing.assert_array_equal(plan.grasp.T_world_tcp, in_simulator.grasp.T_world_tcp)
    assert grasps[0] == plan.grasp
    assert _outcome(env, plan.grasp) == _outcome(env, in_simulator.grasp)
