"""Fields: density and colour from the hash-encoded position, and density-only proposal fields.

A field owns its encoding and small MLPs and works in world coordinates (metres); it maps them to
the normalised box frame itself. Densities are per unit of the normalised frame (one unit = the
box's largest edge), which keeps their values in the range NeRF initialisations assume whatever
the scene's size. MLPs run in float32 on CPUs without native bf16 (where bf16 autocast is far
slower than fp32) and in bf16 where it pays (CUDA).
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass, field
from typing import Literal

import torch
from torch import nn

from .encodings import HashEncoding, HashGridConfig
from .fused_mlp import MlpBackend, check_backend, run_mlp
from .views import Box


class _TruncExp(torch.autograd.Function):
    """exp with its value and gradient capped at exp(15), so large pre-activations cannot blow
    up. The cap matters: an occupancy grid that culls most samples of a ray once drove raw
    densities past 88, exp overflowed to inf, and inf - inf in the transmittance made the
    loss NaN; exp(15) per normalised unit is already opaque over a micrometre."""

    @staticmethod
    def forward(ctx, x: torch.Tensor) -> torch.Tensor:
        ctx.save_for_backward(x)
        return torch.exp(x.clamp(max=15.0))

    @staticmethod
    def backward(ctx, g: torch.Tensor) -> torch.Tensor:
        (x,) = ctx.saved_tensors
        return g * torch.exp(x.clamp(-15.0, 15.0))


def trunc_exp(x: torch.Tensor) -> torch.Tensor:
    return _TruncExp.apply(x)


def spherical_harmonics_deg3(d: torch.Tensor) -> torch.Tensor:
    """Real spherical harmonics up to degree 3 (16 components) of unit directions (N, 3)."""
    x, y, z = d.unbind(-1)
    xx, yy, zz = x * x, y * y, z * z
    return torch.stack(
        [
            torch.full_like(x, 0.28209479),
            -0.48860251 * y,
            0.48860251 * z,
            -0.48860251 * x,
            1.09254843 * x * y,
            -1.09254843 * y * z,
            0.31539157 * (3 * zz - 1),
            -1.09254843 * x * z,
            0.54627421 * (xx - yy),
            -0.59004359 * y * (3 * xx - yy),
            2.89061144 * x * y * z,
            -0.45704580 * y * (5 * zz - 1),
            0.37317633 * z * (5 * zz - 3),
            -0.45704580 * x * (5 * zz - 1),
            1.44530572 * z * (xx - yy),
            -0.59004359 * x * (xx - 3 * yy),
        ],
        dim=-1,
    )


def mlp(in_dim: int, hidden: int, layers: int, out_dim: int) -> nn.Sequential:
    """`layers` hidden ReLU layers of width `hidden`, then a linear output."""
    mods: list[nn.Module] = []
    d = in_dim
    for _ in range(layers):
        mods += [nn.Linear(d, hidden), nn.ReLU(inplace=True)]
        d = hidden
    mods.append(nn.Linear(d, out_dim))
    return nn.Sequential(*mods)


def mlp_autocast(device: torch.device, dtype: str) -> contextlib.AbstractContextManager:
    """The autocast context for the MLPs: bf16 where asked (``auto``: on CUDA only)."""
    use_bf16 = dtype == "bfloat16" or (dtype == "auto" and device.type == "cuda")
    if not use_bf16:
        return contextlib.nullcontext()
    return torch.autocast(device_type=device.type, dtype=torch.bfloat16)


@dataclass(frozen=True)
class FieldConfig:
    """The main (fine) field: density and view-dependent colour."""

    grid: HashGridConfig = field(default_factory=HashGridConfig)
    """Hash grid of the position encoding."""
    hidden_dim: int = 32
    """Width of the density MLP."""
    geo_feat_dim: int = 15
    """Features passed from the density MLP to the colour MLP."""
    color_hidden_dim: int = 32
    """Width of the colour MLP."""
    color_layers: int = 2
    """Hidden layers of the colour MLP."""
    view_dependence: bool = True
    """Feed the view direction (degree-3 spherical harmonics) to the colour MLP."""
    density_bias: float = -4.0
    """Added to the raw density before the exponential. An empty start (-4; nerfacto uses -1):
    a foggy start grows density in front of the surfaces that later steps cannot clear."""
    mlp_dtype: Literal["auto", "float32", "bfloat16"] = "auto"
    """MLP precision; ``auto`` = bf16 on CUDA, float32 on the CPU."""


@dataclass(frozen=True)
class ProposalFieldConfig:
    """A density-only proposal field (small grid, tiny MLP)."""

    grid: HashGridConfig = field(
        default_factory=lambda: HashGridConfig(
            num_levels=5, log2_hashmap_size=15, base_resolution=16, max_resolution=96
        )
    )
    """Hash grid of the proposal field."""
    hidden_dim: int = 16
    """Width of its one hidden layer."""


class NerfField(nn.Module):
    """Density from the encoded position, colour from density features and view direction."""

    mlp_backend: MlpBackend = "torch"  # what a field pickled before the setting existed ran

    def __init__(
        self,
        config: FieldConfig,
        box: Box,
        generator: torch.Generator | None = None,
        mlp_backend: MlpBackend = "auto",
    ):
        super().__init__()
        self.config = config
        self.box = box
        self.mlp_backend = check_backend(mlp_backend)
        self.encoding = HashEncoding(config.grid, generator)
        self.density_mlp = mlp(
            self.encoding.output_dim, config.hidden_dim, 1, 1 + config.geo_feat_dim
        )
        self.color_mlp = mlp(
            config.geo_feat_dim + 16, config.color_hidden_dim, config.color_layers, 3
        )

    def _density_and_features(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        h = self.encoding(self.box.normalize(x))  # (N, L * F)
        with mlp_autocast(x.device, self.config.mlp_dtype):
            out = run_mlp(self.density_mlp, h, self.mlp_backend)
        out = out.float()
        sigma = trunc_exp(out[:, 0] + self.config.density_bias)  # (N,)
        return sigma, out[:, 1:]

    def density(self, x: torch.Tensor) -> torch.Tensor:
        """Density (N,) per normalised unit at world points x (N, 3)."""
        return self._density_and_features(x)[0]

    def encode_directions(self, d: torch.Tensor) -> torch.Tensor:
        """The colour MLP's view input (N, 16) for directions d (N, 3), any length: degree-3
        spherical harmonics of the unit direction, or zeros without view dependence."""
        sh = spherical_harmonics_deg3(torch.nn.functional.normalize(d, dim=-1))
        return sh if self.config.view_dependence else torch.zeros_like(sh)

    def forward(
        self, x: torch.Tensor, d: torch.Tensor | None, encoded_d: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Density (N,) and colour (N, 3) in [0, 1] at world points x (N, 3), directions d.

        `encoded_d` (N, 16), if given, is `encode_directions(d)` computed by the caller (once
        per ray rather than once per sample) and `d` is not read.
        """
        sigma, geo = self._density_and_features(x)
        sh = self.encode_directions(d) if encoded_d is None else encoded_d
        with mlp_autocast(x.device, self.config.mlp_dtype):
            rgb = run_mlp(self.color_mlp, torch.cat([geo, sh], dim=-1), self.mlp_backend)
        return sigma, torch.sigmoid(rgb.float())


class ProposalField(nn.Module):
    """Density-only field that proposes where along a ray the fine samples should go."""

    mlp_backend: MlpBackend = "torch"  # as NerfField's

    def __init__(
        self,
        config: ProposalFieldConfig,
        box: Box,
        generator: torch.Generator | None = None,
        mlp_backend: MlpBackend = "auto",
    ):
        super().__init__()
        self.config = config
        self.box = box
        self.mlp_backend = check_backend(mlp_backend)
        self.encoding = HashEncoding(config.grid, generator)
        self.mlp = mlp(self.encoding.output_dim, config.hidden_dim, 1, 1)

    def density(self, x: torch.Tensor) -> torch.Tensor:
        """Density (N,) per normalised unit at world points x (N, 3)."""
        out = run_mlp(self.mlp, self.encoding(self.box.normalize(x)), self.mlp_backend)
        return trunc_exp(out[:, 0] - 1.0)


@dataclass(frozen=True)
class BackgroundConfig:
    """What a ray shows after it leaves the box without being absorbed."""

    kind: Literal["plane", "constant"] = "plane"
    """``plane``: the table top (``Box.ground_z``) continues outside the box as a learned texture,
    so the table seen beyond the box needs no density inside it (which would otherwise grow
    curtains that occlude other views); ``constant``: one learned colour."""
    resolution: int = 256
    """Texels per edge of the plane texture."""
    half_extent_m: float = 1.0
    """The texture covers the box centre +- this much in x and y (m)."""


class BackgroundModel(nn.Module):
    """Background colour of rays leaving the box: a learned ground-plane texture outside the box's
    footprint, and one learned colour for every other ray (sky, or below the table)."""

    def __init__(self, config: BackgroundConfig, box: Box):
        super().__init__()
        self.config = config
        self.box = box
        self.color = nn.Parameter(torch.zeros(3))  # logit of the constant colour
        r = config.resolution
        self.texture = nn.Parameter(torch.zeros(1, 3, r, r)) if config.kind == "plane" else None

    def _plane_lookup(
        self, origins: torch.Tensor, dirs: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Texture coordinates (R, 2) in [-1, 1] of each ray's table hit, whether the texture is
        used for the ray (R,), and whether the hit lies inside the box's footprint (R,)."""
        down = dirs[:, 2] < -1e-6
        dz = torch.where(down, dirs[:, 2], -torch.ones_like(dirs[:, 2]))
        t = (self.box.ground_z - origins[:, 2]) / dz
        p = origins[:, :2] + dirs[:, :2] * t[:, None]  # (R, 2) on the plane
        lo = torch.as_tensor(self.box.lower[:2], dtype=p.dtype, device=p.device)
        hi = torch.as_tensor(self.box.upper[:2], dtype=p.dtype, device=p.device)
        outside = ((p < lo) | (p > hi)).any(-1)
        uv = (p - 0.5 * (lo + hi)) / self.config.half_extent_m
        on_tex = (uv.abs() <= 1).all(-1)
        return uv.clamp(-1, 1), down & outside & on_tex, down & ~outside

    @torch.no_grad()
    def initialize(self, origins: torch.Tensor, dirs: torch.Tensor, colors: torch.Tensor) -> None:
        """Set the texture to the mean observed colour (R, 3) of the rays hitting each texel, so
        the table beyond the box is explained from the first step (otherwise density grows in
        the box to explain it before the texture is learned, and stays)."""
        eps = 1e-3
        mean = colors.mean(0).clamp(eps, 1 - eps)
        self.color.copy_(torch.logit(mean))
        if self.texture is None or self.box.ground_z is None:
            return
        uv, use, _ = self._plane_lookup(origins, dirs)
        r = self.config.resolution
        ij = ((uv[use] + 1) * 0.5 * r).long().clamp(0, r - 1)  # (M, 2) as (x, y) texel
        flat = ij[:, 1] * r + ij[:, 0]
        sums = torch.zeros(r * r, 3, device=colors.device).index_add_(0, flat, colors[use])
        counts = torch.zeros(r * r, device=colors.device).index_add_(
            0, flat, torch.ones_like(flat, dtype=torch.float32)
        )
        tex = torch.where(counts[:, None] > 0, sums / counts.clamp_min(1)[:, None], mean)
        self.texture.copy_(torch.logit(tex.clamp(eps, 1 - eps)).T.reshape(1, 3, r, r))

    def forward(
        self, origins: torch.Tensor, dirs: torch.Tensor, fill: torch.Tensor | None = None
    ) -> torch.Tensor:
        """Colour (R, 3) in [0, 1] for rays (R, 3).

        `fill` (R, 3), given in training, replaces the colour of rays whose table hit lies inside
        the box's footprint (random colours there force the table inside the box to be opaque,
        instead of faking its texture by transparency over a learned colour).
        """
        const = torch.sigmoid(self.color).expand(origins.shape[0], 3)
        if self.texture is None or self.box.ground_z is None:
            return const if fill is None else fill
        uv, use, inside = self._plane_lookup(origins, dirs)
        tex = torch.nn.functional.grid_sample(
            self.texture, uv.view(1, 1, -1, 2), align_corners=False
        )  # (1, 3, 1, R)
        tex = torch.sigmoid(tex[0, :, 0].T)
        if fill is not None:
            const = torch.where(inside[:, None], fill, const)
        return torch.where(use[:, None], tex, const)
