"""The field-checked detector: a base detector's grasps whose fingers sweep through none of the
reconstruction's density, and the opacity of that sweep."""

from __future__ import annotations

import numpy as np
import pytest

from rgbgrasp_agent.grasping import PointCloud, SceneEstimate, make_detector
from rgbgrasp_agent.grasping.field_check import FieldCheckedDetector, finger_sweep_opacity
from rgbgrasp_task.grasp import Grasp
from rgbgrasp_task.hand import PANDA_HAND
from rgbgrasp_task.hand_collision import hand_boxes

WORKSPACE = ((0.30, -0.15, 0.0), (0.60, 0.15, 0.30))
DOWN = np.diag([1.0, -1.0, -1.0])  # approach -z, closing -y
WIDTH = 0.04


def _grasp(x: float, score: float = 1.0, z: float = 0.05) -> Grasp:
    pose = np.eye(4)
    pose[:3, :3] = DOWN
    pose[:3, 3] = [x, 0.0, z]
    return Grasp(pose, WIDTH, score)


def _box_density(lower, upper, value: float):
    """Density `value` per metre inside the world box lower..upper, 0 elsewhere."""
    lo, hi = np.asarray(lower), np.asarray(upper)

    def density(points: np.ndarray) -> np.ndarray:
        inside = np.all((points >= lo) & (points <= hi), axis=1)
        return np.where(inside, value, 0.0)

    return density


def _scene(density=None) -> SceneEstimate:
    return SceneEstimate(
        cam2world_cv=np.eye(4)[None],
        intrinsic_cv=np.eye(3),
        image_size=(1, 1),
        depth_maps=lambda stride: {},
        cloud=lambda: PointCloud(np.array([[0.45, 0.0, 0.02]])),
        workspace=WORKSPACE,
        hand=PANDA_HAND,
        density=density,
    )


class ListedDetector:
    """Returns the grasps it was given, best first as listed."""

    def __init__(self, grasps: list[Grasp]) -> None:
        self.grasps = grasps

    def detect(self, scene, *, seed=None):
        return list(self.grasps)


def _left_finger_column_box(grasp: Grasp, sweep: float) -> tuple[np.ndarray, np.ndarray]:
    """World box holding the whole swept left finger of `grasp`, a millimetre to spare."""
    lo, hi = hand_boxes(grasp.width, PANDA_HAND, sweep)[0]
    corners = np.array(
        [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
    )
    world = grasp.position + corners @ grasp.rotation.T
    return world.min(axis=0) - 1e-3, world.max(axis=0) + 1e-3


def test_opacity_of_a_uniform_block_in_one_fingers_way_is_one_minus_exp_of_its_length():
    grasp = _grasp(0.45, z=0.15)  # high above the table: no sample is the table's
    sweep = 0.05
    lo, hi = _left_finger_column_box(grasp, sweep)
    density = 20.0  # per metre
    opacity = finger_sweep_opacity(
        _box_density(lo, hi, density), [grasp], PANDA_HAND, table_z=0.0, sweep_m=sweep
    )
    length = PANDA_HAND.tip_z - (PANDA_HAND.palm_z - sweep)
    assert opacity.shape == (1,)
    assert opacity[0] == pytest.approx(1.0 - np.exp(-density * length), abs=0.01)
    # The same block 10 cm aside is in neither finger's way.
    aside = _box_density(lo + [0.0, 0.1, 0.0], hi + [0.0, 0.1, 0.0], density)
    assert finger_sweep_opacity(aside, [grasp], PANDA_HAND, table_z=0.0)[0] == 0.0


def test_the_table_layer_is_not_in_the_fingers_way():
    grasp = _grasp(0.45, z=0.005)
    table = _box_density([0.0, -1.0, -1.0], [1.0, 1.0, 0.0009], 1e4)
    assert finger_sweep_opacity(table, [grasp], PANDA_HAND, table_z=0.0)[0] == 0.0
    thicker = _box_density([0.0, -1.0, -1.0], [1.0, 1.0, 0.003], 1e4)
    assert finger_sweep_opacity(thicker, [grasp], PANDA_HAND, table_z=0.0)[0] > 0.99


def test_keeps_the_grasps_whose_fingers_sweep_clear_in_the_bases_order():
    blocked, clear, also_clear = _grasp(0.40, 0.9), _grasp(0.50, 0.8), _grasp(0.55, 0.7)
    lo, hi = _left_finger_column_box(blocked, 0.05)
    detector = FieldCheckedDetector(ListedDetector([blocked, clear, also_clear]), max_opacity=0.3)
    grasps = detector.detect(_scene(_box_density(lo, hi, 100.0)))
    assert [g.position[0] for g in grasps] == [0.50, 0.55]
    assert grasps[0].info["sweep_opacity"] == 0.0
    assert blocked.info["sweep_opacity"] > 0.99
    assert detector.last_counts == {"grasps": 3, "clear": 2}


def test_returns_all_grasps_least_opaque_first_where_none_is_clear():
    first, second = _grasp(0.40, 0.9), _grasp(0.50, 0.8)
    lo1, hi1 = _left_finger_column_box(first, 0.05)
    lo2, hi2 = _left_finger_column_box(second, 0.05)
    dense, thin = _box_density(lo1, hi1, 200.0), _box_density(lo2, hi2, 20.0)
    detector = FieldCheckedDetector(ListedDetector([first, second]), max_opacity=0.1)
    grasps = detector.detect(_scene(lambda p: dense(p) + thin(p)))
    assert [g.position[0] for g in grasps] == [0.50, 0.40]
    assert detector.last_counts == {"grasps": 2, "clear": 0}


def test_needs_a_scene_with_a_density_and_valid_settings():
    detector = FieldCheckedDetector(ListedDetector([_grasp(0.45)]))
    with pytest.raises(ValueError, match="is a field"):
        detector.detect(_scene(None))
    with pytest.raises(ValueError, match="gives no density"):
        _scene(None).density(np.zeros((1, 3)))
    with pytest.raises(ValueError, match="max_opacity"):
        FieldCheckedDetector(ListedDetector([]), max_opacity=1.5)
    with pytest.raises(ValueError, match="step_m"):
        FieldCheckedDetector(ListedDetector([]), step_m=0.0)
    with pytest.raises(ValueError, match="already built"):
        FieldCheckedDetector(ListedDetector([]), top_k=4)
    with pytest.raises(TypeError, match="grasp detector"):
        FieldCheckedDetector(object())


def test_registered_with_the_antipodal_base_by_default():
    detector = make_detector("field-checked", max_opacity=0.5, top_k=4)
    assert type(detector.base).__name__ == "AntipodalGraspDetector"
    assert detector.base.config.top_k == 4 and detector.max_opacity == 0.5
    assert finger_sweep_opacity(lambda p: np.zeros(len(p)), [], PANDA_HAND, table_z=0.0).shape == (
        0,
    )
