"""The Panda's finger models: the real Franka fingers as built match the hand record, the
environment reports the hand of its fingers, and runs logged before the choice keep theirs."""

from __future__ import annotations

import itertools

import gymnasium as gym
import mujoco
import numpy as np
import pytest
import trimesh

import rgbgrasp_env  # noqa: F401  (registers the ids)
from rgbgrasp_env.protocol.config import (
    LEGACY_FINGERS,
    ProtocolConfig,
    config_from_json,
    config_to_json,
    load_config,
    method_spec,
    user_policy_spec,
)
from rgbgrasp_env.protocol.runner import make_env
from rgbgrasp_env.robot import (
    CAMERA_SITE,
    FINGER_BODIES,
    FINGER_HANDS,
    FINGER_JOINTS,
    FINGER_MODELS,
    FLANGE_BODY,
    TCP_SITE,
    finger_collision_boxes,
    gymnasium_robotics_franka_dir,
    panda_spec,
)
from rgbgrasp_env.robot_control import ArmController
from rgbgrasp_task.hand import PANDA_HAND, SIMULATED_PANDA_HAND
from rgbgrasp_task.workspace import Workspace

MM = 1e-3
COMMITTED_RUN = "benchmarks/results/runs/approach_rgbd"


def _posed(fingers: str, joint: float) -> tuple[mujoco.MjModel, mujoco.MjData]:
    model = panda_spec(with_actuators=False, fingers=fingers).compile()
    data = mujoco.MjData(model)
    for j in FINGER_JOINTS:
        data.qpos[model.joint(j).qposadr[0]] = joint
    mujoco.mj_forward(model, data)
    return model, data


def _in_tcp(model, data, points: np.ndarray) -> np.ndarray:
    tcp = model.site(TCP_SITE).id
    return (points - data.site_xpos[tcp]) @ data.site_xmat[tcp].reshape(3, 3)


def _finger_box_corners(model, data, body: str) -> np.ndarray:
    """(8 * boxes, 3) world corners of a finger's collision boxes."""
    geoms = np.flatnonzero((model.geom_bodyid == model.body(body).id) & (model.geom_contype > 0))
    assert len(geoms) and all(model.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX for g in geoms)
    signs = np.array(list(itertools.product((-1.0, 1.0), repeat=3)))
    return np.concatenate(
        [
            (signs * model.geom_size[g]) @ data.geom_xmat[g].reshape(3, 3).T + data.geom_xpos[g]
            for g in geoms
        ]
    )


def test_the_real_fingers_as_built_are_the_panda_hand():
    hand = PANDA_HAND
    model, data = _posed("franka", 0.5 * hand.max_width)  # fully open
    left, right = (_in_tcp(model, data, _finger_box_corners(model, data, b)) for b in FINGER_BODIES)
    for finger, side in ((left, 1.0), (right, -1.0)):
        assert np.ptp(finger[:, 0]) == pytest.approx(hand.finger_width, abs=1 * MM)
        assert finger[:, 2].max() == pytest.approx(hand.tip_z, abs=0.5 * MM)
        inner = np.abs(finger[:, 1]).min()  # the pad face
        assert inner == pytest.approx(0.5 * hand.max_width, abs=0.1 * MM)
        assert np.all(side * finger[:, 1] > 0)  # each finger on its own side of the TCP
        # Thickness where grasps hold objects: at the TCP's height along the approach.
        boxes = finger.reshape(-1, 8, 3)
        at_tcp = [b for b in boxes if b[:, 2].min() <= 0.0 <= b[:, 2].max()]
        thickness = max(np.abs(b[:, 1]).max() for b in at_tcp) - inner
        assert thickness == pytest.approx(hand.finger_thickness, abs=1.5 * MM)
    # The casing's front face, and the TCP on the flange.
    casing = [
        g
        for g in range(model.ngeom)
        if model.geom_bodyid[g] == model.body(FLANGE_BODY).id
        and model.geom_contype[g]
        and model.mesh(model.geom_dataid[g]).name == "hand_col"
    ]
    (g,) = casing
    mesh = model.mesh(model.geom_dataid[g])
    local = model.mesh_vert[mesh.vertadr[0] : mesh.vertadr[0] + mesh.vertnum[0]]
    world = local @ data.geom_xmat[g].reshape(3, 3).T + data.geom_xpos[g]
    assert _in_tcp(model, data, world)[:, 2].max() == pytest.approx(hand.palm_z, abs=0.5 * MM)
    assert model.site(TCP_SITE).pos[2] == pytest.approx(hand.tcp_z_in_flange)


def test_the_real_finger_boxes_hold_the_real_finger_mesh_and_little_more():
    mesh = trimesh.load(gymnasium_robotics_franka_dir() / "meshes" / "collision" / "finger.stl")
    boxes = finger_collision_boxes()
    centres, halves = (np.array([b[k] for b in boxes]) for k in (0, 1))
    vertices = np.asarray(mesh.vertices)
    slack = np.abs(vertices[:, None] - centres[None]) - halves[None]  # (vertices, boxes, 3)
    # Every vertex in a box (the pad face, 0.13 mm behind y = 0 on the mesh, is put at 0).
    assert np.all(slack.max(axis=2).min(axis=1) <= 0.2 * MM)
    lower, upper = (centres - halves).min(axis=0), (centres + halves).max(axis=0)
    np.testing.assert_allclose(lower, [mesh.bounds[0][0], 0.0, mesh.bounds[0][2]], atol=0.2 * MM)
    np.testing.assert_allclose(upper, mesh.bounds[1], atol=0.2 * MM)


def test_fully_closed_real_fingers_touch():
    model, data = _posed("franka", 0.0)
    pads = [
        np.flatnonzero((model.geom_bodyid == model.body(b).id) & (model.geom_contype > 0))
        for b in FINGER_BODIES
    ]
    gap = min(
        mujoco.mj_geomDistance(model, data, a, b, 0.01, None) for a in pads[0] for b in pads[1]
    )
    assert abs(gap) < 0.05 * MM
    # Closed by their actuators in a simulated world, too: the opening goes to zero.
    env = gym.make("RGBGrasp/Packed-v1", num_objects=1, num_views=1, image_size=(24, 32))
    env.reset(seed=0)
    robot = env.unwrapped._robot
    assert isinstance(robot, ArmController) and robot.max_width == pytest.approx(0.08)
    robot.command_gripper(0.0)
    robot.hold(2.0)
    # Less than a millimetre: the finger servos (kp 500 N/m) give a little to the fingers'
    # weight along the slide axis, as the model's do with either finger model.
    assert robot.gripper_width() < 1 * MM
    env.close()


def test_the_shipped_fingers_are_left_as_they_are():
    model, _ = _posed("gymnasium-robotics", 0.0)
    assert model.site(TCP_SITE).pos[2] == pytest.approx(SIMULATED_PANDA_HAND.tcp_z_in_flange)
    for body in FINGER_BODIES:
        geoms = np.flatnonzero(model.geom_bodyid == model.body(body).id)
        kinds = [model.geom_type[g] for g in geoms if model.geom_contype[g]]
        assert kinds.count(mujoco.mjtGeom.mjGEOM_CAPSULE) == 12  # the model's own
    for fingers, scale in (("gymnasium-robotics", [1.75, 1.0, 1.75]), ("franka", [1.0] * 3)):
        spec = panda_spec(with_actuators=False, fingers=fingers)
        for mesh in ("finger_viz", "finger_col"):
            np.testing.assert_array_equal(spec.mesh(mesh).scale, scale)


def test_the_camera_stays_on_the_flange_whatever_the_fingers():
    real, shipped = (panda_spec(False, f).compile() for f in FINGER_MODELS)
    np.testing.assert_array_equal(real.site(CAMERA_SITE).pos, shipped.site(CAMERA_SITE).pos)
    np.testing.assert_array_equal(real.site(CAMERA_SITE).quat, shipped.site(CAMERA_SITE).quat)
    shift = shipped.site(TCP_SITE).pos[2] - real.site(TCP_SITE).pos[2]
    assert shift == pytest.approx(0.0096)


@pytest.mark.parametrize("robot", ["panda", "flying"])
@pytest.mark.parametrize("fingers", FINGER_MODELS)
def test_the_environment_reports_the_hand_of_its_fingers(robot, fingers):
    env = gym.make(
        "RGBGrasp/Packed-v1",
        num_objects=1,
        num_views=1,
        image_size=(24, 32),
        robot=robot,
        fingers=fingers,
    )
    hand = env.unwrapped.hand
    assert hand is FINGER_HANDS[fingers]
    assert hand is (PANDA_HAND if fingers == "franka" else SIMULATED_PANDA_HAND)
    assert env.action_space["width"].high[0] == hand.max_width
    env.reset(seed=0)
    model = env.unwrapped.world.model
    prefix = "hand/" if robot == "flying" else ""
    assert model.site(prefix + TCP_SITE).pos[2] == pytest.approx(hand.tcp_z_in_flange)
    env.close()


def test_the_default_fingers_are_the_real_ones():
    env = gym.make("RGBGrasp/Pile-v1")
    assert env.unwrapped.fingers == "franka" and env.unwrapped.hand is PANDA_HAND


def test_unknown_fingers_are_refused_with_the_options():
    with pytest.raises(ValueError, match="franka.*gymnasium-robotics"):
        gym.make("RGBGrasp/Pile-v1", fingers="robotiq")
    with pytest.raises(ValueError, match="franka.*gymnasium-robotics"):
        ProtocolConfig(fingers="robotiq")
    with pytest.raises(ValueError, match="franka.*gymnasium-robotics"):
        panda_spec(fingers="robotiq")


def test_a_config_that_names_no_fingers_replays_with_the_shipped_ones():
    assert ProtocolConfig().fingers == "franka"
    assert config_to_json(ProtocolConfig())["fingers"] == "franka"  # new runs record it
    legacy = config_to_json(ProtocolConfig())
    del legacy["fingers"]
    assert config_from_json(legacy).fingers == LEGACY_FINGERS == "gymnasium-robotics"
    committed = load_config(COMMITTED_RUN)  # an old-format config.json
    assert committed.fingers == "gymnasium-robotics"
    env = make_env(committed, "pile", "mixed", "approach")
    assert env.unwrapped.hand is SIMULATED_PANDA_HAND
    env.close()
    roundtrip = config_from_json(config_to_json(ProtocolConfig(fingers="gymnasium-robotics")))
    assert roundtrip.fingers == "gymnasium-robotics"


def test_policies_plan_with_the_hand_they_are_built_for():
    spec = method_spec("gt-depth")
    assert spec.build(Workspace(), SIMULATED_PANDA_HAND).hand is SIMULATED_PANDA_HAND
    assert spec.build(Workspace()).hand is PANDA_HAND  # method_policy's default
    # A factory without a `hand` parameter is built as before.
    plain = user_policy_spec(f"{__name__}:plain_policy", options={"width": 0.05})
    assert plain.build(Workspace(), SIMULATED_PANDA_HAND) == {"width": 0.05}


def plain_policy(workspace, width=0.08):
    """A policy factory that takes no hand."""
    return {"width": width}
