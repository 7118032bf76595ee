"""The Volumetric Grasping Network (Breyer et al., CoRL 2020) as a torch module, and the loading
of its published weights.

`VGNNetwork` is a fully convolutional 3-D encoder-decoder: a (B, 1, 40, 40, 40) TSDF in, three
volumes of the same spatial size out, one grasp per voxel: quality (B, 1, ...) in [0, 1], the
gripper orientation (B, 4, ...) as a unit quaternion in scipy's scalar-last order (x, y, z, w),
and the opening width (B, 1, ...) in voxels. Its parameter names and shapes are those of VGN's
`ConvNet` (ethz-asl/vgn, `src/vgn/networks.py`), so the `vgn_conv.pth` state dict that VGN
publishes loads with `load_state_dict(strict=True)`.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import torch
import torch.nn.functional as F
from torch import nn


def _same_conv(c_in: int, c_out: int, kernel: int, stride: int = 1) -> nn.Conv3d:
    """A 3-D convolution whose zero padding keeps the size (stride 1) or halves it (stride 2)."""
    return nn.Conv3d(c_in, c_out, kernel, stride=stride, padding=kernel // 2)


class _Encoder(nn.Module):
    """Three stride-2 convolutions with ReLU: (B, 1, 40^3) -> (B, 64, 5^3)."""

    def __init__(self) -> None:
        super().__init__()
        self.conv1 = _same_conv(1, 16, 5, stride=2)
        self.conv2 = _same_conv(16, 32, 3, stride=2)
        self.conv3 = _same_conv(32, 64, 3, stride=2)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        for conv in (self.conv1, self.conv2, self.conv3):
            x = F.relu(conv(x))
        return x


class _Decoder(nn.Module):
    """Three convolutions with ReLU, each followed by a nearest-neighbour upsampling:
    (B, 64, 5^3) -> (B, 16, 40^3) for a 40^3 input."""

    def __init__(self) -> None:
        super().__init__()
        self.conv1 = _same_conv(64, 64, 3)
        self.conv2 = _same_conv(64, 32, 3)
        self.conv3 = _same_conv(32, 16, 5)

    def forward(self, x: torch.Tensor, size: tuple[int, int, int]) -> torch.Tensor:
        # VGN upsamples to 10, 20, 40 voxels: a quarter, half and all of the input's size.
        targets = [tuple(s // f for s in size) for f in (4, 2, 1)]
        for conv, target in zip((self.conv1, self.conv2, self.conv3), targets, strict=True):
            x = F.interpolate(F.relu(conv(x)), size=target, mode="nearest")
        return x


class VGNNetwork(nn.Module):
    """VGN's `ConvNet`: TSDF volume in, per-voxel grasp quality, orientation and width out.

    Input: (B, 1, N, N, N) float32 TSDF in VGN's convention (`tsdf.integrate_tsdf`), indexed
    (x, y, z) of the task frame; N = 40 for the published weights (any multiple of 8 runs).
    Output: `(quality (B, 1, N, N, N) in [0, 1], rotation (B, 4, N, N, N) unit quaternions
    (x, y, z, w), width (B, 1, N, N, N) in voxels)`.
    """

    def __init__(self) -> None:
        super().__init__()
        self.encoder = _Encoder()
        self.decoder = _Decoder()
        self.conv_qual = _same_conv(16, 1, 5)
        self.conv_rot = _same_conv(16, 4, 5)
        self.conv_width = _same_conv(16, 1, 5)

    def forward(self, tsdf: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        if tsdf.ndim != 5 or tsdf.shape[1] != 1 or any(s % 8 for s in tsdf.shape[2:]):
            raise ValueError(
                f"VGNNetwork takes a (B, 1, N, N, N) TSDF with N a multiple of 8, got "
                f"{tuple(tsdf.shape)}"
            )
        features = self.decoder(self.encoder(tsdf), tuple(tsdf.shape[2:]))
        quality = torch.sigmoid(self.conv_qual(features))
        rotation = F.normalize(self.conv_rot(features), dim=1)
        width = self.conv_width(features)
        return quality, rotation, width


def _check_state_dict(state: object, path: Path, reference: Mapping[str, torch.Tensor]) -> dict:
    """`state` as a state dict matching `reference`'s keys and shapes, or a ValueError naming
    what differs."""
    if (
        isinstance(state, Mapping)
        and "state_dict" in state
        and isinstance(state["state_dict"], Mapping)
    ):
        state = state["state_dict"]  # a training checkpoint that wraps the weights
    if not isinstance(state, Mapping) or not all(
        isinstance(k, str) and isinstance(v, torch.Tensor) for k, v in state.items()
    ):
        raise ValueError(
            f"{path} is not a state dict (a mapping of parameter names to tensors): it holds "
            f"{type(state).__name__}"
        )
    missing = sorted(set(reference) - set(state))
    unexpected = sorted(set(state) - set(reference))
    wrong_shape = [
        f"{k}: {tuple(state[k].shape)} in the file, {tuple(v.shape)} expected"
        for k, v in reference.items()
        if k in state and state[k].shape != v.shape
    ]
    if missing or unexpected or wrong_shape:
        problems = []
        if missing:
            problems.append(f"missing keys {missing}")
        if unexpected:
            problems.append(f"unexpected keys {unexpected}")
        if wrong_shape:
            problems.append(f"wrong shapes {wrong_shape}")
        raise ValueError(
            f"{path} is not a VGN ConvNet state dict: " + "; ".join(problems) + " (VGNNetwork "
            "expects the keys of ethz-asl/vgn's ConvNet, e.g. 'encoder.conv1.weight')"
        )
    return dict(state)


def load_vgn_network(path: str | Path, device: str | torch.device = "cpu") -> VGNNetwork:
    """A `VGNNetwork` in eval mode on `device` with the weights of the state dict at `path`.

    The file is read with `torch.load(weights_only=True)` (tensors only, no code runs) and the
    weights load strictly. Raises FileNotFoundError when `path` is not a file, and ValueError
    when it is no torch file, not a state dict, or one whose keys or shapes are not VGN's.
    """
    path = Path(path).expanduser()
    if not path.is_file():
        what = "is a directory, not a file" if path.is_dir() else "does not exist"
        raise FileNotFoundError(f"VGN checkpoint {path} {what}")
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as error:  # torch raises pickle, zip and runtime errors alike
        raise ValueError(f"{path} could not be read as a torch file: {error}") from error
    network = VGNNetwork()
    network.load_state_dict(_check_state_dict(state, path, network.state_dict()), strict=True)
    return network.to(device).eval()
