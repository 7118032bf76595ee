"""Configuration of the NeRF reconstruction and its named presets.

Every knob lives in a frozen dataclass with a docstring under each field; a preset is just a
``NerfConfig`` value. ``preset(name, **overrides)`` returns one, with top-level overrides applied
by ``dataclasses.replace`` (nested ones: build the sub-config and pass it).

Presets (the methods the benchmark compares, sized for a 2-core CPU, see benchmarks/*/nerf_*.py):

- ``rgbgrasp``: hash grid + one proposal field + depth rank loss against the monocular prior;
- ``rgbgrasp-no-rank``: the same without the rank loss (the paper's ablation);
- ``instant-ngp``: the same hash grid with uniform samples that an occupancy grid prunes, no
  proposal field, no prior (the paper's Instant-NGP baseline; within 300 steps its grid prunes
  almost nothing, see the preset's comment).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, ClassVar, Literal

from .encodings import HashGridConfig
from .fields import BackgroundConfig, FieldConfig, ProposalFieldConfig
from .fused_mlp import MlpBackend


@dataclass(frozen=True)
class SamplerConfig:
    """How samples are placed along rays."""

    kind: Literal["proposal", "occupancy", "uniform"] = "proposal"
    """``proposal``: proposal network sampler; ``occupancy``: uniform samples pruned by an
    occupancy grid; ``uniform``: plain stratified samples."""
    num_proposal_samples: tuple[int, ...] = (32,)
    """Samples per ray of each proposal stage (one entry per proposal field)."""
    proposal_fields: tuple[ProposalFieldConfig, ...] = (ProposalFieldConfig(),)
    """One config per proposal stage."""
    num_nerf_samples: int = 16
    """Samples per ray for the fine field after the proposal stages: the box is mostly empty and
    the scene's surfaces are few, so few samples lose little (`benchmarks/nerf_speed.py`
    measures the cost per step)."""
    proposal_anneal_steps: int = 100
    """Steps over which the exponent on the proposal weights ramps from 0.2 to 1 (early on the
    proposals are flattened so the fine field sees the whole ray)."""
    num_uniform_samples: int = 96
    """Samples per ray for the ``occupancy`` and ``uniform`` kinds."""
    occupancy_resolution: int = 64
    """Cells per box edge of the occupancy grid."""
    occupancy_alpha_threshold: float = 0.005
    """A cell is empty when a uniform sample in it would have an opacity below this."""
    occupancy_update_every: int = 16
    """Steps between occupancy-grid updates."""
    occupancy_warmup_steps: int = 64
    """Steps before the first occupancy update (until then every cell counts as occupied)."""


@dataclass(frozen=True)
class LossConfig:
    """Loss weights and the depth rank loss's pair sampling."""

    interlevel_weight: float = 1.0
    """Weight of the proposal (interlevel) loss."""
    distortion_weight: float = 0.002
    """Weight of the distortion loss on the fine weights."""
    rank_weight: float = 0.0
    """Weight of the depth rank loss (0 disables it and the prior is never called)."""
    rank_margin_m: float = 0.0
    """Margin epsilon of the rank loss in metres of z-depth. A positive margin also penalises
    correctly ordered pairs closer than it; 0 with the shipped prior."""
    rank_min_prior_gap: float = 0.1
    """Pairs whose normalised prior depths (per view, 2nd-98th percentile mapped to [0, 1])
    differ by less than this are ties and skipped. Only pairs the prior clearly separates are
    kept: there its order is mostly right, and their true gaps are far above the rendered
    depth's sampling noise, which would otherwise break ties at random
    (`benchmarks/results/prior_pair_order.md` measures the prior's order)."""
    rank_start_step: int = 0
    """First step at which the rank loss counts."""
    rank_warmup_steps: int = 50
    """Steps of the linear ramp of the rank weight from 0 to rank_weight after the start."""
    rank_patches: int = 32
    """Local patches per batch from which rank pairs are drawn."""
    rank_pixels_per_patch: int = 16
    """Pixels per patch (paired up at random: half as many pairs)."""
    rank_patch_fraction: float = 0.15
    """Patch edge as a fraction of the image height (local pairs, as in SparseNeRF; 0.15 of a
    240-pixel image is 36 pixels, wide enough to pair an object's top with the table beside
    it)."""


@dataclass(frozen=True)
class TrainerConfig:
    """Optimisation."""

    settings_removed: ClassVar[dict[str, Any]] = {
        "change_focus_fraction": 0.0,
        "change_threshold": 0.15,
        "change_stride": 4,
        "off_table_focus_fraction": 0.0,
        "off_table_color_threshold": 0.02,
    }
    """Settings removed from the library after commit 96f0e41, at the value the code now always
    behaves as (`rgbgrasp_task.config_record`): a run recorded with them there is no different.
    `benchmarks/studies/README.md` says where each went."""

    steps: int = 300
    """Steps of one ``fit`` (an online trainer takes as many as asked between views)."""
    rays_per_batch: int = 2048
    """Rays per step (including the rank loss's patch pixels)."""
    lr: float = 3e-2
    """Initial Adam learning rate (grids and MLPs); 3e-2 converged faster than nerfacto's 1e-2
    in the few hundred steps a CPU affords."""
    lr_final: float = 3e-3
    """Learning rate reached after ``lr_decay_steps`` (exponential decay)."""
    lr_decay_steps: int = 400
    """Steps of the exponential decay; constant at lr_final after."""
    seed: int = 0
    """Seed of initialisation and ray sampling: same seed and views give the same model."""
    time_budget_s: float | None = None
    """Stop ``fit`` after this many seconds of training (None: run all steps)."""
    patience: int | None = None
    """Stop when the smoothed photometric loss has not improved by 1% for this many steps."""
    device: str = "auto"
    """``auto``: CUDA when present, else CPU."""
    num_threads: int | None = None
    """torch threads during training (None: leave torch's setting)."""


@dataclass(frozen=True)
class NerfConfig:
    """Everything a reconstruction needs besides the views, the box and the prior."""

    settings_before_they_existed: ClassVar[dict[str, Any]] = {"mlp_backend": "torch"}
    """What the code did before these settings existed, where their default does otherwise: a
    run recorded before (`rgbgrasp_task.config_record`) is not resumed with the new default."""

    name: str = "rgbgrasp"
    """Preset name (for logs and result rows)."""
    field: FieldConfig = dataclasses.field(default_factory=FieldConfig)
    """The fine field."""
    sampler: SamplerConfig = dataclasses.field(default_factory=SamplerConfig)
    """Sample placement."""
    loss: LossConfig = dataclasses.field(default_factory=LossConfig)
    """Loss weights."""
    trainer: TrainerConfig = dataclasses.field(default_factory=TrainerConfig)
    """Optimisation."""
    background: BackgroundConfig = dataclasses.field(default_factory=BackgroundConfig)
    """What rays show after leaving the box."""
    box_margin_m: float = 0.03
    """The NeRF box extends the workspace by this much sideways and above."""
    box_below_m: float = 0.02
    """... and by this much below the table top."""
    mlp_backend: MlpBackend = "auto"
    """How the fields' MLPs run: ``auto`` through the fused CPU kernel (`fused_mlp`, 0.6-0.7x
    the MLPs' time; PyTorch on CUDA or where the kernel cannot be built), ``cpp`` the kernel or
    an error, ``torch`` PyTorch's layers. The kernel computes the same function in another
    summation order, so a fit differs from a ``torch`` one in its last bits at first (as a fit
    on another CPU does) and then as much as two fits do; fits before 2026-12-22 were
    ``torch``."""
    solid_table_density: float = 0.0
    """If > 0, everything below the table top (``Box.ground_z``) gets this density (per
    normalised unit) on top of the learned one: the known tabletop as a backstop, so that rays
    need no learned density to become opaque and the field only adds the objects. The presets
    set 1000 (all three alike); `benchmarks/reconstruction/nerf_reconstruction.py` measures it
    on the env."""


def _presets() -> dict[str, NerfConfig]:
    rgbgrasp = NerfConfig(
        name="rgbgrasp",
        field=FieldConfig(
            grid=HashGridConfig(
                num_levels=12, log2_hashmap_size=17, base_resolution=16, max_resolution=256
            )
        ),
        sampler=SamplerConfig(kind="proposal"),
        # Rank settings chosen by the depth RMSE over workspace pixels with the shipped prior
        # (`benchmarks/nerf_reconstruction.py`; `benchmarks/results/depth_prior.md`).
        loss=LossConfig(rank_weight=0.05),
        solid_table_density=1000.0,
    )
    no_rank = dataclasses.replace(
        rgbgrasp, name="rgbgrasp-no-rank", loss=dataclasses.replace(rgbgrasp.loss, rank_weight=0.0)
    )
    ingp = dataclasses.replace(
        rgbgrasp,
        name="instant-ngp",
        # The grid culls from step 128 at opacity 0.001: culling earlier or harder removed
        # surfaces the field had not yet made dense. At this threshold the grid culls almost
        # nothing within 300 steps, so this baseline costs what dense uniform sampling costs
        # (`benchmarks/results/nerf_speed.md`): three hundred steps are too few for the grid to
        # separate empty space from surfaces.
        sampler=SamplerConfig(
            kind="occupancy",
            proposal_fields=(),
            num_proposal_samples=(),
            occupancy_warmup_steps=128,
            occupancy_alpha_threshold=0.001,
        ),
        loss=LossConfig(rank_weight=0.0, interlevel_weight=0.0, distortion_weight=0.0),
    )
    return {c.name: c for c in (rgbgrasp, no_rank, ingp)}


PRESETS: dict[str, NerfConfig] = _presets()
"""The named presets; ``preset(name)`` returns a copy with overrides."""


def preset(name: str, **overrides) -> NerfConfig:
    """The named preset with top-level fields replaced, e.g. ``preset("rgbgrasp", trainer=...)``."""
    if name not in PRESETS:
        raise KeyError(f"unknown NeRF preset {name!r}; choose from {sorted(PRESETS)}")
    return dataclasses.replace(PRESETS[name], **overrides)
