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
from typing import Any, Literal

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
    depth_estimate: Literal["expected", "median", "first-opaque", "median-or-front"] = "median"
    """Which depth of each ray's weights the cloud and `depth_maps` are made of
    (`NerfModel.render_depth`)."""
    obstacle_gap_m: float | None = None
    """None: `obstacle_points` is empty. Otherwise, at the cloud's pixels, a ray that became
    `FIRST_OPAQUE_LEVEL` opaque more than this in front of the cloud's depth there (or that
    gave the cloud no point at all) marks material where it first did: a reflection's or a
    pane's front surface, an object's edge in front of the table behind it."""
    front_over_table_m: float | None = None
    """None: off. Otherwise a ray whose depth (`depth_estimate`) lies within this height of the
    table top (`Box.ground_z`), but that became `FIRST_OPAQUE_LEVEL` opaque more than
    `FRONT_MIN_GAP_M` in front of it, reports that front (`front_over_table`): glass or a
    bowl's floor over the table, which the median sees through. Rays that end on an object
    keep their depth, so diffuse objects' edges do not grow."""
    front_min_region_px: int = 1
    """With `front_over_table_m`, the front is read only in regions of at least this many
    such rays (8-connected, in the strided map of one view): glass shows as a patch, a lone
    ray's front is as likely a floater over the bare table. 1 reads every one."""
    reused: bool = False
    """Whether the fit was loaded from a `FitCache` instead of trained (its time then is not
    a reconstruction time); with `other_fits`, whether all of them were."""
    other_fits: tuple[NerfReconstruction, ...] = ()
    """Fits of the same views with other trainer seeds (`NerfReconstructor(consensus_seeds=
    ...)`): their clouds are obstacle points of this one, so the hand clears every surface any
    fit shows and grasps only what this one shows."""
    agreement_readouts: tuple[str, ...] = ()
    """Other depths per ray (`nerf.model.DEPTH_ESTIMATES`) whose clouds a detector may ask to
    agree with this one's (`alternative_clouds`, `grasping.agreement.AgreeingDetector`)."""
    _renders: dict[int, list[dict[str, np.ndarray]]] = field(
        default_factory=dict, init=False, repr=False
    )

    @property
    def image_size(self) -> tuple[int, int]:
        """(H, W) of the training views, pixels."""
        return self.height, self.width

    def cloud_renders(self) -> list[dict[str, np.ndarray]]:
        """`NerfModel.render_image` of every training view at `cloud_stride` (pixels
        (stride * i, stride * j)), rendered once for the cloud, the obstacle points and studies
        of the depth each readout gives (`benchmarks.studies.nerf_depth_by_material`): per
        view a dict of (h, w) maps, `nerf.model.DEPTH_KEYS` depths (z, metres) and
        `accumulation`."""
        stride = self.cloud_stride
        if stride not in self._renders:
            self._renders[stride] = [
                self.model.render_image(pose, self.intrinsic_cv, self.height, self.width, stride)
                for pose in self.cam2world_cv
            ]
        return self._renders[stride]

    def _read_depth(
        self, render: dict[str, np.ndarray], pose: np.ndarray, stride: int, min_accumulation: float
    ) -> np.ndarray:
        """Z-depth (h, w) float32 of one view's render at `stride`: the `depth_estimate`, the
        front over the table where `front_over_table_m` asks for it, 0 where the ray is less
        opaque than `min_accumulation`."""
        from rgbgrasp_agent.nerf.model import DEPTH_KEYS

        depth = render[DEPTH_KEYS[self.depth_estimate]]
        ground_z = self.model.box.ground_z
        if self.front_over_table_m is not None and ground_z is not None:
            depth = front_over_table(
                depth,
                render["first_opaque_depth"],
                render["accumulation"],
                pose,
                self.intrinsic_cv,
                stride,
                ground_z + self.front_over_table_m,
                self.front_min_region_px,
            )
        return np.where(render["accumulation"] >= min_accumulation, depth, 0.0).astype(np.float32)

    def cloud_depth(self, render: dict[str, np.ndarray], pose: np.ndarray) -> np.ndarray:
        """The cloud's z-depth (h, w) float32 of one view's render (`cloud_renders`) seen from
        `pose` (its cam2world_cv), 0 where it gives no point."""
        return self._read_depth(render, pose, self.cloud_stride, self.min_accumulation)

    def surface_points(self) -> np.ndarray:
        """(N, 3) world points of the depth rendered at every `cloud_stride`-th pixel of the
        training views, rays less opaque than `min_accumulation` left out; not cleaned."""
        points = [
            backproject(self.cloud_depth(render, pose), pose, self.intrinsic_cv, self.cloud_stride)
            for pose, render in zip(self.cam2world_cv, self.cloud_renders(), strict=True)
        ]
        return np.concatenate(points) if points else np.zeros((0, 3))

    def obstacle_points(self, workspace: WorkspaceLike) -> np.ndarray:
        """(K, 3) world points, metres, of material that may lie in front of the cloud's
        surfaces (see `obstacle_gap_m`), cleaned like the cloud, and the clouds of the
        `other_fits`; empty when there are neither. A detector keeps the hand clear of them and
        grasps none of them."""
        others = [fit.point_cloud(workspace) for fit in self.other_fits]
        return np.concatenate([self._front_points(workspace), *others])

    def _front_points(self, workspace: WorkspaceLike) -> np.ndarray:
        """The obstacle points of this fit's own rays (`obstacle_gap_m`), cleaned."""
        from rgbgrasp_agent.nerf.model import FIRST_OPAQUE_LEVEL

        if self.obstacle_gap_m is None:
            return np.zeros((0, 3))
        points = []
        for pose, render in zip(self.cam2world_cv, self.cloud_renders(), strict=True):
            surface = self.cloud_depth(render, pose)
            front = render["first_opaque_depth"]
            nearer = (render["accumulation"] >= FIRST_OPAQUE_LEVEL) & (
                (surface == 0.0) | (front < surface - self.obstacle_gap_m)
            )
            depth = np.where(nearer, front, 0.0).astype(np.float32)
            points.append(backproject(depth, pose, self.intrinsic_cv, self.cloud_stride))
        raw = np.concatenate(points) if points else np.zeros((0, 3))
        return clean_point_cloud(raw, workspace, self.config)

    def density_per_m(self, points: np.ndarray) -> np.ndarray:
        """(N,) optical density per metre of this fit at (N, 3) world points, metres
        (`NerfModel.density_per_m`): what a detector checks the hand's sweep against
        (`SceneEstimate.density`)."""
        return self.model.density_per_m(points)

    def point_cloud(self, workspace: WorkspaceLike) -> np.ndarray:
        cloud = clean_point_cloud(self.surface_points(), workspace, self.config)
        # Rounded to float32 as the clouds of the logged benchmark rounds were, so that the
        # same NeRF gives the same grasps as it did there.
        return cloud.astype(np.float32).astype(np.float64)

    def readout(self, depth_estimate: str) -> NerfReconstruction:
        """This fit read with another depth per ray (`depth_estimate`) and nothing else: no
        front over the table, obstacle points or other fits. It shares this one's renders, so
        a second reading costs no rendering."""
        other = replace(
            self,
            depth_estimate=depth_estimate,
            front_over_table_m=None,
            obstacle_gap_m=None,
            other_fits=(),
            agreement_readouts=(),
        )
        other._renders = self._renders
        return other

    def alternative_clouds(self, workspace: WorkspaceLike) -> dict[str, Callable[[], np.ndarray]]:
        """`{readout: () -> (N, 3) cleaned world cloud, metres}` of the `agreement_readouts`,
        each built when called (`SceneEstimate(alternatives=...)`)."""
        return {
            name: lambda name=name: self.readout(name).point_cloud(workspace)
            for name in self.agreement_readouts
        }

    def depth_maps(self, stride: int = 1) -> dict[int, np.ndarray]:
        if self.front_over_table_m is not None:
            from rgbgrasp_agent.nerf.model import DEPTH_MIN_ACCUMULATION

            # the opacity floor of `NerfModel.render_depth`, so the rule alone differs
            return {
                i: self._read_depth(
                    self.model.render_image(
                        pose, self.intrinsic_cv, self.height, self.width, stride
                    ),
                    pose,
                    stride,
                    DEPTH_MIN_ACCUMULATION,
                )
                for i, pose in enumerate(self.cam2world_cv)
            }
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


def front_over_table(
    depth: np.ndarray,
    front: np.ndarray,
    accumulation: np.ndarray,
    cam2world_cv: np.ndarray,
    intrinsic_cv: np.ndarray,
    stride: int,
    below_z: float,
    min_region_px: int = 1,
) -> np.ndarray:
    """Z-depth (h, w) of one view: `front` (the first `FIRST_OPAQUE_LEVEL` crossing) where
    `depth` puts the ray's point lower than `below_z` (world z, metres) while the ray crossed
    that opacity more than `FRONT_MIN_GAP_M` in front of it, in 8-connected regions of at least
    `min_region_px` such rays; `depth` elsewhere. Maps in metres at pixels (stride * i,
    stride * j) of the OpenCV camera `cam2world_cv`, `intrinsic_cv`."""
    from rgbgrasp_agent.nerf.model import FIRST_OPAQUE_LEVEL, FRONT_MIN_GAP_M

    h, w = depth.shape
    v, u = np.mgrid[0:h, 0:w].astype(np.float64) * stride
    k, pose = np.asarray(intrinsic_cv), np.asarray(cam2world_cv)
    # world z of the point at z-depth d on each pixel's ray: pose_z + d * rise
    rise = pose[2, 0] * (u - k[0, 2]) / k[0, 0] + pose[2, 1] * (v - k[1, 2]) / k[1, 1] + pose[2, 2]
    low = pose[2, 3] + depth * rise < below_z
    crossed = (accumulation >= FIRST_OPAQUE_LEVEL) & (front > 0)
    use_front = low & crossed & (front < depth - FRONT_MIN_GAP_M)
    if min_region_px > 1 and use_front.any():
        from scipy import ndimage

        regions, _ = ndimage.label(use_front, structure=np.ones((3, 3), bool))
        sizes = np.bincount(regions.ravel())
        use_front &= sizes[regions] >= min_region_px
    return np.where(use_front, front, depth).astype(np.float32)


READOUT_OPTIONS = (
    "cloud_stride",
    "config_cloud",
    "depth_estimate",
    "obstacle_gap_m",
    "consensus_seeds",
    "front_over_table_m",
    "front_min_region_px",
    "agreement_readouts",
    "fit_cache",
)
"""`NerfReconstructor` arguments that change what is made of a fit (its cloud, its depth, its
obstacle points) or where it is kept, not the fit: reconstructors that differ only in them
load each other's fits from a shared `fit_cache`. Every other argument shapes the fit."""


MIN_VIEW_CONTRAST = 8.0
"""A view whose luminance spans fewer grey levels than this (0-255, between its 1st and 99th
percentile) is featureless: a black frame, a lens cap, a blank wall."""


def featureless_views(rgb: np.ndarray, min_contrast: float = MIN_VIEW_CONTRAST) -> bool:
    """Whether every view of `rgb` (V, H, W, 3) uint8 is featureless (see `MIN_VIEW_CONTRAST`):
    then no photometric loss can place a surface."""
    luminance = np.asarray(rgb, dtype=np.float32).mean(axis=-1).reshape(len(rgb), -1)
    low, high = np.percentile(luminance, [1.0, 99.0], axis=1)
    return bool(np.all(high - low < min_contrast))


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
    """Fits a NeRF per observation (`rgbgrasp_agent.nerf.fit`).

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
            "first-opaque" (where it first becomes `nerf.model.FIRST_OPAQUE_LEVEL` opaque), or
            "median-or-front" (the median, unless a sharp front lies well before it:
            `nerf.renderers.render_median_or_front_depth`). The
            median is the default: expected depths at silhouettes lie in the air between an
            object and the table (a skirt that widens every object), and grasps placed on the
            skirt close on nothing. Top-3 grasps executed on 10 pile scenes' first
            observations: 25 of 30 succeeded from median clouds, 20 of 30 from expected ones.
        warm_start_steps: None trains every observation from scratch (the paper). An int
            warm-starts each observation after the first of a round from the previous
            reconstruction and trains it this many steps: within a round the scene changes only
            where an object was lifted. Beware: a lifted object can survive 100 steps as a
            ghost that grasps close on (`TrainerConfig.change_focus_fraction` has what was
            tried), which is why the clutter benchmark trains from scratch. `reset()` (called
            by `GraspingAgent.reset` at the start of a round) forgets the previous
            reconstruction; `benchmarks/studies/nerf_warm_start.py` measures it against
            from-scratch.
        obstacle_gap_m: None (the default) gives no obstacle points; a gap in metres makes
            `NerfReconstruction.obstacle_points` mark material where rays became opaque more
            than that in front of the cloud's depth, for the detector's clearance checks only.
        front_over_table_m: None (the default) reads each ray's `depth_estimate`; a height
            in metres reads the ray's first opaque crossing instead where that estimate lies
            within this height of the table top and the crossing well in front of it
            (`NerfReconstruction.front_over_table_m`): transparent and specular objects over the
            table, which the median sees through to the table behind.
        front_min_region_px: with `front_over_table_m`, read the front only in 8-connected
            regions of at least this many such rays of a view's strided map (1: all of them).
            At 4, on the decision benchmark's states (`nerf_depth_by_material.md`), it halved
            the fronts read over the bare table and kept half the gain on glass; the decisions
            did not follow (-0.02 over two draws), so it stays off.
        consensus_seeds: trainer seeds of further fits of each observation (none by
            default); their clouds become the reconstruction's obstacle points
            (`NerfReconstruction.other_fits`): a grasp then has to clear every fit's surfaces,
            against how much one fit's grasp depends on that fit. Each seed costs one more fit.
        agreement_readouts: other depths per ray (`nerf.model.DEPTH_ESTIMATES`, none by
            default) whose clouds the scene estimate carries as other readings
            (`SceneEstimate.alternative`), for a detector that keeps the grasps they agree on
            (`make_detector("agreeing")`); they cost a cloud each, no rendering.
        fit_cache: a directory of fitted models (`fit_cache.FitCache`): a fit it holds for
            the same views, config, steps and prior is loaded instead of trained, and each fit
            trained is stored there. For studies that change only what is made of a fit; not
            with `warm_start_steps`.
        **config_overrides: fields of the `NerfConfig` by dotted key (`trainer.steps=200`,
            `loss.rank_weight=0.05`), applied to the preset.
    """

    uses_ground_truth = False
    record_excludes = ("fit_cache",)
    """Where fits are kept is no part of what a decision is made of
    (`rgbgrasp_task.config_record`)."""

    def __init__(
        self,
        config: Any = "rgbgrasp",
        workspace: WorkspaceLike | None = None,
        prior: Callable[[np.ndarray], np.ndarray] | None = None,
        steps: int | None = None,
        cloud_stride: int = 4,
        config_cloud: PointCloudConfig | None = None,
        warm_start_steps: int | None = None,
        depth_estimate: Literal["expected", "median", "first-opaque", "median-or-front"] = "median",
        obstacle_gap_m: float | None = None,
        front_over_table_m: float | None = None,
        front_min_region_px: int = 1,
        consensus_seeds: tuple[int, ...] | list[int] = (),
        agreement_readouts: tuple[str, ...] | list[str] = (),
        fit_cache: str | Path | None = None,
        **config_overrides: Any,
    ) -> None:
        from rgbgrasp_agent.nerf import preset
        from rgbgrasp_agent.nerf.kernels import warm_kernels
        from rgbgrasp_agent.nerf.model import DEPTH_ESTIMATES

        if workspace is None:
            raise ValueError("NerfReconstructor needs the workspace its NeRF box is built around")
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
        if warm_start_steps is not None and warm_start_steps < 1:
            raise ValueError(f"warm_start_steps must be None or >= 1, got {warm_start_steps}")
        self.warm_start_steps = warm_start_steps
        if depth_estimate not in DEPTH_ESTIMATES:  # now, not after the training
            raise ValueError(
                f"depth_estimate must be one of {DEPTH_ESTIMATES}, got {depth_estimate!r}"
            )
        self.depth_estimate = depth_estimate
        if isinstance(agreement_readouts, str):
            agreement_readouts = (agreement_readouts,)
        for name in agreement_readouts:
            if name not in DEPTH_ESTIMATES or name == depth_estimate:
                raise ValueError(
                    f"agreement_readouts must name depths of {DEPTH_ESTIMATES} other than "
                    f"depth_estimate {depth_estimate!r}, got {list(agreement_readouts)}"
                )
        if len(set(agreement_readouts)) < len(agreement_readouts):
            raise ValueError(f"agreement_readouts repeats a name: {list(agreement_readouts)}")
        self.agreement_readouts = tuple(agreement_readouts)
        if obstacle_gap_m is not None and not obstacle_gap_m >= 0.0:
            raise ValueError(f"obstacle_gap_m must be None or >= 0 metres, got {obstacle_gap_m}")
        self.obstacle_gap_m = obstacle_gap_m
        if front_over_table_m is not None and not front_over_table_m >= 0.0:
            raise ValueError(
                f"front_over_table_m must be None or >= 0 metres, got {front_over_table_m}"
            )
        self.front_over_table_m = front_over_table_m
        if not (isinstance(front_min_region_px, int) and front_min_region_px >= 1):
            raise ValueError(f"front_min_region_px must be an int >= 1, got {front_min_region_px}")
        self.front_min_region_px = front_min_region_px
        if fit_cache is not None and warm_start_steps is not None:
            raise ValueError(
                "fit_cache stores fits from scratch; it cannot be combined with warm_start_steps"
            )
        self.fit_cache = None if fit_cache is None else FitCache(fit_cache)
        self.consensus_seeds = tuple(int(seed) for seed in consensus_seeds)
        if self.nerf_config.trainer.seed in self.consensus_seeds or len(
            set(self.consensus_seeds)
        ) < len(self.consensus_seeds):
            raise ValueError(
                f"consensus_seeds {list(consensus_seeds)} must differ from each other and from "
                f"the trainer's seed {self.nerf_config.trainer.seed}"
            )
        if self.consensus_seeds and warm_start_steps is not None:
            raise ValueError("consensus_seeds fits from scratch; not with warm_start_steps")
        self._previous: Any = None

    def reset(self) -> None:
        """Start a new round: the next observation is reconstructed from scratch."""
        self._previous = None

    def continue_from(self, reconstruction: NerfReconstruction) -> None:
        """Warm-start the next observation from `reconstruction` (needs `warm_start_steps`)."""
        if self.warm_start_steps is None:
            raise ValueError("continue_from needs a reconstructor built with warm_start_steps")
        self._previous = reconstruction.model

    def reconstruct(self, obs: Mapping[str, np.ndarray]) -> NerfReconstruction | NoReconstruction:
        from rgbgrasp_agent.nerf import Views, fit

        poses, k, h, w = check_views(obs)
        if (problem := view_problem(np.asarray(obs["rgb"]))) is not None:
            # A NeRF fitted to views without texture explains nothing: it puts density anywhere
            # (phantom surfaces that a detector then grasps on), so it is not trained at all.
            return NoReconstruction(poses.copy(), k.copy(), (h, w), problem)
        warm = self.warm_start_steps is not None and self._previous is not None
        rgb = np.asarray(obs["rgb"])

        def fitted(config: Any) -> tuple[Any, bool]:
            """A model of `config` on these views, and whether the fit cache held it."""

            def train() -> Any:
                return fit(
                    Views(rgb, poses, k),
                    self.prior,
                    config,
                    workspace=self.bounds,
                    steps=self.warm_start_steps if warm else self.steps,
                    init=self._previous if warm else None,
                )

            if self.fit_cache is None:
                return train(), False
            key = fit_key(rgb, poses, k, (config, self.bounds), self.steps, self.prior)
            return self.fit_cache.fit(key, train)

        def reconstruction(model: Any, reused: bool, **extra: Any) -> NerfReconstruction:
            return NerfReconstruction(
                model,
                poses.copy(),
                k.copy(),
                h,
                w,
                self.cloud_stride,
                config=self.config_cloud,
                depth_estimate=self.depth_estimate,
                front_over_table_m=self.front_over_table_m,
                front_min_region_px=self.front_min_region_px,
                reused=reused,
                **extra,
            )

        model, reused = fitted(self.nerf_config)
        if self.warm_start_steps is not None:
            self._previous = model
        others = []
        for seed in self.consensus_seeds:
            other, other_reused = fitted(replace_nested(self.nerf_config, {"trainer.seed": seed}))
            others.append(reconstruction(other, other_reused))
            reused = reused and other_reused
        return reconstruction(
            model,
            reused,
            obstacle_gap_m=self.obstacle_gap_m,
            other_fits=tuple(others),
            agreement_readouts=self.agreement_readouts,
        )
