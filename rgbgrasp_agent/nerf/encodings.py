"""Multi-resolution hash-grid encoding (Instant-NGP) with a fused C++ kernel and PyTorch fallbacks.

Positions in the normalised box frame [0, 1]^3 map to the concatenated trilinear interpolations of
L learned feature tables, one per resolution (geometric from the coarsest to the finest). A level
with at most T vertices is indexed densely, a finer one through the spatial hash with the usual
primes. Three implementations compute the same numbers:

- ``cpp``: the fused CPU kernel in ``hashgrid.cpp``, built once per machine with
  ``torch.utils.cpp_extension.load`` into a cache directory (OpenMP; backward split by level, so
  no atomics; deterministic);
- ``torch``: vectorised PyTorch, used on CUDA and as the fallback (with a warning) where the
  kernel cannot be built;
- :func:`hash_encode_reference`: a per-point Python loop that only the tests use.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Literal

import numpy as np
import torch
from torch import nn

from .kernels import build_kernel

PRIMES = (1, 2654435761, 805459861)
"""The spatial-hash primes of Instant-NGP, one per axis."""

_KERNEL_SOURCE = Path(__file__).with_name("hashgrid.cpp")


@dataclass(frozen=True)
class HashGridConfig:
    """Size of a multi-resolution hash grid."""

    num_levels: int = 12
    """Number of resolution levels L."""
    features_per_level: int = 2
    """Features per level F (the kernel supports 1, 2, 4 and 8)."""
    log2_hashmap_size: int = 17
    """log2 of the table size T per level."""
    base_resolution: int = 16
    """Resolution of the coarsest level (cells per unit of the normalised box)."""
    max_resolution: int = 256
    """Resolution of the finest level; 256 over a 0.34 m box is ~1.3 mm cells."""
    init_scale: float = 1e-4
    """Table entries start uniform in [-init_scale, init_scale]."""
    backend: Literal["auto", "cpp", "torch"] = "auto"
    """``auto``: the C++ kernel on CPU tensors when it builds, else vectorised PyTorch."""

    @property
    def output_dim(self) -> int:
        return self.num_levels * self.features_per_level

    def resolutions(self) -> list[int]:
        """Per-level resolutions, geometric from base to max."""
        if self.num_levels == 1:
            return [self.base_resolution]
        growth = math.exp(
            (math.log(self.max_resolution) - math.log(self.base_resolution)) / (self.num_levels - 1)
        )
        return [
            int(math.floor(self.base_resolution * growth**lvl + 1e-9))
            for lvl in range(self.num_levels)
        ]


@functools.lru_cache(maxsize=1)
def load_kernel() -> ModuleType | None:
    """Build (first call on a machine, ~1 min) or load the C++ kernel; None if it cannot be built.

    Set ``RGBGRASP_NO_CPP=1`` to skip it. A failure warns once and the PyTorch path is used.
    """
    return build_kernel(
        _KERNEL_SOURCE,
        "hash-grid kernel",
        "the pure-PyTorch encoding, which is ~10x slower on the CPU",
    )


class _HashGridFunction(torch.autograd.Function):
    """Autograd wrapper of the C++ kernel: gradients flow to the table only, not to positions."""

    @staticmethod
    def forward(ctx, x: torch.Tensor, table: torch.Tensor, res: torch.Tensor) -> torch.Tensor:
        kernel = load_kernel()
        ctx.save_for_backward(x, res)
        ctx.table_shape = table.shape
        return kernel.forward(x, table, res)

    @staticmethod
    def backward(ctx, grad_out: torch.Tensor):
        x, res = ctx.saved_tensors
        _, t, f = ctx.table_shape
        grad_table = load_kernel().backward(x, grad_out.float().contiguous(), res, t, f)
        return None, grad_table, None


def _corner_indices(
    x: torch.Tensor, resolutions: torch.Tensor, table_size: int
) -> tuple[torch.Tensor, torch.Tensor]:
    """Vertex indices (L, N, 8) and trilinear weights (L, N, 8) of every point at every level."""
    x = x.clamp(0.0, 1.0)
    res = resolutions.to(x.device).view(-1, 1, 1).to(x.dtype)  # (L, 1, 1)
    pos = x.unsqueeze(0) * res  # (L, N, 3)
    base = torch.minimum(torch.floor(pos), res - 1)
    frac = pos - base
    base = base.long()
    offsets = torch.tensor(
        [[(k >> 0) & 1, (k >> 1) & 1, (k >> 2) & 1] for k in range(8)], device=x.device
    )  # (8, 3)
    corners = base.unsqueeze(2) + offsets  # (L, N, 8, 3)
    w = torch.where(offsets.bool(), frac.unsqueeze(2), 1.0 - frac.unsqueeze(2)).prod(-1)
    stride = resolutions.to(x.device).long().view(-1, 1, 1) + 1  # (L, 1, 1)
    dense_idx = corners[..., 0] + corners[..., 1] * stride + corners[..., 2] * stride * stride
    hashed = (
        (corners[..., 0] * PRIMES[0])
        ^ ((corners[..., 1] * PRIMES[1]) & 0xFFFFFFFF)
        ^ ((corners[..., 2] * PRIMES[2]) & 0xFFFFFFFF)
    ) & (table_size - 1)
    dense = (stride**3 <= table_size).view(-1, 1, 1)
    return torch.where(dense, dense_idx, hashed), w


def hash_encode_torch(
    x: torch.Tensor, table: torch.Tensor, resolutions: torch.Tensor
) -> torch.Tensor:
    """Vectorised PyTorch encoding. x: (N, 3) in [0, 1]; table: (L, T, F) -> (N, L * F)."""
    levels, t, f = table.shape
    idx, w = _corner_indices(x, resolutions, t)  # (L, N, 8)
    flat = idx + torch.arange(levels, device=x.device).view(-1, 1, 1) * t
    feats = table.reshape(levels * t, f)[flat.reshape(-1)].view(levels, x.shape[0], 8, f)
    out = (feats * w.unsqueeze(-1).to(table.dtype)).sum(2)  # (L, N, F)
    return out.permute(1, 0, 2).reshape(x.shape[0], levels * f)


def hash_encode_reference(x: np.ndarray, table: np.ndarray, resolutions: list[int]) -> np.ndarray:
    """Slow per-point, per-corner reference in plain Python/NumPy (float64), for the tests."""
    levels, t, f = table.shape
    out = np.zeros((x.shape[0], levels * f))
    for n, p in enumerate(np.clip(x.astype(np.float64), 0.0, 1.0)):
        for lvl, res in enumerate(resolutions):
            pos = p * res
            base = np.minimum(np.floor(pos), res - 1).astype(np.int64)
            frac = pos - base
            dense = (res + 1) ** 3 <= t
            for k in range(8):
                c = [int(base[d]) + ((k >> d) & 1) for d in range(3)]
                if dense:
                    idx = c[0] + c[1] * (res + 1) + c[2] * (res + 1) ** 2
                else:
                    h = 0
                    for d in range(3):
                        h ^= (c[d] * PRIMES[d]) % 2**32
                    idx = h % t
                w = 1.0
                for d in range(3):
                    w *= frac[d] if (k >> d) & 1 else 1.0 - frac[d]
                out[n, lvl * f : (lvl + 1) * f] += w * table[lvl, idx]
    return out


class HashEncoding(nn.Module):
    """Hash-grid encoding module: (N, 3) normalised positions -> (N, L * F) features."""

    def __init__(self, config: HashGridConfig, seed_generator: torch.Generator | None = None):
        super().__init__()
        self.config = config
        t = 2**config.log2_hashmap_size
        table = torch.rand(
            config.num_levels, t, config.features_per_level, generator=seed_generator
        )
        self.table = nn.Parameter((table * 2 - 1) * config.init_scale)  # (L, T, F)
        self.register_buffer(
            "resolutions", torch.tensor(config.resolutions(), dtype=torch.int32), persistent=False
        )

    @property
    def output_dim(self) -> int:
        return self.config.output_dim

    def uses_kernel(self, x: torch.Tensor) -> bool:
        if self.config.backend == "torch" or x.device.type != "cpu":
            return False
        if self.config.features_per_level not in (1, 2, 4, 8):
            return False
        kernel = load_kernel()
        if kernel is None and self.config.backend == "cpp":
            raise RuntimeError("HashGridConfig.backend='cpp' but the C++ kernel could not be built")
        return kernel is not None

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = x.float().contiguous()  # (N, 3)
        if self.uses_kernel(x):
            return _HashGridFunction.apply(x, self.table, self.resolutions)
        return hash_encode_torch(x, self.table, self.resolutions)
