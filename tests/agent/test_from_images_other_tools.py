"""Captures written by other tools: a `transforms.json` shaped as instant-ngp's COLMAP converter
writes it (its fox capture: `k1 k2 p1 p2`, `camera_angle_x/y`, `aabb_scale`, per-frame
`sharpness`, and no `camera_model`) reads as nerfstudio reads it, a perspective camera with that
distortion; its poses, in COLMAP's arbitrary units, are then refused with the scale message."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from rgbgrasp_agent.capture import PoseNotMetricError, UnsupportedCameraError, read_capture
from rgbgrasp_agent.from_images import grasps_from_folder
from rgbgrasp_task.frames import gl_from_cv, look_at
from rgbgrasp_task.workspace import Workspace

FIXTURE = Path(__file__).parents[1] / "fixtures" / "nerfstudio_capture"
WORKSPACE = Workspace((0.30, -0.15, 0.0), 0.30)
# The camera keys of instant-ngp's data/nerf/fox/transforms.json, as its scripts/colmap2nerf.py
# writes them (the fox's own focal lengths and distortion; the image size is this test's).
FOX_DISTORTION = {"k1": 0.0578421, "k2": -0.0805099, "p1": -0.000980296, "p2": 0.00015575}


def _instant_ngp_capture(tmp_path: Path, poses_gl: list[np.ndarray]) -> Path:
    """A folder with the fixture's 64 x 48 views as JPEGs and a transforms.json of the fox's
    shape: intrinsics, distortion and `camera_angle_x/y` at the top level, no `camera_model`,
    `aabb_scale`, and frames with `file_path`, `sharpness` and `transform_matrix`."""
    folder = tmp_path / "ngp"
    (folder / "images").mkdir(parents=True)
    w, h, fl = 64, 48, 55.0
    frames = []
    for i, pose in enumerate(poses_gl):
        image = cv2.imread(str(FIXTURE / "images" / f"{i % 4 + 1:04d}.png"))
        cv2.imwrite(str(folder / "images" / f"{i + 1:04d}.jpg"), image)
        frames.append(
            {
                "file_path": f"images/{i + 1:04d}.jpg",
                "sharpness": 31.75,
                "transform_matrix": np.asarray(pose).tolist(),
            }
        )
    meta = {
        "camera_angle_x": 2 * np.arctan(0.5 * w / fl),
        "camera_angle_y": 2 * np.arctan(0.5 * h / fl),
        "fl_x": fl,
        "fl_y": fl,
        **FOX_DISTORTION,
        "cx": 32.0,
        "cy": 24.0,
        "w": float(w),
        "h": float(h),
        "aabb_scale": 4,
        "frames": frames,
    }
    (folder / "transforms.json").write_text(json.dumps(meta, indent=2))
    return folder


def _fixture_poses() -> list[np.ndarray]:
    meta = json.loads((FIXTURE / "transforms.json").read_text())
    return [np.array(f["transform_matrix"]) for f in meta["frames"]]


def _colmap_poses() -> list[np.ndarray]:
    """Cameras about 6.5 units from their target, as COLMAP's unscaled poses put the fox's."""
    eyes = [(3.2, -5.5, -1.0), (4.0, -4.8, -0.5), (5.1, -3.6, 0.2)]
    return [gl_from_cv(look_at(np.array(e), np.zeros(3))) for e in eyes]


def test_no_camera_model_with_distortion_is_read_as_opencv(tmp_path: Path):
    folder = _instant_ngp_capture(tmp_path, _fixture_poses())
    capture = read_capture(folder)
    assert capture.rgb.shape == (4, 48, 64, 3)
    undistorted = [n for n in capture.notes if "undistorted" in n]
    assert len(undistorted) == 4 and "OPENCV, camera_model absent" in undistorted[0]
    # The same as stating OPENCV: the distortion is undone, not ignored.
    meta = json.loads((folder / "transforms.json").read_text())
    stated = tmp_path / "stated"
    shutil.copytree(folder, stated)
    (stated / "transforms.json").write_text(json.dumps({**meta, "camera_model": "OPENCV"}))
    np.testing.assert_array_equal(capture.rgb, read_capture(stated).rgb)
    (stated / "transforms.json").write_text(
        json.dumps({**meta, **dict.fromkeys(FOX_DISTORTION, 0.0)})
    )
    assert not np.array_equal(capture.rgb, read_capture(stated).rgb)
    np.testing.assert_array_equal(capture.intrinsic_cv, read_capture(stated).intrinsic_cv)


def test_a_pinhole_model_stated_with_distortion_is_still_refused(tmp_path: Path):
    folder = _instant_ngp_capture(tmp_path, _fixture_poses())
    meta = json.loads((folder / "transforms.json").read_text())
    (folder / "transforms.json").write_text(json.dumps({**meta, "camera_model": "PINHOLE"}))
    with pytest.raises(UnsupportedCameraError, match="PINHOLE has no distortion, yet distortion"):
        read_capture(folder)


def test_an_instant_ngp_capture_in_colmap_units_is_refused_for_its_scale(tmp_path: Path):
    folder = _instant_ngp_capture(tmp_path, _colmap_poses())
    assert len(read_capture(folder).rgb) == 3  # the folder itself reads
    with pytest.raises(PoseNotMetricError, match="frame 0 .* the poses must be metric"):
        grasps_from_folder(folder, WORKSPACE, method="rgbd-fused")
