"""The fields' small MLPs (Linear, ReLU, ..., Linear) through one fused C++ kernel on the CPU.

The MLPs stay ``nn.Sequential`` modules (same parameters, same state dict, the PyTorch path
wherever the kernel does not apply); :func:`run_mlp` sends a call through ``mlp.cpp`` when the
input is a float32 CPU tensor and the backend allows it. The kernel computes the same function in
another summation order, so a fit through it is close to, not bit-equal with, a fit through
PyTorch's layers; its parameter gradients do not depend on the thread count.
"""

from __future__ import annotations

import functools
from pathlib import Path
from types import ModuleType
from typing import Literal, get_args

import torch
from torch import nn

from .kernels import build_kernel

MlpBackend = Literal["auto", "cpp", "torch"]
"""``cpp``: the fused kernel (an error if it cannot be built); ``torch``: PyTorch's layers;
``auto``: the kernel on the CPU where it builds, else PyTorch."""

_SOURCE = Path(__file__).with_name("mlp.cpp")


def check_backend(backend: str) -> MlpBackend:
    """`backend` if it is one of ``auto``, ``cpp``, ``torch``; ValueError naming it otherwise."""
    if backend not in get_args(MlpBackend):
        raise ValueError(f"unknown mlp_backend {backend!r}; choose 'auto', 'cpp' or 'torch'")
    return backend  # type: ignore[return-value]


@functools.lru_cache(maxsize=1)
def load_mlp_kernel() -> ModuleType | None:
    """Build (first call on a machine) or load the fused MLP kernel; None if it cannot be built."""
    return build_kernel(_SOURCE, "fused MLP kernel", "PyTorch's layers")


def linear_layers(mlp: nn.Sequential) -> list[nn.Linear]:
    """The Linear layers of an MLP made of Linear layers with one ReLU between each two (the
    shape `fields.mlp` builds); ValueError for any other layout."""
    mods = list(mlp)
    ok = len(mods) % 2 == 1 and all(
        isinstance(m, nn.Linear) if i % 2 == 0 else isinstance(m, nn.ReLU)
        for i, m in enumerate(mods)
    )
    if not ok:
        raise ValueError(f"not a Linear/ReLU/.../Linear MLP: {mlp}")
    return [m for m in mods if isinstance(m, nn.Linear)]


class _FusedMlpFunction(torch.autograd.Function):
    @staticmethod
    def forward(ctx, x: torch.Tensor, *params: torch.Tensor) -> torch.Tensor:
        weights, biases = list(params[0::2]), list(params[1::2])
        activations = load_mlp_kernel().forward(x, weights, biases)
        ctx.save_for_backward(x, *weights, *activations[:-1])
        ctx.layers = len(weights)
        return activations[-1]

    @staticmethod
    def backward(ctx, grad_out: torch.Tensor):
        saved = ctx.saved_tensors
        x, weights, hidden = saved[0], saved[1 : 1 + ctx.layers], saved[1 + ctx.layers :]
        grads = load_mlp_kernel().backward(
            x, list(hidden), list(weights), grad_out.float().contiguous(), ctx.needs_input_grad[0]
        )
        return (grads[0] if ctx.needs_input_grad[0] else None, *grads[1:])


def uses_kernel(x: torch.Tensor, backend: MlpBackend) -> bool:
    """Whether `run_mlp` takes the fused kernel for input `x` under `backend`."""
    if backend == "torch" or x.device.type != "cpu" or x.dtype != torch.float32:
        return False
    if torch.is_autocast_enabled("cpu"):
        return False  # a bf16 request is PyTorch's to serve
    kernel = load_mlp_kernel()
    if kernel is None and backend == "cpp":
        raise RuntimeError("mlp_backend='cpp' but the fused MLP kernel could not be built")
    return kernel is not None


def run_mlp(mlp: nn.Sequential, x: torch.Tensor, backend: MlpBackend = "auto") -> torch.Tensor:
    """`mlp(x)` for x (N, in), through the fused kernel where `uses_kernel` says so."""
    if not uses_kernel(x, backend):
        return mlp(x)
    params: list[torch.Tensor] = []
    for layer in linear_layers(mlp):
        params += [layer.weight, layer.bias]
    return _FusedMlpFunction.apply(x.contiguous(), *params)
