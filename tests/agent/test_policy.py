"""The grasping agent without the simulator: stage composition, selection, the no-grasp cases,
the oracle's ground-truth gate, method presets and replacing parts by name or by object."""

from __future__ import annotations

import numpy as np
import pytest

from rgbgrasp_agent.grasping import Grasp
from rgbgrasp_agent.policy import (
    METHODS,
    SELECT_RULES,
    GraspingAgent,
    Method,
    available_methods,
    feasible,
    make_agent,
    method_unavailable_reason,
    register_method,
    select_best_feasible,
)
from rgbgrasp_agent.reconstruction import (
    DepthMapReconstruction,
    GroundTruthDepthReconstructor,
    SensorDepthReconstructor,
    register_reconstructor,
    unregister_reconstructor,
)
from rgbgrasp_task.hand import SIMULATED_PANDA_HAND

WORKSPACE = ((0.30, -0.15, 0.0), (0.60, 0.15, 0.30))
K = np.array([[50.0, 0.0, 31.5], [0.0, 50.0, 23.5], [0.0, 0.0, 1.0]])
TOP_DOWN = np.diag([1.0, -1.0, -1.0])  # TCP z (approach) along world -z


def _grasp(position, score: float, rotation=TOP_DOWN, width: float = 0.04) -> Grasp:
    pose = np.eye(4)
    pose[:3, :3] = rotation
    pose[:3, 3] = position
    return Grasp(pose, width, score)


def _obs(depth_m: float = 0.5) -> dict:
    pose = np.eye(4)
    pose[:3, :3] = TOP_DOWN
    pose[:3, 3] = [0.45, 0.0, depth_m]
    return {
        "rgb": np.zeros((1, 48, 64, 3), np.uint8),
        "cam2world_cv": pose[None],
        "intrinsic_cv": K,
        "sensor_depth": np.full((1, 48, 64), depth_m, np.float32),
    }


class ListDetector:
    """Returns fixed grasps and records the clouds it was given, and whether they were the true
    surfaces."""

    def __init__(self, grasps):
        self.grasps, self.clouds, self.true_surfaces = list(grasps), [], []

    def detect(self, scene, *, seed=None):
        self.clouds.append(scene.cloud.points)
        self.true_surfaces.append(scene.true_surfaces)
        return list(self.grasps)


class SpyReconstructor:
    """A user reconstructor that records the observation keys it was shown."""

    uses_ground_truth = False

    def __init__(self):
        self.seen_keys = []

    def reconstruct(self, obs):
        self.seen_keys.append(set(obs))
        return DepthMapReconstruction({0: obs["sensor_depth"][0]}, obs["cam2world_cv"], K)


def test_act_returns_the_best_feasible_grasp_as_an_env_action():
    from_below = np.diag([1.0, 1.0, 1.0])  # approach along world +z: from under the table
    grasps = [
        _grasp([0.45, 0.0, 0.02], 0.5),
        _grasp([0.45, 0.0, 0.02], 0.9, rotation=from_below),
        _grasp([0.90, 0.0, 0.02], 0.8),  # outside the reach margin
        _grasp([0.40, 0.05, 0.03], 0.7),
    ]
    detector = ListDetector(grasps)
    agent = GraspingAgent(SensorDepthReconstructor("single"), detector, WORKSPACE)
    plan = agent.decide(_obs())
    assert plan.grasp is grasps[3] and plan.num_grasps == 4
    action = plan.action
    assert action["no_grasp"] == 0 and action["width"].shape == (1,)
    np.testing.assert_allclose(action["grasp_pose"], grasps[3].pose7())
    assert set(plan.timing) == {"reconstruct_s", "cloud_s", "detect_s", "select_s"}
    # The detector saw the cleaned table cloud, inside the workspace grown by 2 cm.
    cloud = detector.clouds[0]
    assert plan.num_points == len(cloud) > 100 and np.allclose(cloud[:, 2], 0.0)
    assert not feasible(grasps[1], WORKSPACE) and not feasible(grasps[2], WORKSPACE)
    assert select_best_feasible([], WORKSPACE) is None


@pytest.mark.parametrize(
    ("depth_m", "grasps", "reason"),
    [
        (0.5, [], "no_grasp_detected"),
        (0.5, [_grasp([0.9, 0.0, 0.02], 1.0)], "none_feasible"),
        (5.0, [_grasp([0.45, 0.0, 0.02], 1.0)], "empty_cloud"),  # table far below: cropped
    ],
)
def test_no_grasp_decisions_say_why(depth_m, grasps, reason):
    obs = _obs(depth_m)
    if depth_m > 1.0:
        obs["cam2world_cv"][0, 2, 3] = 0.5  # camera at 0.5 m sees "depth" 5 m: below the table
    agent = GraspingAgent(SensorDepthReconstructor("single"), ListDetector(grasps), WORKSPACE)
    plan = agent.decide(obs)
    assert plan.grasp is None and plan.no_grasp_reason == reason
    assert plan.action["no_grasp"] == 1


def test_info_reaches_only_the_ground_truth_oracle():
    spy = SpyReconstructor()
    agent = GraspingAgent(spy, ListDetector([]), WORKSPACE)
    obs = _obs()
    agent.act(obs, {"gt_depth": obs["sensor_depth"]})
    assert spy.seen_keys == [set(obs)]  # no gt_depth leaked in
    assert agent.detector.true_surfaces == [False]  # an estimate, whatever it was made of

    oracle = GraspingAgent(GroundTruthDepthReconstructor(), ListDetector([]), WORKSPACE)
    assert oracle.uses_ground_truth
    with pytest.raises(ValueError, match="oracle"):
        oracle.act(obs)
    plan = oracle.decide(obs, {"gt_depth": obs["sensor_depth"]})
    assert plan.num_points > 100
    assert oracle.detector.true_surfaces == [True]  # the detector may trust its millimetres


def test_methods_by_name_and_the_missing_prior():
    assert {"rgbd-single", "rgbd-fused", "gt-depth"} <= set(available_methods())
    assert set(available_methods()) <= set(METHODS)
    detector = ListDetector([])
    assert make_agent("gt-depth", WORKSPACE, detector=detector).uses_ground_truth
    agent = make_agent("rgbd-single", WORKSPACE, detector=detector)
    assert agent.reconstructor.mode == "single" and agent.detector is detector
    with pytest.raises(KeyError, match="no method named 'nope'"):
        make_agent("nope", WORKSPACE, detector=detector)
    if "rgbgrasp" not in available_methods():
        reason = method_unavailable_reason("rgbgrasp")
        assert "weights" in reason and "rgbgrasp-no-rank" in reason
        with pytest.raises(RuntimeError, match="depth prior"):
            make_agent("rgbgrasp", WORKSPACE, detector=detector)


def test_parts_replace_by_name_or_object():
    spy = SpyReconstructor()
    agent = make_agent("rgbd-fused", WORKSPACE, reconstructor=spy, detector=ListDetector([]))
    assert agent.reconstructor is spy
    register_reconstructor("spy", lambda workspace=None: SpyReconstructor())
    try:
        agent = make_agent(None, WORKSPACE, reconstructor="spy", detector=ListDetector([]))
        assert isinstance(agent.reconstructor, SpyReconstructor)
    finally:
        unregister_reconstructor("spy")
    picked = []
    agent = make_agent(
        "rgbd-single",
        WORKSPACE,
        detector=ListDetector([_grasp([0.45, 0.0, 0.02], 0.1)]),
        select=lambda grasps, ws: picked.append(len(grasps)) or grasps[0],
    )
    assert agent.act(_obs())["no_grasp"] == 0 and picked == [1]
    antipodal = make_agent("rgbd-single", WORKSPACE, detector_options={"top_k": 4})
    assert type(antipodal.detector).__name__ == "AntipodalGraspDetector"


def test_rgbgrasp_builds_with_a_user_prior():
    def prior(rgb: np.ndarray) -> np.ndarray:
        return np.zeros(rgb.shape[:2], np.float32)

    agent = make_agent("rgbgrasp", WORKSPACE, detector=ListDetector([]), prior=prior)
    assert agent.reconstructor.prior is prior
    assert agent.reconstructor.nerf_config.loss.rank_weight > 0
    ngp = make_agent("instant-ngp", WORKSPACE, detector=ListDetector([]))
    assert ngp.reconstructor.nerf_config.name == "instant-ngp" and ngp.reconstructor.prior is None


class DepthOnlyDetector:
    """Reads the depth maps and their cameras, never the cloud (as a TSDF detector does)."""

    def __init__(self):
        self.seen = []

    def detect(self, scene, *, seed=None):
        depth = scene.depth_maps(2)
        self.seen.append((depth, scene.intrinsics(2), scene.cam2world_cv, scene.hand))
        return [_grasp([0.45, 0.0, 0.02], 0.5)]


def test_a_depth_detector_gets_depth_maps_and_cameras_and_no_cloud_is_built():
    detector = DepthOnlyDetector()
    agent = GraspingAgent(
        SensorDepthReconstructor("single"), detector, WORKSPACE, hand=SIMULATED_PANDA_HAND
    )
    plan = agent.decide(_obs())
    depth, k, poses, hand = detector.seen[0]
    assert set(depth) == {0} and depth[0].shape == (24, 32)
    np.testing.assert_allclose(k[0, 0], K[0, 0] / 2)
    assert poses.shape == (1, 4, 4) and hand is SIMULATED_PANDA_HAND
    assert not plan.scene.cloud_built and plan.num_points is None and plan.timing["cloud_s"] == 0
    assert plan.grasp is not None and plan.score == 0.5


def test_a_reconstructor_with_inner_wraps_the_methods_own():
    class Halved:
        uses_ground_truth = False

        def __init__(self, inner, workspace=None):
            self.inner = inner

        def reconstruct(self, obs):
            return self.inner.reconstruct(obs)

    register_reconstructor("halved", Halved)
    try:
        agent = make_agent("rgbd-single", WORKSPACE, reconstructor="halved")
    finally:
        unregister_reconstructor("halved")
    assert isinstance(agent.reconstructor, Halved)
    assert agent.reconstructor.inner.mode == "single"


def test_registered_methods_are_recipes_of_named_parts():
    register_method(
        "rgbd-top4",
        Method("rgbd-fused", detector="antipodal", detector_options={"top_k": 4}, select="best"),
    )
    try:
        agent = make_agent("rgbd-top4", WORKSPACE)
        assert agent.reconstructor.mode == "fused" and agent.detector.config.top_k == 4
        assert agent.select is SELECT_RULES.get("best")
        with pytest.raises(ValueError, match="already registered"):
            register_method("rgbd-top4", Method("rgbd-single"))
    finally:
        METHODS.unregister("rgbd-top4")


def test_dotted_options_reach_nested_nerf_settings():
    agent = make_agent(
        "instant-ngp",
        WORKSPACE,
        reconstructor_options={"trainer.steps": 7, "loss.distortion_weight": 0.0},
    )
    config = agent.reconstructor.nerf_config
    assert config.trainer.steps == 7 and config.loss.distortion_weight == 0.0
    with pytest.raises(ValueError, match="no field"):
        make_agent("instant-ngp", WORKSPACE, reconstructor_options={"trainer.stepz": 7})
