"""VGN, the Volumetric Grasping Network (Breyer et al., CoRL 2020; ethz-asl/vgn), as a grasp
detector on a `SceneEstimate`'s depth maps: a TSDF of the depth maps (`tsdf.py`, numpy), VGN's
network (`network.py`, torch; loads VGN's published `vgn_conv.pth` strictly) and VGN's
post-processing into ranked `Grasp`s (`detector.py`).

Usage::

    from rgbgrasp_agent.grasping.vgn import VGNDetector

    detector = VGNDetector("/path/to/vgn_conv.pth", device="cuda")   # weights not shipped
    grasps = detector.detect(scene)        # a SceneEstimate; its point cloud is never built
    detector.last_counts, detector.last_seconds                      # diagnostics

Frames and units (metres; world frame z up, table top at the workspace's lower z):

- VGN's task frame has the world's axes; its origin `o` is the lower corner of the TSDF cube
  (0.30 m, 40^3 voxels of 7.5 mm), placed by `VoxelVolume.for_workspace`: centred in x and y
  over the workspace's table area, its floor 0.05 m below the table top, because VGN's
  simulator and data put the table there (`src/vgn/simulation.py`: `place_table(finger_depth)`;
  `scripts/generate_data.py` on the devel branch: `origin = Transform.t([0, 0, 0.05])`). For the
  default workspace (lower corner (0.30, -0.15, 0.0)) `o = (0.30, -0.15, -0.05)`.
- TSDF voxel (i, j, k) samples `o + ((i, j, k) + 0.5) * 0.0075` (Open3D's UniformTSDFVolume
  that `src/vgn/perception.py` uses), but VGN's grasp at output voxel (i, j, k) sits at
  `p_vgn = o + (i, j, k) * 0.0075` (`src/vgn/detection.py`, `select_index` then
  `from_voxel_coordinates`; the training labels are `round(position / voxel_size)`,
  `src/vgn/dataset.py`). We keep that lattice: it is what the network learned.
- The rotation channels are a unit quaternion (x, y, z, w), scalar last (scipy's
  `Rotation.from_quat`), of VGN's grasp frame in the task frame, hence in the world frame:
  its z is the approach direction (VGN's pregrasp is 5 cm back along -z,
  `ClutterRemovalSim.execute_grasp`) and its y the closing axis (the fingers sit at +-width/2
  along y, `src/vgn/vis.py`, `draw_grasp`). Our TCP frame uses the same axes (z approach,
  y closing), so `R_world_tcp = R_vgn`; a parallel-jaw grasp is symmetric under a half turn
  about z, which VGN trains for (both quaternions are targets).
- VGN's grasp origin is at the finger roots: its fingertips reach `finger_depth` = 0.05 m
  ahead along z (`scripts/generate_data.py` places the origin between 5.5 cm outside and
  0.5 cm inside the surface; `draw_grasp` draws the fingers from 0 to `finger_depth`). Our TCP
  lies `hand.tip_z` behind the fingertips, so for the same fingertips
  `p_tcp = p_vgn + (0.05 - hand.tip_z) * z` (4.1 cm for the real Panda hand).
- Width: the output is in voxels: `width = width_vol * 0.0075` m, capped at `hand.max_width`;
  VGN keeps only widths in [1.33, 9.33] voxels (1 to 7 cm).
"""

from rgbgrasp_agent.grasping.vgn.detector import (
    VGNConfig,
    VGNDetector,
    grasp_from_voxel,
    local_maxima,
    postprocess_quality,
    valid_grasp_mask,
)
from rgbgrasp_agent.grasping.vgn.network import VGNNetwork, load_vgn_network
from rgbgrasp_agent.grasping.vgn.tsdf import VoxelVolume, integrate_tsdf

__all__ = [
    "VGNConfig",
    "VGNDetector",
    "VGNNetwork",
    "VoxelVolume",
    "grasp_from_voxel",
    "integrate_tsdf",
    "load_vgn_network",
    "local_maxima",
    "postprocess_quality",
    "valid_grasp_mask",
]
