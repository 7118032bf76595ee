"""NeRF reconstruction of a tabletop clutter scene from wrist-camera RGB views (RGBGrasp).

Roles by module: ``encodings`` (hash grid, C++ kernel) -> ``fields`` (their MLPs through
``fused_mlp``'s C++ kernel) -> ``samplers`` / ``renderers`` / ``losses`` -> ``model`` -> ``trainer``
(``fit``, ``NerfTrainer``), with configs and presets in ``config`` and the kernels' one-time build
in ``kernels``. Point clouds and depth metrics are torch-free and shared by every method:
``rgbgrasp_task.point_cloud`` and ``rgbgrasp_task.depth_metrics``.

    from rgbgrasp_agent.nerf import Views, fit
    model = fit(Views(rgb, cam2world_cv, intrinsic_cv), prior, "rgbgrasp", workspace=workspace)
    depth = model.render_depth(cam2world_cv[0], intrinsic_cv, H, W)      # (H, W) z-depth, m
    # the agent's cloud: rgbgrasp_agent.reconstruction.NerfReconstruction(...).point_cloud(ws)

Depths are each ray's expected z-depth unless ``estimate="median"`` (``render_depth``) asks for
the median, which does not smear object silhouettes towards the table; the agent's clouds use
the median (``rgbgrasp_agent.reconstruction.NerfReconstruction``).
"""

from .config import PRESETS, LossConfig, NerfConfig, SamplerConfig, TrainerConfig, preset
from .encodings import HashEncoding, HashGridConfig, load_kernel
from .fields import FieldConfig, ProposalFieldConfig
from .kernels import warm_kernels
from .model import NerfModel
from .trainer import DepthPrior, NerfTrainer, fit
from .views import Box, Views

__all__ = [
    "PRESETS",
    "Box",
    "DepthPrior",
    "FieldConfig",
    "HashEncoding",
    "HashGridConfig",
    "LossConfig",
    "NerfConfig",
    "NerfModel",
    "NerfTrainer",
    "ProposalFieldConfig",
    "SamplerConfig",
    "TrainerConfig",
    "Views",
    "fit",
    "load_kernel",
    "preset",
    "warm_kernels",
]
