"""The built-in antipodal detector on synthetic tabletop clouds (world frame, table at z = 0):
the cloud-level `detect_points`, and `detect` on a `SceneEstimate` around such a cloud."""

from __future__ import annotations

import numpy as np
import pytest

from rgbgrasp_agent.grasping.antipodal import AntipodalGraspDetector, table_layer
from rgbgrasp_agent.grasping.registry import make_detector
from rgbgrasp_agent.grasping.scene import PointCloud, SceneEstimate
from rgbgrasp_agent.grasping.synthetic import Primitive, sample_scene
from rgbgrasp_task.hand import PANDA_HAND, SIMULATED_PANDA_HAND
from rgbgrasp_task.hand_collision import hand_below_table, in_collision
from rgbgrasp_task.workspace import Workspace

YAW = np.deg2rad(30.0)
NARROW = np.array([np.cos(YAW), np.sin(YAW), 0.0])  # the box's 5 cm axis
CENTRE = np.array([0.45, 0.0])
BOX = Primitive("box", (0.05, 0.12, 0.06), tuple(CENTRE), YAW)


@pytest.fixture(scope="module")
def detector():
    return make_detector("antipodal")


def _offset_from_box_axis(position: np.ndarray) -> float:
    """Distance (m) of a TCP from the box's mid-plane across its narrow axis."""
    return abs(float((position[:2] - CENTRE) @ NARROW[:2]))


def test_box_is_grasped_across_its_narrow_side_with_the_right_width(detector, workspace):
    cloud = sample_scene([BOX], 20000, np.random.default_rng(0))
    grasps = detector.detect_points(cloud, workspace)
    assert len(grasps) >= 5
    best = grasps[0]
    assert abs(best.closing @ NARROW) > np.cos(np.deg2rad(5.0))
    assert best.approach[2] < -np.cos(np.deg2rad(30.0))  # from above
    # Opening: the 5 cm plus the fingers' clearance on each side, within 2 mm.
    clearance = 2 * detector.config.finger_clearance
    assert 0.05 + clearance <= best.width <= 0.05 + clearance + 0.002
    assert _offset_from_box_axis(best.position) < 0.004  # centred between the faces
    # Deep enough to hold, fingertips above the table.
    assert 0.015 < best.position[2] < 0.045
    assert not hand_below_table(best, 0.0)
    scores = [g.score for g in grasps]
    assert scores == sorted(scores, reverse=True)
    assert all(0.0 <= s <= 1.0 for s in scores)
    assert all(g.width <= PANDA_HAND.max_width for g in grasps)


@pytest.mark.parametrize("holes", [0, 20])
def test_box_with_noise_holes_and_floaters(detector, workspace, holes):
    """NeRF- or sensor-like damage: 2 mm noise, 1 cm holes, floaters in free space."""
    clean = sample_scene([BOX], 20000, np.random.default_rng(10), table_extent=None)
    hits, total = 0, 0
    for seed in range(3):
        cloud = sample_scene(
            [BOX], 20000, np.random.default_rng(seed), noise_std=0.002, holes=holes, floaters=200
        )
        grasps = detector.detect_points(cloud, workspace)
        assert grasps, f"seed {seed}: no grasp on a noisy box"
        best = grasps[0]
        assert abs(best.closing @ NARROW) > np.cos(np.deg2rad(10.0))
        assert 0.05 + 2 * detector.config.finger_clearance <= best.width <= 0.08
        assert _offset_from_box_axis(best.position) < 0.006
        assert not in_collision(clean, best, table_z=0.0, sweep=0.10, margin=-0.0015)
        total += len(grasps)
        hits += sum(in_collision(clean, g, 0.0, sweep=0.10, margin=-0.0015) for g in grasps)
    # Against the true surface (1.5 mm tolerance for the noise): none without holes; a hole
    # can hide the material a finger lands on, which a cloud cannot tell from free space.
    assert hits == 0 if holes == 0 else hits <= 0.03 * total


def test_sphere_width_matches_its_diameter(detector, workspace):
    sphere = Primitive("sphere", (0.03,), tuple(CENTRE))
    grasps = detector.detect_points(
        sample_scene([sphere], 15000, np.random.default_rng(3)), workspace
    )
    best = grasps[0]
    clearance = 2 * detector.config.finger_clearance
    assert 0.06 + clearance - 0.002 <= best.width <= 0.06 + clearance + 0.002
    # Through the centre, at its widest.
    np.testing.assert_allclose(best.position, [CENTRE[0], CENTRE[1], 0.03], atol=0.006)


@pytest.mark.parametrize(
    "shapes, noise",
    [
        ([], 0.002),  # the table alone, noisy
        ([Primitive("box", (0.20, 0.20, 0.05), tuple(CENTRE), 0.3)], 0.0),  # a 20 cm slab
        ([Primitive("box", (0.20, 0.20, 0.05), tuple(CENTRE), 0.3)], 0.002),
        ([Primitive("cylinder", (0.06, 0.10), tuple(CENTRE))], 0.0),  # 12 cm across
        ([Primitive("box", (0.10, 0.10, 0.004), tuple(CENTRE), 0.0)], 0.0),  # a 4 mm sheet
    ],
)
def test_nothing_graspable_gives_no_grasp(detector, workspace, shapes, noise):
    cloud = sample_scene(shapes, 15000, np.random.default_rng(5), noise_std=noise, floaters=50)
    assert detector.detect_points(cloud, workspace) == []


def _walled_box(gap: float, seed: int, wall_height: float = 0.06) -> np.ndarray:
    """A 4 x 10 x 5 cm box between two 10 cm wide walls `gap` metres from its faces."""
    small = Primitive("box", (0.04, 0.10, 0.05), tuple(CENTRE), YAW)
    offset = 0.02 + gap + 0.05
    walls = [
        Primitive("box", (0.10, 0.16, wall_height), tuple(CENTRE + s * offset * NARROW[:2]), YAW)
        for s in (-1.0, 1.0)
    ]
    return sample_scene([small, *walls], 40000, np.random.default_rng(seed))


def _narrow_grasps_on_box(grasps):
    return [
        g
        for g in grasps
        if np.linalg.norm(g.position[:2] - CENTRE) < 0.05 and abs(g.closing @ NARROW) > 0.7
    ]


@pytest.mark.parametrize("gap", [0.01, 0.02])
def test_candidates_in_collision_are_rejected(detector, workspace, gap):
    """A finger (1.8 cm thick, 0.5 cm clearance) does not fit in a 1 or 2 cm gap."""
    cloud = _walled_box(gap, seed=8)
    grasps = detector.detect_points(cloud, workspace)
    assert _narrow_grasps_on_box(grasps) == []
    obstacles = cloud[cloud[:, 2] > 0.005]
    for g in grasps:
        assert not in_collision(obstacles, g, table_z=0.0, sweep=0.10, margin=-0.001)


def test_low_obstacles_near_the_table_block_the_fingertips(detector, workspace):
    """6 mm tall slabs in the 1 cm gaps (the foot of a neighbour lying on the table): an exact
    cloud's table layer is thinner than them, so they block the fingers like walls do."""
    cloud = _walled_box(0.01, seed=8, wall_height=0.006)
    grasps = detector.detect_points(cloud, workspace)
    obstacles = cloud[cloud[:, 2] > 0.001]
    for g in grasps:
        assert not in_collision(obstacles, g, table_z=0.0, sweep=0.10, margin=-0.001)


@pytest.mark.parametrize(
    ("noise", "expected"),
    [(0.0, 0.002), (0.0005, (0.003, 0.006)), (0.004, 0.008)],
)
def test_table_layer_follows_the_table_points_noise(noise, expected):
    rng = np.random.default_rng(0)
    heights = rng.normal(0.0, noise, 5000) if noise else np.zeros(5000)
    layer = table_layer(heights, 0.002, 0.008)
    if isinstance(expected, tuple):
        assert expected[0] < layer < expected[1]
    else:
        assert layer == pytest.approx(expected)
    assert table_layer(heights[:10], 0.002, 0.008) == 0.008  # too few points: the thickest


def test_the_same_box_is_grasped_when_the_fingers_fit(detector, workspace):
    """Control for the test above: with 3.5 cm gaps (finger, clearance and the maps' cells fit)
    the narrow-side grasp returns, collision-free."""
    cloud = _walled_box(0.035, seed=8)
    narrow = _narrow_grasps_on_box(detector.detect_points(cloud, workspace))
    assert narrow
    obstacles = cloud[cloud[:, 2] > 0.005]
    assert any(abs(g.closing @ NARROW) > 0.99 for g in narrow)
    for g in narrow:
        if abs(g.closing @ NARROW) > 0.99:
            assert 0.04 + 2 * detector.config.finger_clearance <= g.width <= 0.06
        assert not in_collision(obstacles, g, table_z=0.0, sweep=0.10, margin=-0.001)


def test_the_thin_wall_floor_applies_to_estimates_only(detector, workspace):
    """A 4 mm plate standing on the table: without the floor the fingers pinch it straight
    across on any cloud; by default (`min_chord_estimated`, 14 mm) no grasp on an estimate
    closes on less, while on the true surfaces the pinch stays."""
    plate = Primitive("box", (0.004, 0.10, 0.05), tuple(CENTRE))
    cloud = sample_scene([plate], 20000, np.random.default_rng(0))
    unfloored = AntipodalGraspDetector(min_chord_estimated=0.0)
    pinch = unfloored.detect_points(cloud, workspace)
    assert pinch and abs(pinch[0].closing[0]) > 0.99
    assert pinch[0].width < 0.004 + 2 * unfloored.config.finger_clearance + 0.003
    assert unfloored.detect_points(cloud, workspace, true_surfaces=True) == pinch
    assert detector.config.min_chord_estimated == 0.014
    estimate = detector.detect_points(cloud, workspace)
    assert all(g.width >= 0.014 + 2 * detector.config.min_finger_clearance for g in estimate)
    assert detector.detect_points(cloud, workspace, true_surfaces=True) == pinch
    # Through a scene estimate, the scene says which it is.
    assert detector.detect(_scene(cloud, workspace)) == estimate
    assert detector.detect(_scene(cloud, workspace, true_surfaces=True)) == pinch


def test_a_detection_that_finds_nothing_tries_again_on_more_contacts(workspace):
    """A 24 cm slab (wider than the hand every way) with a 3 x 5 cm post rising 2 cm out of it
    near an edge: few sampled contacts lie where a grasp passes. 16 contacts find none, and the
    retry's 256 find the post; a first pass that finds grasps is returned as it is."""
    slab = Primitive("box", (0.24, 0.24, 0.03), tuple(CENTRE), 0.0)
    post = Primitive("box", (0.03, 0.05, 0.05), (CENTRE[0], 0.10), 0.0)
    cloud = sample_scene([slab, post], 30000, np.random.default_rng(0))
    assert AntipodalGraspDetector(num_contacts=16, retry_contacts=0).detect_points(
        cloud, workspace
    ) == []  # fmt: skip
    retrying = AntipodalGraspDetector(num_contacts=16, retry_contacts=256)
    grasps = retrying.detect_points(cloud, workspace)
    assert grasps and retrying.last_counts["retried"] == 1
    assert all(np.linalg.norm(g.position[:2] - (CENTRE[0], 0.10)) < 0.02 for g in grasps)
    first = AntipodalGraspDetector(num_contacts=8, retry_contacts=0).detect_points(
        cloud, workspace, seed=2
    )
    assert first
    same = AntipodalGraspDetector(num_contacts=8, retry_contacts=256)
    assert same.detect_points(cloud, workspace, seed=2) == first
    assert "retried" not in same.last_counts
    assert AntipodalGraspDetector().config.retry_contacts == 1024


def test_hand_below_the_table_is_rejected(detector, workspace):
    """A 2 cm tall puck: every grasp keeps the fingertips above the table."""
    puck = Primitive("cylinder", (0.025, 0.02), tuple(CENTRE))
    grasps = detector.detect_points(
        sample_scene([puck], 15000, np.random.default_rng(9)), workspace
    )
    assert grasps
    for g in grasps:
        assert not hand_below_table(g, 0.0, clearance=0.002)
        assert g.position[2] + PANDA_HAND.tip_z * g.approach[2] > 0.002


def test_ranking_is_stable_under_a_seed(workspace):
    shapes = [
        BOX,
        Primitive("cylinder", (0.03, 0.10), (0.37, 0.09)),
        Primitive("sphere", (0.03,), (0.53, -0.09)),
    ]
    cloud = sample_scene(shapes, 30000, np.random.default_rng(11))
    detector = make_detector("antipodal")
    first = detector.detect_points(cloud, workspace, seed=3)
    again = make_detector("antipodal").detect_points(cloud.copy(), workspace, seed=3)
    assert len(first) > 10
    assert first == again  # same poses, widths and scores, in the same order
    # Another seed samples other contacts, but the best grasps are equally good.
    other = detector.detect_points(cloud, workspace, seed=4)
    assert abs(other[0].score - first[0].score) < 0.05
    # The default seed is fixed: repeated calls agree.
    assert detector.detect_points(cloud, workspace) == detector.detect_points(cloud, workspace)


def test_workspace_object_and_bounds_pair_agree(detector, workspace):
    cloud = sample_scene([BOX], 10000, np.random.default_rng(12))
    by_object = detector.detect_points(cloud, workspace)
    by_pair = detector.detect_points(cloud, (workspace.lower, workspace.upper))
    assert by_object == by_pair


def test_points_outside_the_workspace_are_never_grasped(detector, workspace):
    outside = Primitive("box", (0.04, 0.04, 0.05), (0.80, 0.0), 0.0)  # 20 cm beyond it
    grasps = detector.detect_points(
        sample_scene([outside, BOX], 20000, np.random.default_rng(13)), workspace
    )
    assert grasps
    lower, upper = np.asarray(workspace.lower), workspace.upper
    for g in grasps:
        assert np.all(g.position >= lower - 1e-9) and np.all(g.position <= upper + 1e-9)


@pytest.mark.parametrize(
    "points, message",
    [
        (np.zeros((0, 3)), "empty"),
        (np.array([[0.4, 0.0, 0.02], [np.nan, 0.0, 0.0]]), "non-finite"),
        (np.array([[0.4, 0.0, np.inf]]), "non-finite"),
        (np.zeros((5, 2)), r"shape \(N, 3\)"),
    ],
)
def test_bad_input_raises_a_clear_error(detector, workspace, points, message):
    with pytest.raises(ValueError, match=message):
        detector.detect_points(points, workspace)


def test_bad_workspace_and_normals_raise(detector, workspace):
    cloud = sample_scene([BOX], 2000, np.random.default_rng(14))
    with pytest.raises(TypeError, match="workspace"):
        detector.detect_points(cloud, 0.3)
    with pytest.raises(ValueError, match="normals"):
        detector.detect_points(cloud, workspace, normals=np.zeros((3, 3)))


def test_given_normals_are_used(detector, workspace):
    """Normals that contradict the geometry (all vertical) make the side contacts fail."""
    cloud = sample_scene([BOX], 15000, np.random.default_rng(15))
    normals = np.tile([0.0, 0.0, 1.0], (len(cloud), 1))
    assert detector.detect_points(cloud, workspace, normals=normals) == []


def test_a_face_the_cameras_missed_still_gives_the_grasp(detector, workspace):
    """Only one of the two narrow faces is in the cloud (the far side of a single view): the
    outline of the top tells the missing face is square to the closing axis."""
    cloud = sample_scene([BOX], 20000, np.random.default_rng(16))
    across = (cloud[:, :2] - CENTRE) @ NARROW[:2]
    cloud = cloud[~((across > 0.0245) & (cloud[:, 2] > 0.001))]
    best = detector.detect_points(cloud, workspace)[0]
    assert abs(best.closing @ NARROW) > np.cos(np.deg2rad(5.0))
    assert best.width >= 0.05 + 2 * detector.config.finger_clearance - 0.001


def test_finger_order_keeps_the_wrist_near_its_rest(detector, workspace):
    cloud = sample_scene([BOX], 15000, np.random.default_rng(17))
    grasps = detector.detect_points(cloud, workspace)
    hint = np.asarray(detector.config.hand_x_hint)
    assert all(g.rotation[:, 0] @ hint >= -1e-9 for g in grasps)
    counts = detector.last_counts
    assert counts["rays"] > counts["width fits"] / 10 > 0
    assert counts["antipodal"] >= counts["kept"] == len(grasps)


def _open_box(rng: np.random.Generator) -> tuple[np.ndarray, float]:
    """A 6.2 cm square tube, 6 mm walls, 8 cm tall, whose floor inside no camera saw."""
    inner, wall, height = 0.05, 0.006, 0.08
    off = 0.5 * (inner + wall)
    walls = [
        Primitive("box", (wall, inner + 2 * wall, height), (CENTRE[0] + s * off, CENTRE[1]))
        for s in (-1.0, 1.0)
    ] + [
        Primitive("box", (inner, wall, height), (CENTRE[0], CENTRE[1] + s * off))
        for s in (-1.0, 1.0)
    ]
    cloud = sample_scene(walls, 40000, rng)
    interior = np.all(np.abs(cloud[:, :2] - CENTRE) < 0.5 * inner, axis=1) & (cloud[:, 2] < 0.01)
    return cloud[~interior], inner


def test_fingers_never_enter_space_the_cloud_never_saw(workspace):
    cloud, inner = _open_box(np.random.default_rng(18))

    def wall_pinches(grasps):
        # A grasp from above across one wall puts one finger down into the tube, whose columns
        # show nothing. (Tilted, a finger's column meets the far wall's inside, which is seen.)
        return [g for g in grasps if g.width < 0.03 and g.approach[2] < -0.98]

    # 6 mm walls are thinner than the floor on estimated clouds: off, so that it is the unseen
    # columns alone that stop the pinches.
    options = {"min_chord_estimated": 0.0}
    blind = make_detector("antipodal", unseen_blocks_fingers=False, **options)
    assert wall_pinches(blind.detect_points(cloud, workspace))  # control: unseen taken as free
    careful = make_detector("antipodal", **options).detect_points(cloud, workspace)
    assert wall_pinches(careful) == []


def test_a_cloud_cropped_above_the_table_is_still_grasped(detector, workspace):
    """With no table points nothing can be called unseen; the box is grasped as before."""
    cloud = sample_scene([BOX], 20000, np.random.default_rng(19))
    best = detector.detect_points(cloud[cloud[:, 2] > 0.01], workspace)[0]
    assert abs(best.closing @ NARROW) > np.cos(np.deg2rad(5.0))


def _scene(
    points: np.ndarray,
    workspace: Workspace,
    hand=PANDA_HAND,
    normals: np.ndarray | None = None,
    true_surfaces: bool = False,
) -> SceneEstimate:
    """A scene estimate whose cloud is `points` (no views: the detector reads only the cloud),
    the true surfaces where `true_surfaces`."""
    return SceneEstimate(
        cam2world_cv=np.eye(4)[None],
        intrinsic_cv=np.eye(3),
        image_size=(1, 1),
        depth_maps=lambda stride: {},
        cloud=lambda: PointCloud(points, normals),
        workspace=workspace,
        hand=hand,
        true_surfaces=true_surfaces,
    )


@pytest.mark.parametrize("with_normals", [False, True])
def test_detect_on_a_scene_is_detect_points_on_its_cloud(detector, workspace, with_normals):
    cloud = sample_scene([BOX], 15000, np.random.default_rng(20))
    normals = np.tile([0.0, 0.0, 1.0], (len(cloud), 1)) if with_normals else None
    on_points = detector.detect_points(cloud, workspace, normals=normals, seed=5)
    counts = dict(detector.last_counts)
    on_scene = detector.detect(_scene(cloud, workspace, normals=normals), seed=5)
    assert on_scene == on_points
    assert detector.last_counts == counts
    assert (on_scene == []) == with_normals  # the given (wrong) normals reach the detector


def test_detect_plans_for_the_scenes_hand_unless_the_constructor_pins_one(workspace):
    cloud = sample_scene([BOX], 15000, np.random.default_rng(21))
    free = make_detector("antipodal")
    assert free.config.hand is None
    for_panda = free.detect(_scene(cloud, workspace, PANDA_HAND))
    for_sim = free.detect(_scene(cloud, workspace, SIMULATED_PANDA_HAND))
    assert for_panda and for_sim
    assert for_sim != for_panda  # the longer, broader fingers change the grasps
    assert for_panda == free.detect_points(cloud, workspace)  # PANDA_HAND when none is given
    assert for_sim == free.detect_points(cloud, workspace, hand=SIMULATED_PANDA_HAND)
    pinned = make_detector("antipodal", hand=SIMULATED_PANDA_HAND)
    assert pinned.detect(_scene(cloud, workspace, PANDA_HAND)) == for_sim
    assert pinned.detect_points(cloud, workspace, hand=PANDA_HAND) == for_sim


def test_an_empty_scene_cloud_gives_no_grasp(workspace):
    detector = AntipodalGraspDetector()
    assert detector.detect(_scene(np.zeros((0, 3)), workspace)) == []
    with pytest.raises(ValueError, match="empty"):
        detector.detect_points(np.zeros((0, 3)), workspace)
