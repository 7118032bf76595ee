"""The agreeing detector: a base detector's grasps that the other readings of a scene give too."""

from __future__ import annotations

import numpy as np
import pytest

from rgbgrasp_agent.grasping import SceneEstimate, make_detector
from rgbgrasp_agent.grasping.agreement import AgreeingDetector
from rgbgrasp_task.grasp import Grasp
from rgbgrasp_task.hand import PANDA_HAND
from tests.agent.grasping.scenes import scene_of

WORKSPACE = ((0.30, -0.15, 0.0), (0.60, 0.15, 0.30))
DOWN = np.diag([1.0, -1.0, -1.0])  # approach -z, closing -y


def _grasp(x: float, score: float, rotation: np.ndarray = DOWN, y: float = 0.0) -> Grasp:
    pose = np.eye(4)
    pose[:3, :3] = rotation
    pose[:3, 3] = [x, y, 0.05]
    return Grasp(pose, 0.04, score)


class TopPointsDetector:
    """One straight-down grasp per cloud point above 2 cm, best the highest."""

    def __init__(self) -> None:
        self.calls = 0

    def detect(self, scene, *, seed=None):
        self.calls += 1
        points = scene.cloud.points
        return [
            _grasp(p[0], p[2], y=p[1]) for p in points[np.argsort(-points[:, 2])] if p[2] > 0.02
        ]


def _scene(own: np.ndarray, **readings: np.ndarray) -> SceneEstimate:
    return scene_of(own, WORKSPACE, **readings)


def test_keeps_the_grasps_every_reading_gives_in_the_bases_order():
    own = np.array([[0.40, 0.0, 0.10], [0.45, 0.0, 0.08], [0.50, 0.0, 0.06]])
    # The first reading moves the highest point 3 cm (no longer the same grasp) and the
    # second 5 mm (the same); the second drops the middle one.
    front = own + [[0.03, 0.0, 0.0], [0.005, 0.0, 0.0], [0.0, 0.0, 0.0]]
    expected = own[[1, 2]] + [[0.0, 0.0, 0.0], [0.0, 0.0, 0.01]]
    base = TopPointsDetector()
    detector = AgreeingDetector(base)
    grasps = detector.detect(_scene(own, front=front, expected=expected))
    assert [g.position[0] for g in grasps] == [0.45, 0.50]
    assert detector.last_counts == {
        "grasps": 3,
        "grasps front": 3,
        "grasps expected": 2,
        "agreed": 2,
    }
    tight = AgreeingDetector(TopPointsDetector(), distance_m=0.004)
    only = tight.detect(_scene(own, front=front, expected=expected))
    assert [g.position[0] for g in only] == [0.50]


def test_falls_back_to_the_bases_grasps_where_none_is_agreed_on():
    own = np.array([[0.40, 0.0, 0.10], [0.45, 0.0, 0.08]])
    base = TopPointsDetector()
    detector = AgreeingDetector(base)
    scene = _scene(own, front=own + [0.0, 0.05, 0.0], expected=own)
    grasps = detector.detect(scene)
    assert [g.position[0] for g in grasps] == [0.40, 0.45]
    assert detector.last_counts["agreed"] == 0
    assert base.calls == 2  # the second reading was never needed
    assert "grasps expected" not in detector.last_counts


def test_a_half_turn_about_the_approach_is_the_same_grasp_a_tilt_is_not():
    half_turn = DOWN @ np.diag([-1.0, -1.0, 1.0])
    tilted = DOWN @ np.array(
        [[1.0, 0.0, 0.0], [0.0, np.cos(0.7), -np.sin(0.7)], [0.0, np.sin(0.7), np.cos(0.7)]]
    )
    detector = AgreeingDetector(TopPointsDetector())
    own = [_grasp(0.4, 1.0), _grasp(0.4, 0.9)]
    np.testing.assert_array_equal(
        detector.agreed_on(own, [_grasp(0.4, 0.5, half_turn)]), [True, True]
    )
    assert not detector.agreed_on(own[:1], [_grasp(0.4, 0.5, tilted)]).any()
    assert not detector.agreed_on(own, []).any()


def test_needs_other_readings_and_good_settings():
    detector = make_detector("agreeing", top_k=4)  # base options reach the antipodal detector
    assert detector.base.config.top_k == 4
    with pytest.raises(ValueError, match="agreement_readouts"):
        detector.detect(_scene(np.array([[0.4, 0.0, 0.1]])))
    with pytest.raises(KeyError, match="no reading 'glass'"):
        _scene(np.zeros((1, 3)), front=np.zeros((1, 3))).alternative("glass")
    with pytest.raises(ValueError, match="distance_m"):
        AgreeingDetector(distance_m=0.0)
    with pytest.raises(ValueError, match="angle_deg"):
        AgreeingDetector(angle_deg=0.0)
    with pytest.raises(ValueError, match="base_options"):
        AgreeingDetector(TopPointsDetector(), top_k=4)
    with pytest.raises(TypeError, match="grasp detector"):
        AgreeingDetector(object())


def test_the_hand_judge_keeps_grasps_that_hold_on_the_other_reading():
    """The antipodal detector's grasps on a box hold on the box's own cloud by the exact hand
    model; on a reading where a wall stands in the fingers' way, or where the box is gone,
    they do not, and the grasps that still hold are the ones kept."""
    from rgbgrasp_agent.grasping.synthetic import Primitive, sample_scene

    box = Primitive("box", (0.05, 0.12, 0.06), (0.45, 0.0), 0.0)
    own = sample_scene([box], 20000, np.random.default_rng(0))
    judge = AgreeingDetector(judge="hand")
    grasps = judge.base.detect_points(own, WORKSPACE)
    assert len(grasps) >= 5
    table_z = 0.0
    assert judge.held_on(grasps, own, table_z, PANDA_HAND).all()
    table_only = own[own[:, 2] < 0.004]
    assert not judge.held_on(grasps, table_only, table_z, PANDA_HAND).any()
    # A thin wall 1 cm off the box's +x face, over its +y half: the grasps there (closing
    # along x) put a finger in it, those on the -y half do not.
    wall = np.stack(
        np.meshgrid([0.485], np.linspace(0.0, 0.06, 13), np.linspace(0.01, 0.06, 12)), -1
    )
    walled = np.concatenate([own, wall.reshape(-1, 3)])
    held = judge.held_on(grasps, walled, table_z, PANDA_HAND)
    assert 0 < held.sum() < len(grasps)
    assert all(g.position[1] < 0.005 for g, h in zip(grasps, held, strict=True) if h)
    kept = judge.detect(_scene(own, walled=walled))
    assert judge.last_counts["held walled"] == int(held.sum())
    assert kept == [g for g, h in zip(grasps, held, strict=True) if h]
    with pytest.raises(ValueError, match="judge"):
        AgreeingDetector(judge="vote")
