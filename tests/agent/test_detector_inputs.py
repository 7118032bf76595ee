"""What a detector receives, as `GraspDetector`'s docstring states it: depth maps whose missing
pixels are 0 only (a reconstruction's NaN, infinities and negative values become 0, and a
finite map passes untouched), one K shared by every view with pixel (0, 0) at the top-left
pixel's centre, and seed 0 on every call from the agent."""

from __future__ import annotations

import numpy as np

from rgbgrasp_agent.grasping.scene import PointCloud, SceneEstimate
from rgbgrasp_agent.policy import GraspingAgent
from rgbgrasp_task.frames import backproject, project
from rgbgrasp_task.hand import PANDA_HAND


def _scene(maps: dict[int, np.ndarray], workspace) -> SceneEstimate:
    return SceneEstimate(
        cam2world_cv=np.stack([np.eye(4)] * 2),
        intrinsic_cv=np.array([[50.0, 0.0, 1.5], [0.0, 50.0, 1.0], [0.0, 0.0, 1.0]]),
        image_size=(3, 4),
        depth_maps=lambda stride: {v: d[::stride, ::stride] for v, d in maps.items()},
        cloud=lambda: PointCloud(np.zeros((0, 3))),
        workspace=workspace,
        hand=PANDA_HAND,
    )


def test_nan_inf_and_negative_depth_reach_a_detector_as_no_estimate(workspace):
    broken = np.array(
        [[0.5, np.nan, 0.5, np.inf], [-np.inf, 0.5, -0.2, 0.0], [0.5, 0.5, 0.5, 0.5]],
        dtype=np.float32,
    )
    finite = np.full((3, 4), 0.4, np.float32)
    scene = _scene({1: broken, 0: finite}, workspace)
    maps = scene.depth_maps()
    assert list(maps) == [1, 0]  # the views the reconstruction gives, in its order
    expected = np.where(np.isfinite(broken) & (broken > 0), broken, 0.0)
    np.testing.assert_array_equal(maps[1], expected)
    assert maps[1].dtype == np.float32
    assert np.isnan(broken[0, 1])  # the reconstruction's map is not changed in place
    assert np.shares_memory(maps[0], finite)  # a map without such values passes as it is
    np.testing.assert_array_equal(scene.depth_maps(2)[1], expected[::2, ::2])


def test_pixel_zero_is_the_centre_of_the_top_left_pixel():
    k = np.array([[50.0, 0.0, 1.5], [0.0, 50.0, 1.0], [0.0, 0.0, 1.0]])
    depth = np.zeros((3, 4), np.float32)
    depth[0, 0] = 0.5
    (point,) = backproject(depth, np.eye(4), k)
    np.testing.assert_allclose(project(point[None], np.eye(4), k)[0], [0.0, 0.0, 0.5])
    np.testing.assert_allclose(point, [-1.5 / 50 * 0.5, -1.0 / 50 * 0.5, 0.5])


def test_the_agent_passes_seed_zero_on_every_call(workspace):
    class Views:
        uses_ground_truth = False
        cam2world_cv, intrinsic_cv, image_size = np.eye(4)[None], np.eye(3), (1, 1)

        def reconstruct(self, obs):
            return self

        def depth_maps(self, stride=1):
            return {0: np.full((1, 1), np.nan, np.float32)}

        def point_cloud(self, workspace):
            return np.zeros((0, 3))

    class Recording:
        def __init__(self):
            self.seeds, self.maps = [], []

        def detect(self, scene, *, seed=None):
            self.seeds.append(seed)
            self.maps.append(scene.depth_maps()[0])
            return []

    detector = Recording()
    agent = GraspingAgent(Views(), detector, workspace)
    obs = {"rgb": np.zeros((1, 1, 1, 3), np.uint8)}
    for _ in range(3):
        agent.decide(obs)
    assert detector.seeds == [0, 0, 0]
    assert all(m[0, 0] == 0.0 for m in detector.maps)
