"""Exporting an observation as a nerfstudio folder: the format's fields and conventions, images
that come back bit for bit, depth to the millimetre, the ground truth alongside, and the
`--export` flag of `benchmarks.demo_round`."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import gymnasium as gym
import numpy as np
import pytest

import rgbgrasp_env  # noqa: F401  (registers the environments)
from rgbgrasp_agent.capture import read_capture
from rgbgrasp_env.export import depth_to_mm_png, export_observation
from rgbgrasp_task.frames import gl_from_cv, project

SMALL = {"num_objects": 3, "num_views": 5, "image_size": (60, 80), "robot": "flying"}


@pytest.fixture(scope="module")
def observation():
    env = gym.make("RGBGrasp/Pile-v1", sensor_depth=True, **SMALL)
    try:
        obs, info = env.reset(seed=1)
        yield obs, info, env.unwrapped.workspace
    finally:
        env.close()


@pytest.fixture(scope="module")
def exported(observation, tmp_path_factory) -> Path:
    obs, info, workspace = observation
    folder = tmp_path_factory.mktemp("capture")
    export_observation(obs, info, folder, workspace=workspace)
    return folder


def test_transforms_json_is_nerfstudio_format_with_opengl_poses(observation, exported: Path):
    obs, _, workspace = observation
    meta = json.loads((exported / "transforms.json").read_text())
    k = obs["intrinsic_cv"]
    assert meta["camera_model"] == "OPENCV" and (meta["w"], meta["h"]) == (80, 60)
    # nerfstudio's principal point: the top-left pixel's centre at 0.5, ours at 0
    assert (meta["fl_x"], meta["cx"], meta["cy"]) == (k[0, 0], k[0, 2] + 0.5, k[1, 2] + 0.5)
    assert meta["depth_unit_scale_factor"] == 0.001
    assert meta["rgbgrasp"]["hand"] == "panda"  # the environment's default, the real hand
    assert meta["rgbgrasp"]["workspace"] == {"lower": list(workspace.lower), "size": 0.3}
    assert len(meta["frames"]) == len(obs["rgb"])
    for frame, T in zip(meta["frames"], obs["cam2world_cv"], strict=True):
        assert (exported / frame["file_path"]).is_file()
        assert (exported / frame["depth_file_path"]).is_file()
        gl = np.array(frame["transform_matrix"])
        np.testing.assert_array_equal(gl, gl_from_cv(T))
        # OpenGL: the camera looks down its -z, so the scene it sees lies along -z
        looking = -gl[:3, 2]
        to_table = workspace.table_center - gl[:3, 3]
        assert looking @ to_table / np.linalg.norm(to_table) > 0.8


def test_the_reader_gets_the_observation_back(observation, exported: Path):
    obs, _, workspace = observation
    capture = read_capture(exported)
    np.testing.assert_array_equal(capture.rgb, obs["rgb"])  # PNG is lossless
    np.testing.assert_array_equal(capture.cam2world_cv, obs["cam2world_cv"])
    np.testing.assert_array_equal(capture.intrinsic_cv, obs["intrinsic_cv"])
    # millimetre PNGs: at most half a millimetre lost, invalid pixels stay invalid
    assert np.max(np.abs(capture.depth - obs["sensor_depth"])) <= 0.0005 + 1e-6
    np.testing.assert_array_equal(capture.depth == 0, obs["sensor_depth"] == 0)
    assert capture.workspace == workspace and capture.hand == "panda"
    assert capture.notes == []


def test_a_projected_object_lands_on_its_segmented_pixels(observation, exported: Path):
    """The pose convention, end to end: an object's centre, projected with the read-back
    camera, falls on that object's pixels in the exported ground truth."""
    obs, info, _ = observation
    capture = read_capture(exported)
    segmentation = np.load(exported / "ground_truth" / "gt_segmentation.npy")
    scene = json.loads((exported / "ground_truth" / "scene.json").read_text())
    hits = 0
    for view in range(len(capture.rgb)):
        for obj in scene["objects"]:
            if not obj["present"]:
                continue
            centre = np.array(obj["T_world_object"])[:3, 3]
            u, v, z = project(centre[None], capture.cam2world_cv[view], capture.intrinsic_cv)[0]
            u, v = int(round(u)), int(round(v))
            if z > 0 and 0 <= u < 80 and 0 <= v < 60:
                window = segmentation[view, max(v - 2, 0) : v + 3, max(u - 2, 0) : u + 3]
                hits += bool(np.any(window == obj["index"] + 1))
    assert hits >= len(capture.rgb)  # at least one object's centre per view on average


def test_the_ground_truth_is_alongside_and_complete(observation, exported: Path):
    obs, info, _ = observation
    truth = exported / "ground_truth"
    np.testing.assert_array_equal(np.load(truth / "gt_depth.npy"), info["gt_depth"])
    np.testing.assert_array_equal(np.load(truth / "gt_segmentation.npy"), info["gt_segmentation"])
    scene = json.loads((truth / "scene.json").read_text())
    assert [o["name"] for o in scene["objects"]] == list(info["object_names"])
    np.testing.assert_array_equal(
        np.array([o["T_world_object"] for o in scene["objects"]]), info["gt_object_poses"]
    )
    meta = json.loads((exported / "transforms.json").read_text())
    assert "ground_truth" not in json.dumps(meta["frames"])  # the frames name none of it


def test_depth_png_is_millimetres_and_keeps_invalid_pixels():
    depth = np.array([[0.0, 0.4004, 0.4006], [np.nan, -1.0, 70.0]], np.float32)
    mm = depth_to_mm_png(depth)
    assert mm.dtype == np.uint16
    np.testing.assert_array_equal(mm, [[0, 400, 401], [0, 0, 65535]])


def test_without_depth_or_info_only_the_views_are_written(observation, tmp_path: Path):
    obs, _, workspace = observation
    rgb_only = {k: v for k, v in obs.items() if k != "sensor_depth"}
    export_observation(rgb_only, None, tmp_path, workspace=workspace, hand_name="panda")
    meta = json.loads((tmp_path / "transforms.json").read_text())
    assert "depth_unit_scale_factor" not in meta
    assert all("depth_file_path" not in f for f in meta["frames"])
    assert not (tmp_path / "ground_truth").exists() and not (tmp_path / "depth").exists()
    image = cv2.imread(str(tmp_path / meta["frames"][0]["file_path"]))[..., ::-1]
    np.testing.assert_array_equal(image, obs["rgb"][0])
    assert read_capture(tmp_path).hand == "panda"
    with pytest.raises(ValueError, match="hand_name must be one of"):
        export_observation(rgb_only, None, tmp_path, workspace=workspace, hand_name="robotiq")


def test_demo_round_exports_each_attempt(tmp_path: Path, capsys, monkeypatch):
    import benchmarks.demo_round as demo
    from benchmarks.clutter_removal import benchmark_config

    small = {"num_objects": 2, "num_views": 3, "image_size": (48, 64), "robot": "flying"}
    monkeypatch.setattr(
        demo, "benchmark_config", lambda methods, **kw: benchmark_config(methods, **kw, **small)
    )
    out, export = tmp_path / "demo", tmp_path / "export"
    demo.main(["--method", "rgbd-fused", "--seed", "1", "--out", str(out), "--export", str(export)])
    printed = capsys.readouterr().out
    attempts = printed.count("attempt ")
    assert attempts >= 1 and "observations exported to" in printed
    for k in range(attempts):
        capture = read_capture(export / f"attempt_{k}")
        assert capture.rgb.shape == (3, 48, 64, 3) and capture.depth is not None
        assert (export / f"attempt_{k}" / "ground_truth" / "gt_depth.npy").is_file()
