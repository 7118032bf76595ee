"""Picking detectors by name and registering new ones."""

from __future__ import annotations

import numpy as np
import pytest

from rgbgrasp_agent.grasping import (
    Grasp,
    GraspDetector,
    available_detectors,
    make_detector,
    register_detector,
    unregister_detector,
)
from rgbgrasp_agent.grasping.antipodal import AntipodalGraspDetector
from tests.agent.grasping.scenes import scene_of


class FixedDetector:
    """Returns one straight-down grasp above the highest point."""

    def __init__(self, width: float = 0.05):
        self.width = width

    def detect(self, scene, *, seed=None):
        points = scene.cloud.points
        top = points[np.argmax(points[:, 2])]
        pose = np.eye(4)
        pose[:3, :3] = np.diag([1.0, -1.0, -1.0])
        pose[:3, 3] = top
        return [Grasp(pose, self.width, 1.0)]


@pytest.fixture
def fixed_name():
    name = "test-fixed"
    yield name
    if name in available_detectors():
        unregister_detector(name)


def test_builtin_is_registered_and_takes_config_overrides():
    assert "antipodal" in available_detectors()
    detector = make_detector("antipodal", top_k=4, num_contacts=64)
    assert isinstance(detector, AntipodalGraspDetector)
    assert isinstance(detector, GraspDetector)
    assert detector.config.top_k == 4 and detector.config.num_contacts == 64


def test_register_and_make_a_user_detector(fixed_name, workspace):
    register_detector(fixed_name, FixedDetector)
    assert fixed_name in available_detectors()
    detector = make_detector(fixed_name, width=0.03)
    points = np.array([[0.4, 0.0, 0.05], [0.4, 0.0, 0.02]])
    grasps = detector.detect(scene_of(points, workspace))
    assert grasps[0].width == 0.03
    np.testing.assert_allclose(grasps[0].position, [0.4, 0.0, 0.05])


def test_lazy_string_entry_point(fixed_name):
    register_detector(fixed_name, "rgbgrasp_agent.grasping.antipodal:AntipodalGraspDetector")
    assert isinstance(make_detector(fixed_name, top_k=2), AntipodalGraspDetector)


def test_duplicate_names_need_overwrite(fixed_name):
    register_detector(fixed_name, FixedDetector)
    with pytest.raises(ValueError, match="already registered"):
        register_detector(fixed_name, FixedDetector)
    register_detector(fixed_name, lambda: FixedDetector(0.07), overwrite=True)
    assert make_detector(fixed_name).width == 0.07


def test_unknown_name_lists_the_registered_ones():
    with pytest.raises(KeyError, match="antipodal"):
        make_detector("no-such-detector")


def test_factories_must_return_detectors(fixed_name):
    register_detector(fixed_name, lambda: object())
    with pytest.raises(TypeError, match="detect"):
        make_detector(fixed_name)
    with pytest.raises(TypeError):
        register_detector("bad", 42)  # type: ignore[arg-type]


def test_an_unregistered_entry_point_is_a_detector_too():
    detector = make_detector("rgbgrasp_agent.grasping.antipodal:AntipodalGraspDetector", top_k=3)
    assert isinstance(detector, AntipodalGraspDetector) and detector.config.top_k == 3
