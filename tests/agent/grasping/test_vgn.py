"""VGN adapter: the TSDF frame and values, the network's published layout, the voxel -> TCP grasp
mapping, checkpoint loading, and the detector's contract on a hand-built scene."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
import torch
from torch import nn

from rgbgrasp_agent.grasping.scene import SceneEstimate
from rgbgrasp_agent.grasping.vgn import (
    VGNDetector,
    VGNNetwork,
    VoxelVolume,
    integrate_tsdf,
    load_vgn_network,
)
from rgbgrasp_task.frames import look_at
from rgbgrasp_task.grasp import Grasp
from rgbgrasp_task.hand import PANDA_HAND, SIMULATED_PANDA_HAND, HandGeometry
from rgbgrasp_task.rotations import frame_from_axes, quaternion_from_matrix
from rgbgrasp_task.workspace import Workspace

VOXEL = 0.3 / 40

# The keys and shapes of VGN's published ConvNet state dict (ethz-asl/vgn, vgn_conv.pth).
VGN_CONVNET_SHAPES = {
    "encoder.conv1.weight": (16, 1, 5, 5, 5),
    "encoder.conv1.bias": (16,),
    "encoder.conv2.weight": (32, 16, 3, 3, 3),
    "encoder.conv2.bias": (32,),
    "encoder.conv3.weight": (64, 32, 3, 3, 3),
    "encoder.conv3.bias": (64,),
    "decoder.conv1.weight": (64, 64, 3, 3, 3),
    "decoder.conv1.bias": (64,),
    "decoder.conv2.weight": (32, 64, 3, 3, 3),
    "decoder.conv2.bias": (32,),
    "decoder.conv3.weight": (16, 32, 5, 5, 5),
    "decoder.conv3.bias": (16,),
    "conv_qual.weight": (1, 16, 5, 5, 5),
    "conv_qual.bias": (1,),
    "conv_rot.weight": (4, 16, 5, 5, 5),
    "conv_rot.bias": (4,),
    "conv_width.weight": (1, 16, 5, 5, 5),
    "conv_width.bias": (1,),
}


def render_depth(
    T_world_cam: np.ndarray,
    K: np.ndarray,
    shape: tuple[int, int],
    boxes: list[tuple[np.ndarray, np.ndarray]],
    table_z: float | None = 0.0,
) -> np.ndarray:
    """Ray-cast z-depth (m, float32, 0 = nothing hit) of axis-aligned boxes (lower, upper) and
    the table plane, for an OpenCV camera."""
    h, w = shape
    v, u = np.mgrid[0:h, 0:w].astype(float)
    rays = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], -1)
    d = rays.reshape(-1, 3) @ T_world_cam[:3, :3].T  # world directions with camera z = 1,
    o = T_world_cam[:3, 3]  # so a hit's ray parameter is its z-depth
    depth = np.full(len(d), np.inf)
    if table_z is not None:
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (table_z - o[2]) / d[:, 2]
        depth = np.where(t > 0, t, depth)
    for lower, upper in boxes:
        with np.errstate(divide="ignore", invalid="ignore"):
            t1 = (np.asarray(lower) - o) / d
            t2 = (np.asarray(upper) - o) / d
        t_near = np.nanmax(np.minimum(t1, t2), axis=1)
        t_far = np.nanmin(np.maximum(t1, t2), axis=1)
        hit = (t_far >= t_near) & (t_near > 0)
        depth = np.where(hit & (t_near < depth), t_near, depth)
    depth[~np.isfinite(depth)] = 0.0
    return depth.reshape(h, w).astype(np.float32)


def _no_cloud():
    raise AssertionError("the VGN detector built the point cloud")


def make_scene(
    T_world_cam: np.ndarray, K: np.ndarray, depth: np.ndarray, hand=PANDA_HAND
) -> SceneEstimate:
    return SceneEstimate(
        cam2world_cv=T_world_cam[None],
        intrinsic_cv=K,
        image_size=depth.shape,
        depth_maps=lambda stride: {0: depth[::stride, ::stride]},
        cloud=_no_cloud,
        workspace=Workspace(),
        hand=hand,
    )


@pytest.fixture
def box_scene() -> SceneEstimate:
    """A 6 x 4 x 5 cm box on the table at the workspace's centre, seen obliquely from above."""
    ws = Workspace()
    centre = ws.table_center
    K = np.array([[90.0, 0.0, 49.5], [0.0, 90.0, 39.5], [0.0, 0.0, 1.0]])
    T = look_at(centre + [0.0, -0.25, 0.40], centre + [0.0, 0.0, 0.03])
    box = (centre + [-0.03, -0.02, 0.0], centre + [0.03, 0.02, 0.05])
    return make_scene(T, K, render_depth(T, K, (80, 100), [box]))


def ringed_box_scene() -> tuple[SceneEstimate, tuple[np.ndarray, np.ndarray]]:
    """The 6 x 4 x 5 cm box of `box_scene` seen by six views 60 degrees apart, 0.25 m out and
    0.40 m above its centre, and the box's (lower, upper) corners (m, world)."""
    centre = Workspace().table_center
    K = np.array([[90.0, 0.0, 49.5], [0.0, 90.0, 39.5], [0.0, 0.0, 1.0]])
    box = (centre + [-0.03, -0.02, 0.0], centre + [0.03, 0.02, 0.05])
    azimuths = np.radians(np.arange(6) * 60.0)
    eyes = centre + np.stack(
        [0.25 * np.cos(azimuths), 0.25 * np.sin(azimuths), np.full(6, 0.40)], -1
    )
    poses = np.stack([look_at(eye, centre + [0.0, 0.0, 0.03]) for eye in eyes])
    depths = [render_depth(T, K, (80, 100), [box]) for T in poses]
    scene = SceneEstimate(
        cam2world_cv=poses,
        intrinsic_cv=K,
        image_size=(80, 100),
        depth_maps=lambda stride: {i: d[::stride, ::stride] for i, d in enumerate(depths)},
        cloud=_no_cloud,
        workspace=Workspace(),
        hand=PANDA_HAND,
    )
    return scene, box


def box_distance(point: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> float:
    """Euclidean distance (m) from `point` to the axis-aligned box [lower, upper] (0 inside)."""
    return float(np.linalg.norm(point - np.clip(point, lower, upper)))


def seeded_network(width_bias_voxels: float = 4.0) -> VGNNetwork:
    """A randomly initialised VGNNetwork (seed 0) whose width head predicts about
    `width_bias_voxels`, so that VGN's width filter lets its grasps through."""
    torch.manual_seed(0)
    net = VGNNetwork()
    with torch.no_grad():
        net.conv_width.bias.fill_(width_bias_voxels)
    return net


# --- the network -------------------------------------------------------------------------------


def test_network_has_vgn_convnet_layout():
    net = VGNNetwork()
    assert {k: tuple(v.shape) for k, v in net.state_dict().items()} == VGN_CONVNET_SHAPES
    torch.manual_seed(0)
    quality, rotation, width = net(torch.rand(2, 1, 40, 40, 40))
    assert quality.shape == (2, 1, 40, 40, 40) and width.shape == (2, 1, 40, 40, 40)
    assert rotation.shape == (2, 4, 40, 40, 40)
    assert torch.all((quality >= 0) & (quality <= 1))
    torch.testing.assert_close(rotation.norm(dim=1), torch.ones(2, 40, 40, 40))


# --- the TSDF ----------------------------------------------------------------------------------


def test_volume_sits_over_the_workspace_with_the_table_5cm_above_its_floor():
    volume = VoxelVolume.for_workspace(Workspace())
    np.testing.assert_allclose(volume.origin, (0.30, -0.15, -0.05))
    assert volume.voxel_size == pytest.approx(VOXEL)
    centres = volume.voxel_centers()
    np.testing.assert_allclose(centres[0, 0, 0], np.array(volume.origin) + VOXEL / 2)
    np.testing.assert_allclose(centres[39, 2, 7] - centres[0, 0, 0], np.array([39, 2, 7]) * VOXEL)


def test_tsdf_of_a_plane_crosses_zero_between_the_right_voxels():
    # A horizontal surface at z = 8 cm seen straight down by a camera above the centre of voxel
    # column (20, 20): its ray through that column is the optical axis (ray length 1).
    volume = VoxelVolume.for_workspace(Workspace())
    surface_z = 0.08
    column = np.array(volume.origin) + (np.array([20, 20, 0]) + 0.5) * VOXEL
    eye = np.array([column[0], column[1], 0.6])
    T = look_at(eye, eye - [0.0, 0.0, 1.0], up=(0.0, 1.0, 0.0))
    K = np.array([[60.0, 0.0, 32.0], [0.0, 60.0, 32.0], [0.0, 0.0, 1.0]])
    depth = np.full((64, 64), eye[2] - surface_z, dtype=np.float32)

    tsdf = integrate_tsdf({0: depth}, T[None], K, Workspace())
    assert tsdf.shape == (40, 40, 40) and tsdf.dtype == np.float32

    z = volume.voxel_centers()[20, 20, :, 2]
    sdf = np.clip((z - surface_z) / (4 * VOXEL), -1.0, 1.0)
    expected = np.where((np.abs(sdf) < 0.98) & (z - surface_z > -4 * VOXEL), (sdf + 1) / 2, 0.0)
    np.testing.assert_allclose(tsdf[20, 20], expected, atol=1e-6)
    # z = 8 cm is 17.33 voxels above the floor at -5 cm: the crossing lies between k = 16 and 17.
    assert tsdf[20, 20, 16] < 0.5 < tsdf[20, 20, 17]
    # Free space beyond the truncation band and space deep behind the surface both read 0.
    assert tsdf[20, 20, 25] == 0.0 and tsdf[20, 20, 5] == 0.0
    # The camera sees a square of about 0.54 m at 8 cm height: every column of the volume.
    assert np.all(tsdf[:, :, 16] < 0.5) and np.all(tsdf[:, :, 16] > 0.0)
    assert np.all(tsdf[:, :, 17] > 0.5)


def test_tsdf_zero_crossing_follows_a_box_and_the_table(box_scene):
    tsdf = integrate_tsdf(
        box_scene.depth_maps(1), box_scene.cam2world_cv, box_scene.intrinsics(1), Workspace()
    )
    volume = VoxelVolume.for_workspace(Workspace())
    centres = volume.voxel_centers()
    # Table top at z = 0, i.e. 6.67 voxels above the floor, far from the box: crossing 6 -> 7.
    i, j = 8, 30
    assert tsdf[i, j, 6] < 0.5 < tsdf[i, j, 7]
    # The box top at 5 cm (13.33 voxels up) over the box's centre column: crossing 12 -> 13.
    i, j = 20, 20
    assert abs(centres[i, j, 0, 0] - Workspace().table_center[0]) < VOXEL
    assert tsdf[i, j, 12] < 0.5 < tsdf[i, j, 13]
    # Unseen space under the box reads 0.
    assert tsdf[i, j, 8] == 0.0
    # Stored values are (tsdf + 1) / 2 for |tsdf| < 0.98, else 0.
    stored = tsdf[tsdf > 0]
    assert stored.min() >= 0.01 - 1e-6 and stored.max() < 0.99


def test_the_ringed_box_scene_shows_the_box_all_round():
    """The scene of the published-checkpoint test: its six views put the box's top and its
    four sides into the TSDF (crossings at the top and at each side's mid-height)."""
    scene, _ = ringed_box_scene()
    assert scene.cam2world_cv.shape == (6, 4, 4)
    tsdf = integrate_tsdf(scene.depth_maps(1), scene.cam2world_cv, scene.intrinsics(1), Workspace())
    # The box top at 5 cm (13.33 voxels up) over its centre column: crossing 12 -> 13.
    assert tsdf[20, 20, 12] < 0.5 < tsdf[20, 20, 13]
    # 2.5 cm up (k = 10) the sides lie at voxel i = 15.5 and 23.5 (x = 0.45 -/+ 0.03) and
    # j = 16.8 and 22.2 (y = -/+ 0.02), in voxel-centre coordinates; the voxels checked lie
    # 0.8-1.5 voxels outside a side (above 0.5) and 0.2-0.5 voxels inside (below 0.5).
    k = 10
    assert tsdf[14, 20, k] > 0.5 > tsdf[16, 20, k] > 0.0
    assert tsdf[25, 20, k] > 0.5 > tsdf[23, 20, k] > 0.0
    assert tsdf[20, 16, k] > 0.5 > tsdf[20, 17, k] > 0.0
    assert tsdf[20, 23, k] > 0.5 > tsdf[20, 22, k] > 0.0


def test_tsdf_reads_views_by_index_and_ignores_invalid_pixels(box_scene):
    depth = box_scene.depth_maps(2)[0]
    K = box_scene.intrinsics(2)
    T = box_scene.cam2world_cv[0]
    reference = integrate_tsdf([depth], T[None], K, Workspace())
    # View 1 of two poses, with a bogus view 0 that is not passed.
    poses = np.stack([np.eye(4), T])
    np.testing.assert_array_equal(integrate_tsdf({1: depth}, poses, K, Workspace()), reference)
    holes = depth.copy()
    holes[:, :5] = 0.0
    holes[:, 5:8] = np.nan
    with_holes = integrate_tsdf([holes], T[None], K, Workspace())
    assert 0 < np.count_nonzero(with_holes) < np.count_nonzero(reference)
    with pytest.raises(ValueError, match="view 3"):
        integrate_tsdf({3: depth}, poses, K, Workspace())


# --- the grasp frame mapping -------------------------------------------------------------------


class FixedOutput(nn.Module):
    """Stands in for the network: always returns the given volumes."""

    def __init__(self, quality: np.ndarray, rotation_xyzw: np.ndarray, width: np.ndarray):
        super().__init__()
        self.out = tuple(
            torch.from_numpy(np.asarray(a, dtype=np.float32))[None]
            for a in (quality[None], rotation_xyzw, width[None])
        )

    def forward(self, tsdf: torch.Tensor):
        assert tsdf.shape == (1, 1, 40, 40, 40)
        return self.out


def plane_scene(hand=PANDA_HAND) -> SceneEstimate:
    """The flat surface at z = 8 cm seen straight down (the free side is voxels k >= 17)."""
    centre = Workspace().table_center
    eye = centre + [0.0, 0.0, 0.6]
    T = look_at(eye, centre, up=(0.0, 1.0, 0.0))
    K = np.array([[60.0, 0.0, 31.5], [0.0, 60.0, 31.5], [0.0, 0.0, 1.0]])
    return make_scene(T, K, np.full((64, 64), 0.6 - 0.08, dtype=np.float32), hand)


@pytest.mark.parametrize("hand", [PANDA_HAND, SIMULATED_PANDA_HAND])
def test_forced_output_gives_the_grasp_at_the_expected_pose(hand):
    peak = np.array([23, 15, 19])
    approach = np.array([0.3, -0.2, -1.0]) / np.linalg.norm([0.3, -0.2, -1.0])
    R = frame_from_axes(approach=approach, closing=[1.0, 0.5, 0.0])
    w, x, y, z = quaternion_from_matrix(R)
    index = np.stack(np.meshgrid(*[np.arange(40)] * 3, indexing="ij"), -1)
    quality = np.exp(-np.sum((index - peak) ** 2, -1) / (2 * 3.0**2))
    rotation = np.broadcast_to(np.array([x, y, z, w])[:, None, None, None], (4, 40, 40, 40))
    width = np.full((40, 40, 40), 5.0)
    detector = VGNDetector(network=FixedOutput(quality, rotation, width), quality_threshold=0.5)

    grasps = detector.detect(plane_scene(hand))

    assert len(grasps) == 1, detector.last_counts
    g = grasps[0]
    assert g.info["voxel"] == tuple(peak)
    origin = np.array([0.30, -0.15, -0.05])  # the volume's lower corner
    vgn_position = origin + peak * VOXEL  # VGN's grasp origin, at the finger roots
    np.testing.assert_allclose(g.T_world_tcp[:3, :3], R, atol=1e-6)
    np.testing.assert_allclose(g.T_world_tcp[:3, 2], approach, atol=1e-6)
    np.testing.assert_allclose(g.T_world_tcp[:3, 3], vgn_position + (0.05 - hand.tip_z) * approach)
    # Our fingertips land where VGN's would, 5 cm ahead of its grasp origin.
    tips = g.T_world_tcp[:3, 3] + hand.tip_z * g.T_world_tcp[:3, 2]
    np.testing.assert_allclose(tips, vgn_position + 0.05 * approach)
    # Executed fully open, as VGN's simulator executes; the prediction is kept.
    assert g.width == hand.max_width and g.info["predicted_width"] == pytest.approx(5.0 * VOXEL)
    narrow = VGNDetector(
        network=FixedOutput(quality, rotation, width), quality_threshold=0.5, open_fully=False
    )
    assert narrow.detect(plane_scene(hand))[0].width == pytest.approx(5.0 * VOXEL)
    assert 0.5 < g.score <= 1.0


def test_forced_output_is_filtered_as_vgn_does():
    peak = np.array([20, 20, 19])
    index = np.stack(np.meshgrid(*[np.arange(40)] * 3, indexing="ij"), -1)
    quality = np.exp(-np.sum((index - peak) ** 2, -1) / (2 * 3.0**2))
    rotation = np.zeros((4, 40, 40, 40))
    rotation[3] = 1.0  # identity: approach along world +z (upwards), fine for the filter
    scene = plane_scene()

    def run(width_voxels: float, peak_k: int = 19, **settings) -> list[Grasp]:
        q = np.roll(quality, peak_k - 19, axis=2)
        net = FixedOutput(q, rotation, np.full((40, 40, 40), width_voxels))
        return VGNDetector(network=net, **{"quality_threshold": 0.5, **settings}).detect(scene)

    assert len(run(5.0)) == 1
    assert run(10.0) == [] and run(1.0) == []  # widths outside [1.33, 9.33] voxels
    assert run(5.0, peak_k=12) == []  # behind the surface (k < 17): masked out
    assert run(5.0, quality_threshold=0.95) == []  # the smoothed peak is 0.854
    assert run(9.0, open_fully=False)[0].width == pytest.approx(9.0 * VOXEL)
    # Widths above the hand's opening are capped at it.
    narrow_hand = plane_scene(HandGeometry(max_width=0.05))
    net = FixedOutput(quality, rotation, np.full((40, 40, 40), 9.0))
    capped = VGNDetector(network=net, quality_threshold=0.5, open_fully=False)
    assert capped.detect(narrow_hand)[0].width == 0.05


# --- checkpoints -------------------------------------------------------------------------------


def test_checkpoint_round_trips_strictly(tmp_path):
    net = seeded_network()
    path = tmp_path / "vgn_conv.pth"
    torch.save(net.state_dict(), path)
    detector = VGNDetector(checkpoint=path)
    for key, value in net.state_dict().items():
        torch.testing.assert_close(detector.network.state_dict()[key], value)
    assert not detector.network.training


def test_checkpoint_errors_name_the_problem(tmp_path):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        VGNDetector(checkpoint=tmp_path / "missing.pth")
    with pytest.raises(FileNotFoundError, match="is a directory"):
        VGNDetector(checkpoint=tmp_path)
    garbage = tmp_path / "garbage.pth"
    garbage.write_bytes(b"not a torch file")
    with pytest.raises(ValueError, match="could not be read as a torch file"):
        load_vgn_network(garbage)
    listing = tmp_path / "list.pth"
    torch.save([torch.zeros(1)], listing)
    with pytest.raises(ValueError, match="not a state dict.*list"):
        VGNDetector(checkpoint=listing)
    state = VGNNetwork().state_dict()
    state["head.weight"] = state.pop("conv_qual.weight")
    renamed = tmp_path / "renamed.pth"
    torch.save(state, renamed)
    with pytest.raises(ValueError, match=r"missing keys \['conv_qual.weight'\].*'head.weight'"):
        VGNDetector(checkpoint=renamed)
    state = VGNNetwork().state_dict()
    state["conv_rot.bias"] = torch.zeros(3)
    reshaped = tmp_path / "reshaped.pth"
    torch.save(state, reshaped)
    with pytest.raises(ValueError, match=r"conv_rot.bias: \(3,\) in the file, \(4,\) expected"):
        VGNDetector(checkpoint=reshaped)


def test_detector_needs_exactly_one_source_and_known_settings(tmp_path):
    with pytest.raises(ValueError, match="exactly one"):
        VGNDetector()
    with pytest.raises(ValueError, match="exactly one"):
        VGNDetector(tmp_path / "x.pth", network=VGNNetwork())
    with pytest.raises(TypeError, match="unknown VGNDetector settings \\['treshold'\\]"):
        VGNDetector(network=VGNNetwork(), treshold=0.5)


# --- the detector's contract -------------------------------------------------------------------


def test_detect_with_random_weights_gives_valid_ranked_grasps(box_scene):
    detector = VGNDetector(network=seeded_network(), quality_threshold=0.0, top_k=10)
    grasps = detector.detect(box_scene, seed=0)

    assert not box_scene.cloud_built
    assert 1 <= len(grasps) <= 10, detector.last_counts
    assert detector.last_counts["kept"] == len(grasps)
    assert detector.last_counts["views"] == 1
    assert set(detector.last_seconds) == {"tsdf", "network", "postprocess"}
    scores = [g.score for g in grasps]
    assert scores == sorted(scores, reverse=True)
    ws = Workspace()
    for g in grasps:
        assert isinstance(g, Grasp)
        assert 0.0 < g.width <= PANDA_HAND.max_width
        # Inside the volume, shifted at most finger_depth - tip_z along the approach.
        assert ws.contains(g.T_world_tcp[:3, 3], margin=0.05 + VOXEL)
    again = VGNDetector(network=seeded_network(), quality_threshold=0.0, top_k=10)
    assert again.detect(box_scene, seed=0) == grasps


def test_random_order_is_seeded(box_scene):
    detector = VGNDetector(network=seeded_network(), quality_threshold=0.0, top_k=None)
    ranked = detector.detect(box_scene)
    shuffled = VGNDetector(
        network=seeded_network(), quality_threshold=0.0, top_k=None, order="random"
    )
    a, b = shuffled.detect(box_scene, seed=3), shuffled.detect(box_scene, seed=3)
    assert a == b and set(a) == set(ranked) and a != ranked


@pytest.mark.skipif(
    not os.environ.get("RGBGRASP_VGN_CHECKPOINT"),
    reason="set RGBGRASP_VGN_CHECKPOINT to VGN's vgn_conv.pth to check the published weights",
)
def test_published_checkpoint_grasps_a_box_seen_all_round():
    """VGN's published network, at its default threshold, on a box it can grasp from above
    (4 cm across, the hand opens 8 cm) seen by six views: at least one grasp, ranked, over the
    threshold, fingertips at the box, approaching from above, executed fully open."""
    detector = VGNDetector(Path(os.environ["RGBGRASP_VGN_CHECKPOINT"]))
    scene, (lower, upper) = ringed_box_scene()
    grasps = detector.detect(scene, seed=0)

    assert len(grasps) >= 1, detector.last_counts
    assert detector.last_counts["views"] == 6
    scores = [g.score for g in grasps]
    assert scores == sorted(scores, reverse=True)
    assert all(detector.config.quality_threshold <= s <= 1.0 for s in scores)
    best = grasps[0]
    assert isinstance(best, Grasp) and best.width == PANDA_HAND.max_width
    tips = best.T_world_tcp[:3, 3] + PANDA_HAND.tip_z * best.T_world_tcp[:3, 2]
    assert box_distance(tips, lower, upper) <= 0.03, tips
    assert best.T_world_tcp[2, 2] < 0.0, "the approach points down, towards the table"
