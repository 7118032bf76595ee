import dataclasses
import hashlib
import textwrap

import numpy as np
import pytest

from rgbgrasp_env.camera import CameraIntrinsics
from rgbgrasp_env.trajectories import (
    VIEW_RANGES_DEG,
    CameraTrajectory,
    TrajectoryConfig,
    approach_trajectory,
    available_trajectories,
    circular_trajectory,
    load_trajectory_file,
    make_trajectory,
    measure_view_range_deg,
    parse_trajectory_name,
    prepare_trajectory,
    register_trajectory,
    register_trajectory_family,
    scene_target,
    trajectory_label,
    unregister_trajectory,
    user_trajectory,
    view_range_of_label,
)
from rgbgrasp_task.approach import ApproachArc
from rgbgrasp_task.frames import look_at, project
from rgbgrasp_task.workspace import Workspace

WS = Workspace()
CFG = TrajectoryConfig()


def _azimuths(poses, target):
    return np.degrees(np.unwrap(np.arctan2(poses[:, 1, 3] - target[1], poses[:, 0, 3] - target[0])))


@pytest.mark.parametrize("view_range", [90, 180, 270])
def test_circular_trajectories_span_their_view_range(view_range):
    traj = circular_trajectory(WS, view_range, 12, CFG)
    az = _azimuths(traj.T_world_cam, scene_target(WS, CFG))
    assert np.ptp(az) == pytest.approx(view_range, abs=1e-6)
    np.testing.assert_allclose(traj.T_world_cam[:, 2, 3], CFG.circle_height)


def test_full_circle_has_no_repeated_view():
    traj = circular_trajectory(WS, 360, 12, CFG)
    az = _azimuths(traj.T_world_cam, scene_target(WS, CFG))
    assert np.diff(az) == pytest.approx(np.full(11, 30.0))


def test_approach_descends_over_a_quarter_circle_looking_at_the_scene():
    traj = approach_trajectory(WS, 12, CFG)
    target = scene_target(WS, CFG)
    assert np.ptp(_azimuths(traj.T_world_cam, target)) == pytest.approx(90.0)
    heights = traj.T_world_cam[:, 2, 3]
    assert heights[0] == pytest.approx(0.60) and heights[-1] == pytest.approx(0.40)
    assert np.all(np.diff(heights) < 0)
    K = CameraIntrinsics().K
    for T in traj.T_world_cam:  # the scene centre projects to the image centre
        u, v, z = project(target[None], T, K)[0]
        assert (u, v) == pytest.approx((K[0, 2], K[1, 2]), abs=1e-6) and z > 0


def test_look_at_and_projection_conventions():
    T = look_at([0.0, 0.0, 1.0], [0.0, 0.0, 0.0], up=(1.0, 0.0, 0.0))
    K = CameraIntrinsics().K
    # Straight down with image top towards +x: a point at +x appears above the centre (v < cy),
    # a point at +y appears left of it (x right = -y world here).
    u, v, z = project(np.array([[0.1, 0.0, 0.0]]), T, K)[0]
    assert v < K[1, 2] and u == pytest.approx(K[0, 2]) and z == pytest.approx(1.0)
    u, v, _ = project(np.array([[0.0, 0.1, 0.0]]), T, K)[0]
    assert u < K[0, 2]


def test_jitter_is_seeded_and_user_poses_are_checked():
    a = make_trajectory("approach", WS, 6, CFG, np.random.default_rng(1))
    b = make_trajectory("approach", WS, 6, CFG, np.random.default_rng(1))
    np.testing.assert_array_equal(a.T_world_cam, b.T_world_cam)
    with pytest.raises(ValueError, match="not a rotation"):
        bad = np.eye(4)[None].copy()
        bad[0, 0, 0] = 2.0
        user_trajectory(bad, WS)
    with pytest.raises(ValueError, match="NaN"):
        user_trajectory(np.full((1, 4, 4), np.nan), WS)
    with pytest.raises(ValueError, match="unknown trajectory"):
        make_trajectory("circular-400", WS, 6, CFG, np.random.default_rng(0))


# A workspace away from the world origin and the x axis: a view range measured about the origin
# (the old bug) is far off here.
SHIFTED_WS = Workspace(lower=(0.45, 0.20, 0.02))


@pytest.mark.parametrize("num_views", [12, 7])
@pytest.mark.parametrize("view_range", [*VIEW_RANGES_DEG, 22.5])
@pytest.mark.parametrize("ws", [WS, SHIFTED_WS], ids=["default", "shifted"])
def test_named_circles_as_pose_arrays_report_their_view_range(view_range, num_views, ws):
    named = make_trajectory(
        f"circular-{view_range:g}", ws, num_views, CFG, np.random.default_rng(3)
    )
    user = user_trajectory(named.T_world_cam.copy(), ws)
    assert user.view_range_deg == pytest.approx(view_range, abs=1.0)
    assert named.view_range_deg == view_range


@pytest.mark.parametrize("ws", [WS, SHIFTED_WS], ids=["default", "shifted"])
def test_approach_arc_as_pose_array_reports_a_quarter_circle(ws):
    named = make_trajectory("approach", ws, 12, CFG, np.random.default_rng(5))
    assert user_trajectory(named.T_world_cam, ws).view_range_deg == pytest.approx(90.0, abs=1.0)


def _circle(azimuths_deg, ws=WS, radius=0.2, height=0.4):
    c = ws.table_center
    a = np.radians(azimuths_deg)
    eyes = np.stack(
        [c[0] + radius * np.cos(a), c[1] + radius * np.sin(a), np.full(a.shape, height)]
    )
    return np.stack([look_at(e, c) for e in eyes.T])


def test_view_range_rule():
    # Views sweep about the scene's vertical axis; capture order is unwrapped across +-180.
    assert measure_view_range_deg(_circle([170, 190, 210]), WS) == pytest.approx(40.0)
    # Back and forth: the span, not the path length.
    assert measure_view_range_deg(_circle([0, 60, 20, 80]), WS) == pytest.approx(80.0)
    # N views evenly 360/N apart close the circle: 360. Going round twice is 360 too.
    assert measure_view_range_deg(_circle([0, 120, 240]), WS) == pytest.approx(360.0)
    assert measure_view_range_deg(_circle(np.arange(10) * 80.0), WS) == pytest.approx(360.0)
    # A gap wider than the widest step: not closed.
    assert measure_view_range_deg(_circle([0, 100, 200]), WS) == pytest.approx(200.0)
    # A camera straight above the scene has no azimuth and is left out; one view sweeps nothing.
    above = look_at(WS.table_center + [0, 0, 0.5], WS.table_center, up=(1.0, 0.0, 0.0))
    poses = np.concatenate([_circle([10]), above[None], _circle([50])])
    assert measure_view_range_deg(poses, WS) == pytest.approx(40.0)
    assert measure_view_range_deg(_circle([30]), WS) == 0.0
    # The same poses measured about the world origin would sweep only a few degrees.
    far = Workspace(lower=(-0.15, -0.15, 0.0))
    assert measure_view_range_deg(_circle([0, 120, 240], ws=SHIFTED_WS), far) < 30


def test_built_in_jitter_draws_one_uniform_shift_from_rng():
    for name, build in [
        ("approach", lambda s: approach_trajectory(WS, 6, CFG, s)),
        ("circular-22.5", lambda s: circular_trajectory(WS, 22.5, 6, CFG, s)),
        ("circular-360", lambda s: circular_trajectory(WS, 360, 6, CFG, s)),
    ]:
        rng, ref = np.random.default_rng(11), np.random.default_rng(11)
        traj = make_trajectory(name, WS, 6, CFG, rng)
        shift = ref.uniform(-CFG.azimuth_jitter_deg, CFG.azimuth_jitter_deg)
        assert traj.T_world_cam.tobytes() == build(shift).T_world_cam.tobytes()
        assert rng.random() == ref.random()  # no other draw
        assert traj.name == name == trajectory_label(name)


def test_approach_arc_family_sweeps_the_arc_it_names():
    wide = make_trajectory("approach-arc-180", WS, 7, CFG, np.random.default_rng(4))
    shift = np.random.default_rng(4).uniform(-CFG.azimuth_jitter_deg, CFG.azimuth_jitter_deg)
    wider_config = dataclasses.replace(CFG, approach_arc_deg=180.0)
    direct = approach_trajectory(WS, 7, wider_config, shift)
    assert wide.T_world_cam.tobytes() == direct.T_world_cam.tobytes()
    assert wide.name == "approach-arc-180" == direct.name == trajectory_label("approach-arc-180")
    assert wide.view_range_deg == 180.0 == view_range_of_label("approach-arc-180")
    assert measure_view_range_deg(wide.T_world_cam, WS) == pytest.approx(180.0, abs=1e-6)
    # The same heights as the paper's arc: only the sweep differs.
    paper = approach_trajectory(WS, 7, CFG, shift)
    np.testing.assert_allclose(wide.T_world_cam[:, 2, 3], paper.T_world_cam[:, 2, 3])
    assert paper.name == "approach"
    ninety = make_trajectory("approach-arc-90", WS, 7, CFG, np.random.default_rng(4))
    assert ninety.T_world_cam.tobytes() == paper.T_world_cam.tobytes()
    assert parse_trajectory_name("approach-arc-180") == ("approach-arc", "180")
    for name in ["approach-arc-0", "approach-arc-400", "approach-arc-wide"]:
        with pytest.raises(ValueError, match=f"unknown trajectory '{name}'.*arc must be"):
            make_trajectory(name, WS, 4, CFG, np.random.default_rng(0))


def _overhead(workspace, num_views, config, rng):
    """A custom trajectory: views looking down from a ring of small radius above the scene."""
    target = scene_target(workspace, config)
    azimuths = np.linspace(0, 2 * np.pi, num_views, endpoint=False) + rng.uniform(0, 1)
    offsets = np.stack([0.05 * np.cos(azimuths), 0.05 * np.sin(azimuths), 0 * azimuths + 0.5], 1)
    poses = np.stack([look_at(target + o, target) for o in offsets])
    return CameraTrajectory("ignored", poses, 360.0)


@pytest.fixture
def registered():
    names = []

    def register(name, factory, family=False):
        (register_trajectory_family if family else register_trajectory)(name, factory)
        names.append(name)

    yield register
    for name in names:
        unregister_trajectory(name)


def test_register_a_custom_trajectory_and_build_it_by_name(registered):
    registered("overhead", _overhead)
    assert "overhead" in available_trajectories()
    a = make_trajectory("overhead", WS, 5, CFG, np.random.default_rng(2))
    b = make_trajectory("overhead", WS, 5, CFG, np.random.default_rng(2))
    assert a.name == "overhead" and len(a) == 5 and a.view_range_deg == 360.0
    np.testing.assert_array_equal(a.T_world_cam, b.T_world_cam)
    assert view_range_of_label("overhead") == 360.0
    with pytest.raises(ValueError, match="already registered"):
        register_trajectory("overhead", _overhead)
    with pytest.raises(ValueError, match="already registered"):
        register_trajectory_family("approach", _overhead)
    with pytest.raises(TypeError, match="callable"):
        register_trajectory("broken", "not an entry point")
    # A factory must give the views asked for.
    registered("three", lambda ws, n, cfg, rng: _overhead(ws, 3, cfg, rng))
    with pytest.raises(ValueError, match="made 3 views, 5 asked for"):
        make_trajectory("three", WS, 5, CFG, np.random.default_rng(0))


def test_register_a_trajectory_family(registered):
    def ring(parameter, workspace, num_views, config, rng):
        radius = float(parameter)
        return _overhead(workspace, num_views, TrajectoryConfig(radius=radius), rng)

    registered("ring", ring, family=True)
    assert "ring-<parameter>" in available_trajectories()
    assert parse_trajectory_name("ring-0.1") == ("ring", "0.1")
    assert make_trajectory("ring-0.1", WS, 4, CFG, np.random.default_rng(0)).name == "ring-0.1"


def test_unknown_name_lists_the_registered_names(registered):
    registered("overhead", _overhead)
    for name in ["spiral", "circular", "circular-", "user-0123456789"]:
        with pytest.raises(ValueError, match="unknown trajectory") as error:
            make_trajectory(name, WS, 4, CFG, np.random.default_rng(0))
        message = str(error.value)
        assert "approach" in message and "circular-<parameter>" in message
        assert "overhead" in message and ".npy" in message
    for name in ["circular-0", "circular-400", "circular-nan", "circular-wide"]:
        with pytest.raises(ValueError, match="unknown trajectory.*view range"):
            make_trajectory(name, WS, 4, CFG, np.random.default_rng(0))
    with pytest.raises(ValueError, match="unknown trajectory"):
        trajectory_label("spiral")
    with pytest.raises(KeyError, match="registered: approach"):
        unregister_trajectory("spiral")


def test_entry_points(tmp_path, monkeypatch):
    (tmp_path / "my_trajectories.py").write_text(
        textwrap.dedent(
            """
            from rgbgrasp_env.trajectories import TrajectoryConfig, circular_trajectory
            from rgbgrasp_task.workspace import Workspace

            def half_circle(workspace, num_views, config, rng):
                return circular_trajectory(workspace, 180.0, num_views, config, rng.uniform())

            POSES = circular_trajectory(Workspace(), 60.0, 3, TrajectoryConfig()).T_world_cam
            """
        )
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    traj = make_trajectory("my_trajectories:half_circle", WS, 4, CFG, np.random.default_rng(0))
    assert len(traj) == 4 and traj.name == "my_trajectories:half_circle"
    assert trajectory_label("my_trajectories:half_circle") == "my_trajectories:half_circle"
    poses = make_trajectory("my_trajectories:POSES", WS, 12, CFG, np.random.default_rng(0))
    assert len(poses) == 3 and poses.view_range_deg == pytest.approx(60.0)
    with pytest.raises(ValueError, match="has no 'missing'"):
        make_trajectory("my_trajectories:missing", WS, 4, CFG, np.random.default_rng(0))
    with pytest.raises(ValueError, match="cannot import"):
        make_trajectory("no_such_module_here:x", WS, 4, CFG, np.random.default_rng(0))
    # A registered name may be a lazy entry point too.
    register_trajectory("lazy-half-circle", "my_trajectories:half_circle")
    try:
        assert len(make_trajectory("lazy-half-circle", WS, 2, CFG, np.random.default_rng(0))) == 2
    finally:
        unregister_trajectory("lazy-half-circle")


def test_npy_file_round_trip_and_stable_label(tmp_path):
    poses = make_trajectory(
        "circular-180", SHIFTED_WS, 9, CFG, np.random.default_rng(4)
    ).T_world_cam
    path = tmp_path / "poses.npy"
    np.save(path, poses)
    expected = "user-" + hashlib.sha256(poses.astype("<f8").tobytes()).hexdigest()[:10]
    np.testing.assert_array_equal(load_trajectory_file(path), poses)
    for spec in (path, str(path)):
        traj = make_trajectory(spec, SHIFTED_WS, 3, CFG, np.random.default_rng(0))
        np.testing.assert_array_equal(traj.T_world_cam, poses)
        assert traj.name == trajectory_label(spec) == expected
        assert traj.view_range_deg == pytest.approx(180.0, abs=1.0)
    assert trajectory_label(poses) == trajectory_label(poses.astype(">f8")) == expected
    assert trajectory_label(poses.tolist()) == expected
    assert user_trajectory(poses, SHIFTED_WS).name == expected
    assert view_range_of_label(expected) is None
    other = poses.copy()
    other[0, 0, 3] += 1e-9
    assert trajectory_label(other) != expected
    # The env reads a file once, up front.
    spec, num_views = prepare_trajectory(str(path), SHIFTED_WS, 12, CFG)
    assert num_views == 9 and trajectory_label(spec) == expected


def test_bad_trajectory_files_are_named(tmp_path):
    missing = tmp_path / "missing.npy"
    with pytest.raises(FileNotFoundError, match="missing.npy"):
        make_trajectory(str(missing), WS, 4, CFG, np.random.default_rng(0))
    flat = tmp_path / "flat.npy"
    np.save(flat, np.zeros((5, 16)))
    with pytest.raises(ValueError, match=r"flat\.npy.*\(V, 4, 4\).*\(5, 16\)"):
        load_trajectory_file(flat)
    skew = tmp_path / "skew.npy"
    poses = _circle([0, 40, 80])
    poses[1, :3, :3] *= 2.0
    np.save(skew, poses)
    with pytest.raises(ValueError, match=r"skew\.npy.*pose \[1\] is not a rotation"):
        load_trajectory_file(skew)
    text = tmp_path / "text.npy"
    text.write_text("not an array")
    with pytest.raises(ValueError, match="text.npy.*not a .npy array"):
        load_trajectory_file(text)
    strings = tmp_path / "strings.npy"
    np.save(strings, np.array(["a", "b"]))
    with pytest.raises(ValueError, match="strings.npy.*numeric"):
        load_trajectory_file(strings)


def test_view_range_of_label_and_early_checks():
    assert view_range_of_label("circular-22.5") == 22.5
    assert view_range_of_label("circular-360") == 360.0
    assert view_range_of_label("approach") == CFG.approach_arc_deg
    assert parse_trajectory_name("approach") == ("approach", None)
    assert parse_trajectory_name("circular-180") == ("circular", "180")
    assert prepare_trajectory("circular-90", WS, 6, CFG) == ("circular-90", 6)
    with pytest.raises(ValueError, match="unknown trajectory"):
        prepare_trajectory("circular-400", WS, 6, CFG)


def test_the_nerf_synthetic_approach_views_are_the_environments_approach_arc():
    """One definition: the synthetic views (NeRF tests and benchmarks) fly the environment's
    approach arc (its default geometry, without the random azimuth shift) to the bit."""
    from rgbgrasp_agent.nerf import synthetic

    for ws in (WS, Workspace(lower=(0.25, -0.10, 0.0), size=0.25)):
        env_poses = approach_trajectory(ws, 12, CFG).T_world_cam
        assert synthetic.approach_arc(ws.table_center, 12).tobytes() == env_poses.tobytes()
    wider = dataclasses.replace(CFG, approach_arc_deg=180.0, radius=0.3)
    np.testing.assert_array_equal(
        synthetic.approach_arc(WS.table_center, 7, wider.approach_arc()),
        approach_trajectory(WS, 7, wider).T_world_cam,
    )


def test_the_configs_approach_arc_carries_every_approach_field():
    config = TrajectoryConfig(
        radius=0.3,
        approach_start_height=0.7,
        approach_end_height=0.35,
        approach_arc_deg=120.0,
        centre_azimuth_deg=150.0,
        target_height=0.02,
    )
    arc = config.approach_arc()
    assert (arc.radius_m, arc.start_height_m, arc.end_height_m) == (0.3, 0.7, 0.35)
    assert (arc.arc_deg, arc.centre_azimuth_deg, arc.target_height_m) == (120.0, 150.0, 0.02)
    assert TrajectoryConfig().approach_arc() == ApproachArc()
