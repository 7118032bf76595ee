"""NeRF reconstruction (RGBGrasp and its ablations): one NeRF fitted per observation with
`rgbgrasp_agent.nerf.fit` on RGB, poses and intrinsics only, what a real robot has.

The cloud is depth rendered at the observation's own views (rays less opaque than
`min_accumulation` give none), back-projected, and cleaned like every other method's
(`rgbgrasp_task.point_cloud.clean_point_cloud`). Presets that use the depth rank
loss need a monocular depth prior: a callable `rgb (H, W, 3) uint8 -> (H, W) relative depth`, or
the one `rgbgrasp_agent.depth_prior` ships.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, ClassVar, Literal

import numpy as np

from rgbgrasp_agent.reconstruction.base import check_views
from rgbgrasp_agent.reconstruction.fit_cache import FitCache, fit_key
from rgbgrasp_agent.reconstruction.view_check import view_problem
from rgbgrasp_task.frames import backproject
from rgbgrasp_task.options import replace_nested
from rgbgrasp_task.point_cloud import PointCloudConfig, clean_point_cloud
from rgbgrasp_task.workspace import Workspace, WorkspaceLike


def shipped_prior_path() -> Any:
    """Path of the depth prior's shipped weights, or None while none are shipped."""
    from rgbgrasp_agent.depth_prior.interface import DEFAULT_WEIGHTS, weights_dir

    path = weights_dir() / DEFAULT_WEIGHTS
    return path if path.is_file() else None


def load_shipped_prior(device: str = "cpu") -> Callable[[np.ndarray], np.ndarray]:
    """The built-in depth prior, or a RuntimeError that says why there is none."""
    path = shipped_prior_path()
    if path is None:
        from rgbgrasp_agent.depth_prior.interface import DEFAULT_WEIGHTS, weights_dir

        raise RuntimeError(
            "the depth rank loss needs a monocular depth prior, and rgbgrasp_agent.depth_prior "
            f"ships no weights yet ({weights_dir() / DEFAULT_WEIGHTS} is missing; train them with "
            "`python -m rgbgrasp_agent.depth_prior.train`). Pass prior=<callable rgb -> relative "
            "depth>, or use the 'rgbgrasp-no-rank' preset"
        )
    from rgbgrasp_agent.depth_prior import load_depth_prior

    return load_depth_prior(path, device=device)


@dataclass
class NerfReconstruction:
    """A fitted NeRF and the views it was fitted on."""

    model: Any
    """The `rgbgrasp_agent.nerf.NerfModel`."""
    cam2world_cv: np.ndarray
    """(V, 4, 4) OpenCV camera-to-world poses of the training views, metres."""
    intrinsic_cv: np.ndarray
    """(3, 3) pinhole intrinsics, pixels."""
    height: int
    """Image height, pixels."""
    width: int
    """Image width, pixels."""
    cloud_stride: int = 4
    """Render every `cloud_stride`-th pixel of each view for the point cloud."""
    min_accumulation: float = 0.7
    """Rays less opaque than this give no point (floaters and empty space)."""
    config: PointCloudConfig = field(default_factory=PointCloudConfig)
    """Voxel, outlier and cap settings of the cloud."""
    depth_estimate: Literal["expected", "median", "first-opaque"] = "median"
    """Which depth of each ray's weights the cloud and `depth_maps` are made of
    (`NerfModel.render_depth`)."""
    reused: bool = False
    """Whether the fit was loaded from a `FitCache` instead of trained (its time then is not
    a reconstruction time)."""
    _renders: dict[int, list[dict[str, np.ndarray]]] = field(
        default_factory=dict, init=False, repr=False
    )

    @property
    def image_size(self) -> tuple[int, int]:
        """(H, W) of the training views, pixels."""
        return self.height, self.width

    def cloud_renders(self) -> list[dict[str, np.ndarray]]:
        """`NerfModel.render_image` of every training view at `cloud_stride` (pixels
        (stride * i, stride * j)), rendered once for the cloud and for studies of the depth
        each readout gives (`benchmarks.studies.nerf_depth_by_material`): per view a dict of
        (h, w) maps, `nerf.model.DEPTH_KEYS` depths (z, metres) and `accumulation`."""
        stride = self.cloud_stride
        if stride not in self._renders:
            self._renders[stride] = [
                self.model.render_image(pose, self.intrinsic_cv, self.height, self.width, stride)
                for pose in self.cam2world_cv
            ]
        return self._renders[stride]

    def cloud_depth(self, render: dict[str, np.ndarray], pose: np.ndarray) -> np.ndarray:
        """The cloud's z-depth (h, w) float32 of one view's render (`cloud_renders`) seen from
        `pose` (its cam2world_cv): the `depth_estimate`, 0 where the ray is less opaque than
        `min_accumulation` and so gives no point."""
        from rgbgrasp_agent.nerf.model import DEPTH_KEYS

        depth = render[DEPTH_KEYS[self.depth_estimate]]
        keep = render["accumulation"] >= self.min_accumulation
        return np.where(keep, depth, 0.0).astype(np.float32)

    def surface_points(self) -> np.ndarray:
        """(N, 3) world points of the depth rendered at every `cloud_stride`-th pixel of the
        training views, rays less opaque than `min_accumulation` left out; not cleaned."""
        points = [
            backproject(self.cloud_depth(render, pose), pose, self.intrinsic_cv, self.cloud_stride)
            for pose, render in zip(self.cam2world_cv, self.cloud_renders(), strict=True)
        ]
        return np.concatenate(points) if points else np.zeros((0, 3))

    def point_cloud(self, workspace: WorkspaceLike) -> np.ndarray:
        cloud = clean_point_cloud(self.surface_points(), workspace, self.config)
        # Rounded to float32 as the clouds of the logged benchmark rounds were, so that the
        # same NeRF gives the same grasps as it did there.
        return cloud.astype(np.float32).astype(np.float64)

    def readout(self, depth_estimate: str) -> NerfReconstruction:
        """This fit read with another depth per ray (`depth_estimate`). It shares this one's
        renders, so a second reading costs no rendering."""
        other = replace(self, depth_estimate=depth_estimate)
        other._renders = self._renders
        return other

    def depth_maps(self, stride: int = 1) -> dict[int, np.ndarray]:
        return {
            i: self.model.render_depth(
                pose,
                self.intrinsic_cv,
                self.height,
                self.width,
                stride,
                estimate=self.depth_estimate,
            )
            for i, pose in enumerate(self.cam2world_cv)
        }


READOUT_OPTIONS = ("cloud_stride", "config_cloud", "depth_estimate", "fit_cache")
"""`NerfReconstructor` arguments that change what is made of a fit (its cloud, its depth) or
where it is kept, not the fit: reconstructors that differ only in them load each other's fits
from a shared `fit_cache`. Every other argument shapes the fit."""


@dataclass
class NoReconstruction:
    """What a reconstructor returns when the observation cannot be reconstructed: no depth, no
    points, and the reason (`failure_reason`), which the agent reports as its "no grasp"."""

    cam2world_cv: np.ndarray
    """(V, 4, 4) OpenCV camera-to-world poses of the views, metres."""
    intrinsic_cv: np.ndarray
    """(3, 3) intrinsics, pixels."""
    image_size: tuple[int, int]
    """(H, W) of the views, pixels."""
    failure_reason: str
    """Why there is no reconstruction (e.g. "featureless_views")."""

    def point_cloud(self, workspace: WorkspaceLike) -> np.ndarray:
        return np.zeros((0, 3))

    def depth_maps(self, stride: int = 1) -> dict[int, np.ndarray]:
        h, w = self.image_size
        shape = (-(-h // stride), -(-w // stride))
        return {i: np.zeros(shape, np.float32) for i in range(len(self.cam2world_cv))}


class NerfReconstructor:
    """Fits a NeRF per observation (`rgbgrasp_agent.nerf.fit`), from scratch as the paper does.

    Args:
        config: a `rgbgrasp_agent.nerf.NerfConfig` or a preset name: "rgbgrasp" (proposal
            sampler + depth rank loss), "rgbgrasp-no-rank", "instant-ngp".
        workspace: the tabletop workspace (`.lower`/`.upper` or a pair); the NeRF's box is
            built around it.
        prior: monocular depth prior for the rank loss; None loads the shipped one when the
            preset needs it (RuntimeError saying why if there is none).
        steps: training steps per observation (None: the preset's).
        cloud_stride: pixel stride of the depth rendered for the point cloud.
        config_cloud: voxel, outlier and cap settings of the cloud.
        depth_estimate: the depth of each ray, "expected" or "median" (of its weights), or
            "first-opaque" (where it first becomes `nerf.model.FIRST_OPAQUE_LEVEL` opaque). The
            median is the default: expected depths at silhouettes lie in the air between an
            object and the table (a skirt that widens every object), and grasps placed on the
            skirt close on nothing.
        fit_cache: a directory of fitted models (`fit_cache.FitCache`): a fit it holds for
            the same views, config, steps and prior is loaded instead of trained, and each fit
            trained is stored there. For studies that change only what is made of a fit.
        **config_overrides: fields of the `NerfConfig` by dotted key (`trainer.steps=200`,
            `loss.rank_weight=0.05`), applied to the preset.
    """

    uses_ground_truth = False
    record_excludes = ("fit_cache",)
    """Where fits are kept is no part of what a decision is made of
    (`rgbgrasp_task.config_record`)."""
    settings_removed: ClassVar[dict[str, Any]] = {
        "warm_start_steps": None,
        "obstacle_gap_m": None,
        "front_over_table_m": None,
        "front_min_region_px": 1,
        "consensus_seeds": (),
        "agreement_readouts": (),
    }
    """Options removed from the library after commit 96f0e41, at the value the code now always
    behaves as (`rgbgrasp_task.config_record`): a run recorded with them there is no different;
    `benchmarks/studies/README.md` says where each went."""

    def __init__(
        self,
        config: Any = "rgbgrasp",
        workspace: WorkspaceLike | None = None,
        prior: Callable[[np.ndarray], np.ndarray] | None = None,
        steps: int | None = None,
        cloud_stride: int = 4,
        config_cloud: PointCloudConfig | None = None,
        depth_estimate: Literal["expected", "median", "first-opaque"] = "median",
        fit_cache: str | Path | None = None,
        **config_overrides: Any,
    ) -> None:
        from rgbgrasp_agent.nerf import preset
        from rgbgrasp_agent.nerf.kernels import warm_kernels
        from rgbgrasp_agent.nerf.model import DEPTH_ESTIMATES

        if workspace is None:
            raise ValueError("NerfReconstructor needs the workspace its NeRF box is built around")
        removed = sorted(set(config_overrides) & set(self.settings_removed))
        if removed:
            raise TypeError(
                f"unknown option {', '.join(removed)} of NerfReconstructor: removed from the "
                "library after commit 96f0e41 (benchmarks/studies/README.md)"
            )
        if depth_estimate not in DEPTH_ESTIMATES:  # now, not after the training
            raise ValueError(
                f"depth_estimate must be one of {DEPTH_ESTIMATES}, got {depth_estimate!r}"
            )
        warm_kernels()  # a first build is no part of the first decision's reconstruct_s
        nerf_config = preset(config) if isinstance(config, str) else config
        # Dotted keys reach nested settings: NerfReconstructor(..., **{"trainer.steps": 200}).
        self.nerf_config = replace_nested(nerf_config, config_overrides)
        self.bounds = Workspace.coerce(workspace)
        if self.nerf_config.loss.rank_weight > 0 and prior is None:
            prior = load_shipped_prior()
        self.prior = prior
        self.steps = steps
        self.cloud_stride = cloud_stride
        self.config_cloud = config_cloud or PointCloudConfig()
        self.depth_estimate = depth_estimate
        self.fit_cache = None if fit_cache is None else FitCache(fit_cache)

    def reconstruct(self, obs: Mapping[str, np.ndarray]) -> NerfReconstruction | NoReconstruction:
        from rgbgrasp_agent.nerf import Views, fit

        poses, k, h, w = check_views(obs)
        rgb = np.asarray(obs["rgb"])
        if (problem := view_problem(rgb)) is not None:
            # A NeRF fitted to views without texture explains nothing: it puts density anywhere
            # (phantom surfaces that a detector then grasps on), so it is not trained at all.
            return NoReconstruction(poses.copy(), k.copy(), (h, w), problem)

        def train() -> Any:
            return fit(
                Views(rgb, poses, k),
                self.prior,
                self.nerf_config,
                workspace=self.bounds,
                steps=self.steps,
            )

        if self.fit_cache is None:
            model, reused = train(), False
        else:
            key = fit_key(rgb, poses, k, (self.nerf_config, self.bounds), self.steps, self.prior)
            model, reused = self.fit_cache.fit(key, train)
        return self.reconstruction(model, poses, k, (h, w), reused)

    def reconstruction(
        self,
        model: Any,
        cam2world_cv: np.ndarray,
        intrinsic_cv: np.ndarray,
        image_size: tuple[int, int],
        reused: bool = False,
    ) -> NerfReconstruction:
        """The reconstruction this reconstructor makes of `model`, a `NerfModel` fitted on the
        views at `cam2world_cv` (V, 4, 4, metres), `intrinsic_cv` (3, 3, pixels) of
        `image_size` (H, W): read with its cloud stride, cloud settings and depth estimate. A
        plug-in that fits otherwise (one that continues a round's previous fit with
        `nerf.fit(init=...)`) reads its models with it."""
        h, w = image_size
        return NerfReconstruction(
            model,
            np.array(cam2world_cv, dtype=np.float64),
            np.array(intrinsic_cv, dtype=np.float64),
            h,
            w,
            self.cloud_stride,
            config=self.config_cloud,
            depth_estimate=self.depth_estimate,
            reused=reused,
        )
