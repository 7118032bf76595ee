"""Scene reconstruction from the wrist camera's views: the `Reconstructor` protocol, the
built-in reconstructors (NeRF, simulated sensor depth of one view or all views fused, and the
ground-truth-depth oracle). The point-cloud clean-up every method shares is
`rgbgrasp_task.point_cloud.clean_point_cloud`; importing this package loads no torch (the NeRF
is imported when first built).

Frames and units: world frame (z up, table top at the workspace's lower z), metres; cameras are
OpenCV camera-to-world poses `cam2world_cv`; depth maps are z-depth in metres, 0 = invalid.

    from rgbgrasp_agent.reconstruction import make_reconstructor

    reconstructor = make_reconstructor("rgbd-fused")
    reconstruction = reconstructor.reconstruct(obs)         # obs: the env's observation dict
    cloud = reconstruction.point_cloud(workspace)           # (N, 3) world frame
    depth = reconstruction.depth_maps()                     # {view index: (H, W) z-depth, m}

Your own reconstructor is any object with `uses_ground_truth = False` and
`reconstruct(obs) -> Reconstruction`; `DepthMapReconstruction` wraps depth maps you estimate::

    from rgbgrasp_agent.reconstruction import DepthMapReconstruction, register_reconstructor

    class StereoReconstructor:
        uses_ground_truth = False

        def reconstruct(self, obs):
            depth = my_stereo(obs["rgb"][-2], obs["rgb"][-1])    # (H, W) metres, 0 = invalid
            return DepthMapReconstruction({len(obs["rgb"]) - 1: depth},
                                          obs["cam2world_cv"], obs["intrinsic_cv"])

    register_reconstructor("stereo", lambda workspace=None: StereoReconstructor())
"""

from rgbgrasp_agent.reconstruction.base import Reconstruction, Reconstructor
from rgbgrasp_agent.reconstruction.depth import (
    DepthMapReconstruction,
    GroundTruthDepthReconstructor,
    SensorDepthReconstructor,
)
from rgbgrasp_agent.reconstruction.registry import (
    RECONSTRUCTORS,
    available_reconstructors,
    make_reconstructor,
    register_reconstructor,
    unregister_reconstructor,
)
from rgbgrasp_task.point_cloud import PointCloudConfig, clean_point_cloud, fuse_depth_maps

__all__ = [
    "RECONSTRUCTORS",
    "DepthMapReconstruction",
    "GroundTruthDepthReconstructor",
    "PointCloudConfig",
    "Reconstruction",
    "Reconstructor",
    "SensorDepthReconstructor",
    "available_reconstructors",
    "clean_point_cloud",
    "fuse_depth_maps",
    "make_reconstructor",
    "register_reconstructor",
    "unregister_reconstructor",
]
