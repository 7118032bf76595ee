"""Another arm's hand: the Robotiq 2F-85 of `examples/hands/robotiq_2f85.json` loads as a
`HandGeometry`, and the built-in antipodal detector plans with its numbers: an opening the
Panda's 80 mm cannot reach, and thicker fingers that no longer fit a gap the Panda's do."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rgbgrasp_agent.grasping.registry import make_detector
from rgbgrasp_agent.grasping.synthetic import Primitive, sample_scene
from rgbgrasp_task.hand import PANDA_HAND, load_hand
from rgbgrasp_task.hand_collision import in_collision

ROBOTIQ_FILE = Path(__file__).parents[2] / "examples" / "hands" / "robotiq_2f85.json"
YAW = np.deg2rad(30.0)
NARROW = np.array([np.cos(YAW), np.sin(YAW), 0.0])
CENTRE = np.array([0.45, 0.0])


@pytest.fixture(scope="module")
def robotiq():
    return load_hand(str(ROBOTIQ_FILE))


@pytest.fixture(scope="module")
def detector():
    return make_detector("antipodal")


def test_the_example_hand_is_the_2f85(robotiq):
    assert robotiq.max_width == 0.085  # Robotiq's 85 mm stroke
    assert robotiq.finger_width == 0.022  # the pads' width
    assert robotiq.finger_thickness > PANDA_HAND.finger_thickness
    assert robotiq.finger_length > PANDA_HAND.finger_length


def test_a_box_too_wide_for_the_panda_is_grasped_by_the_2f85(detector, workspace, robotiq):
    """7 cm across: with the least finger clearance (4 mm a side) that needs 78 mm and more,
    past what the Panda's fingers grasp; the 2F-85 opens to 85 mm."""
    box = Primitive("box", (0.07, 0.12, 0.06), tuple(CENTRE), YAW)
    cloud = sample_scene([box], 20000, np.random.default_rng(0))
    assert detector.detect_points(cloud, workspace, hand=PANDA_HAND) == []
    grasps = detector.detect_points(cloud, workspace, hand=robotiq)
    assert grasps
    assert all(PANDA_HAND.max_width < g.width <= robotiq.max_width for g in grasps)
    assert all(abs(g.closing @ NARROW) > 0.9 for g in grasps)  # across the 7 cm
    for g in grasps:
        assert not in_collision(cloud[cloud[:, 2] > 0.005], g, table_z=0.0, hand=robotiq)


def _walled_box(gap: float) -> np.ndarray:
    """A 4 x 10 x 5 cm box between two walls `gap` metres from its narrow faces."""
    small = Primitive("box", (0.04, 0.10, 0.05), tuple(CENTRE), YAW)
    offset = 0.02 + gap + 0.05
    walls = [
        Primitive("box", (0.10, 0.16, 0.06), tuple(CENTRE + s * offset * NARROW[:2]), YAW)
        for s in (-1.0, 1.0)
    ]
    return sample_scene([small, *walls], 40000, np.random.default_rng(8))


def _across_the_box(grasps):
    return [
        g
        for g in grasps
        if np.linalg.norm(g.position[:2] - CENTRE) < 0.05 and abs(g.closing @ NARROW) > 0.99
    ]


def test_the_2f85s_thicker_fingers_do_not_fit_where_the_pandas_do(detector, workspace, robotiq):
    """3.5 cm gaps: the Panda's 18 mm fingers and their clearance fit, the 2F-85's 30 mm do
    not, and the hand check with the 2F-85's boxes says the Panda's grasps would hit."""
    cloud = _walled_box(0.035)
    obstacles = cloud[cloud[:, 2] > 0.005]
    for_panda = _across_the_box(detector.detect_points(cloud, workspace, hand=PANDA_HAND))
    assert for_panda
    assert _across_the_box(detector.detect_points(cloud, workspace, hand=robotiq)) == []
    assert not any(in_collision(obstacles, g, hand=PANDA_HAND, margin=-0.001) for g in for_panda)
    assert all(in_collision(obstacles, g, hand=robotiq) for g in for_panda)


def test_the_capture_command_plans_for_a_hand_file(tmp_path: Path, robotiq):
    import dataclasses
    import json

    from rgbgrasp_agent.from_images import main

    fixture = Path(__file__).parents[1] / "fixtures" / "nerfstudio_capture"
    argv = [str(fixture), "--workspace", "0.30", "-0.15", "0.0", "0.30", "--method", "rgbd-fused"]
    main([*argv, "--hand", str(ROBOTIQ_FILE), "--out", str(tmp_path / "out")])
    result = json.loads((tmp_path / "out" / "grasps.json").read_text())
    assert result["hand"] == "custom"
    assert (result["detector"], result["reconstructor"]) == (None, None)  # the method's own
    assert result["hand_geometry_m"] == dataclasses.asdict(robotiq)
    assert result["selected_rank"] == 1
    assert all(g["width_m"] <= robotiq.max_width for g in result["grasps"])
    entry = "rgbgrasp_agent.grasping.antipodal:AntipodalGraspDetector"
    panda = main([*argv, "--hand", "panda", "--detector", entry, "--out", str(tmp_path / "p")])
    assert panda["hand_geometry_m"] == dataclasses.asdict(PANDA_HAND)
    assert panda["detector"] == entry  # a user's part by its whole entry point
    assert panda["grasps"] != result["grasps"]  # the 2F-85's boxes give other grasps
    (tmp_path / "bad.json").write_text(json.dumps({"max_width": 0.085}))
    with pytest.raises(SystemExit, match="error: hand file .*bad.json.* missing: finger_width"):
        main([*argv, "--hand", str(tmp_path / "bad.json"), "--out", str(tmp_path / "bad")])


def test_the_agent_selects_a_grasp_as_wide_as_its_hand_opens(workspace, robotiq):
    """The agent's best-feasible rule checks the opening of the agent's hand, not the Panda's:
    an 83 mm grasp is executable with the 2F-85 and not with the Panda."""
    from rgbgrasp_agent.policy import GraspingAgent, select_best_feasible
    from rgbgrasp_task.grasp import Grasp

    down = np.eye(4)
    down[:3, :3] = np.diag([1.0, -1.0, -1.0])
    down[:3, 3] = workspace.center
    wide = Grasp(down, 0.083, score=1.0)
    assert select_best_feasible([wide], workspace) is None  # the Panda's 80 mm
    assert select_best_feasible([wide], workspace, hand=robotiq) is wide

    class OneView:
        uses_ground_truth = False

        def reconstruct(self, obs):
            return self

        cam2world_cv, intrinsic_cv, image_size = np.eye(4)[None], np.eye(3), (1, 1)

        def depth_maps(self, stride=1):
            return {}

        def point_cloud(self, workspace):
            return np.zeros((0, 3))

    class Wide:
        def detect(self, scene, *, seed=None):
            return [wide]

    obs = {"rgb": np.zeros((1, 1, 1, 3), np.uint8)}
    for hand, expected in ((PANDA_HAND, None), (robotiq, wide)):
        plan = GraspingAgent(OneView(), Wide(), workspace, hand=hand).decide(obs)
        assert plan.grasp == expected
