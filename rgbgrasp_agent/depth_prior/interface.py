"""The `DepthPrior` interface, the built-in prior that implements it, and adapters for others.

Convention, everywhere in this package: a depth prior maps RGB to *relative depth*, where larger
means farther from the camera and the values carry an unknown positive scale and an unknown
shift (per image). Only the ordering and the shape of the map are meaningful; the depth rank loss
uses just the ordering.

Any callable with this contract is a depth prior:

    rgb (H, W, 3) uint8            -> relative depth (H, W) float32
    rgb (B, H, W, 3) uint8         -> relative depth (B, H, W) float32

given as a NumPy array (answered with NumPy) or a torch tensor on any device (answered with a
tensor on that device).

Plugging in another model. Most published monocular models, MiDaS and Depth Anything (v1, v2
"relative") among them, return relative *inverse* depth (disparity: larger = closer), often at
their own resolution. `CallableDepthPrior` adapts such a function: it batches, resizes the output
back to the input size and, with `inverse=True`, negates it, which keeps the ordering right
without having to know the unknown shift of the disparity. For example, with a MiDaS model a user
loaded from their own files:

    midas = ...                  # torch.nn.Module: (B, 3, h, w) normalised float -> (B, h, w)
    def midas_fn(rgb_uint8):     # (B, H, W, 3) uint8 torch tensor -> (B, h, w) disparity
        x = my_midas_transform(rgb_uint8)
        with torch.no_grad():
            return midas(x)
    prior = CallableDepthPrior(midas_fn, inverse=True)

and likewise with a Depth Anything V2 relative model (also disparity, so `inverse=True`). A model
that already outputs depth (larger = farther, e.g. a metric depth head) uses `inverse=False`.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from importlib import resources
from pathlib import Path
from typing import Protocol, TypeVar, runtime_checkable

import numpy as np
import torch
import torch.nn.functional as F

from rgbgrasp_agent.depth_prior.model import DepthNet, DepthNetConfig, normalize_rgb

ArrayT = TypeVar("ArrayT", np.ndarray, torch.Tensor)

DEFAULT_WEIGHTS = "depthnet_v1.pt"
"""File name of the shipped weights inside `rgbgrasp_agent/depth_prior/weights/`."""


@runtime_checkable
class DepthPrior(Protocol):
    """RGB (H, W, 3) or (B, H, W, 3) uint8 -> relative depth (H, W) or (B, H, W) float32.

    Larger = farther; arbitrary positive scale and shift per image. NumPy in, NumPy out; a torch
    tensor in, a tensor out on the same device.
    """

    def __call__(self, rgb: ArrayT) -> ArrayT: ...


def _as_uint8_batch(
    rgb: np.ndarray | torch.Tensor, device: torch.device
) -> tuple[torch.Tensor, bool]:
    """(B, H, W, 3) uint8 tensor on `device`, and whether the input was a single image."""
    t = torch.from_numpy(np.ascontiguousarray(rgb)) if isinstance(rgb, np.ndarray) else rgb
    if t.dtype != torch.uint8:
        raise TypeError(f"a depth prior takes uint8 RGB, got {t.dtype}")
    if t.dim() not in (3, 4) or t.shape[-1] != 3:
        raise ValueError(f"a depth prior takes (H, W, 3) or (B, H, W, 3) RGB, got {tuple(t.shape)}")
    single = t.dim() == 3
    return (t[None] if single else t).to(device), single


def _return_like(
    depth: torch.Tensor, rgb: np.ndarray | torch.Tensor, single: bool
) -> np.ndarray | torch.Tensor:
    depth = depth[0] if single else depth
    if isinstance(rgb, np.ndarray):
        return depth.detach().float().cpu().numpy()
    return depth.detach().float().to(rgb.device)


class TorchDepthPrior:
    """A `DepthNet` behind the `DepthPrior` interface: uint8 conversion, normalisation, batching.

    Inference runs in eval mode under `torch.inference_mode`, in the channels-last layout (about
    1.6x faster on a CPU), in chunks of `max_batch` images to bound memory.
    """

    def __init__(
        self, model: DepthNet, device: str | torch.device = "cpu", max_batch: int = 16
    ) -> None:
        self.device = torch.device(device)
        self.model = model.eval().to(self.device, memory_format=torch.channels_last)
        self.max_batch = max_batch

    def predict_tensor(self, rgb_uint8: torch.Tensor) -> torch.Tensor:
        """(B, H, W, 3) uint8 on the model's device -> (B, H, W) float32 relative depth."""
        out = []
        with torch.inference_mode():
            for chunk in rgb_uint8.split(self.max_batch):
                x = normalize_rgb(chunk).contiguous(memory_format=torch.channels_last)
                out.append(self.model(x)[:, 0])
        return torch.cat(out)

    def __call__(self, rgb: ArrayT) -> ArrayT:
        batch, single = _as_uint8_batch(rgb, self.device)
        return _return_like(self.predict_tensor(batch), rgb, single)


class CallableDepthPrior:
    """Adapts a user's depth function to the `DepthPrior` contract.

    Args:
        fn: takes a (B, H, W, 3) uint8 torch tensor on `device` and returns (B, h, w) or
            (B, 1, h, w) relative depth (or disparity), any float dtype, any resolution.
        inverse: True when `fn` returns inverse depth / disparity (larger = closer), as MiDaS and
            Depth Anything do; the output is then negated so that larger = farther.
        device: where the input tensor is put before calling `fn`.
        max_batch: images per call to `fn`; 1 for a function that only takes single images.
    """

    def __init__(
        self,
        fn: Callable[[torch.Tensor], torch.Tensor],
        inverse: bool,
        device: str | torch.device = "cpu",
        max_batch: int = 16,
    ) -> None:
        self.fn = fn
        self.inverse = inverse
        self.device = torch.device(device)
        self.max_batch = max_batch

    def __call__(self, rgb: ArrayT) -> ArrayT:
        batch, single = _as_uint8_batch(rgb, self.device)
        h, w = batch.shape[1:3]
        out = []
        for chunk in batch.split(self.max_batch):
            d = torch.as_tensor(self.fn(chunk)).float()
            d = d[:, None] if d.dim() == 3 else d
            if d.shape[-2:] != (h, w):
                d = F.interpolate(d, size=(h, w), mode="bilinear", align_corners=False)
            out.append(-d[:, 0] if self.inverse else d[:, 0])
        return _return_like(torch.cat(out).to(self.device), rgb, single)


def weights_dir() -> Path:
    """The package folder that holds the shipped weights and their training records."""
    return Path(str(resources.files("rgbgrasp_agent.depth_prior").joinpath("weights")))


def save_weights(model: DepthNet, path: str | Path) -> None:
    """Write the model's architecture and float32 weights as a `weights_only`-loadable file."""
    state = {k: v.detach().float().cpu() for k, v in model.state_dict().items()}
    torch.save({"config": model.config.to_dict(), "state_dict": state}, path)


def load_model(path: str | Path | None = None, device: str | torch.device = "cpu") -> DepthNet:
    """A `DepthNet` with weights from `path` (the shipped weights when None), in eval mode."""
    path = Path(path) if path is not None else weights_dir() / DEFAULT_WEIGHTS
    blob = torch.load(path, map_location="cpu", weights_only=True)
    model = DepthNet(DepthNetConfig.from_dict(blob["config"]))
    model.load_state_dict(blob["state_dict"])
    return model.eval().to(device)


def load_depth_prior(
    path: str | Path | None = None, device: str | torch.device = "cpu"
) -> TorchDepthPrior:
    """The built-in depth prior (shipped weights unless `path` is given), ready to call."""
    return TorchDepthPrior(load_model(path), device=device)


def training_record(path: str | Path | None = None) -> dict:
    """The JSON record of how the weights at `path` (default: the shipped ones) were made."""
    path = Path(path) if path is not None else weights_dir() / DEFAULT_WEIGHTS
    return json.loads(path.with_suffix(".json").read_text())
