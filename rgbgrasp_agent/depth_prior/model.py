"""The built-in monocular depth network: a light U-Net of depthwise-separable blocks.

It maps a normalised RGB batch (B, 3, H, W) to one channel of relative depth (B, 1, H, W) with no
fixed scale or shift, larger meaning farther. The encoder downsamples five times (1/32 at the
bottleneck, where a global-pooling branch gives every pixel the whole-image context that a
tabletop's perspective needs); the decoder upsamples with skip connections back to full
resolution. Inputs of any size work: they are padded to a multiple of 32 and the output is
cropped back. A few hundred thousand parameters, so it runs in tens of milliseconds on a CPU.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
import torch.nn.functional as F
from torch import nn

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


@dataclass(frozen=True)
class DepthNetConfig:
    """Architecture of `DepthNet`; stored with the weights so a file rebuilds its own model."""

    widths: tuple[int, ...] = (24, 32, 48, 80, 128)
    """Encoder channels per level: the stem at 1/2 resolution, then each entry halves it again
    (so five entries reach 1/32 at the bottleneck)."""
    expansion: int = 3
    """Channel expansion inside each inverted-residual block (MobileNetV2 calls it t)."""
    blocks_per_level: tuple[int, ...] = (1, 2, 3, 3)
    """Inverted-residual blocks at each encoder level after the stem (same length as widths - 1)."""
    decoder_width: int = 32
    """Channels of the decoder's highest-resolution stage; deeper stages use the encoder widths."""
    refine_blocks: int = 0
    """Residual inverted-residual blocks after the decoder's quarter-resolution stage: capacity
    where depth edges and the small steps on objects are drawn (at half resolution they would
    cost four times as much). Each starts as the identity (its last batch norm's scale is
    zero), so a network grown from trained weights computes what they did until it trains
    (see `load_grown`)."""

    def to_dict(self) -> dict:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, d: dict) -> DepthNetConfig:
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in d.items()})


def _conv_bn_act(
    c_in: int, c_out: int, k: int = 3, stride: int = 1, groups: int = 1
) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(c_in, c_out, k, stride, k // 2, groups=groups, bias=False),
        nn.BatchNorm2d(c_out),
        nn.ReLU6(inplace=True),
    )


class InvertedResidual(nn.Module):
    """Pointwise expand -> depthwise 3x3 (optionally strided) -> pointwise project, residual when
    the shape is unchanged."""

    def __init__(self, c_in: int, c_out: int, stride: int = 1, expansion: int = 3) -> None:
        super().__init__()
        hidden = c_in * expansion
        self.use_residual = stride == 1 and c_in == c_out
        self.body = nn.Sequential(
            _conv_bn_act(c_in, hidden, k=1),
            _conv_bn_act(hidden, hidden, k=3, stride=stride, groups=hidden),
            nn.Conv2d(hidden, c_out, 1, bias=False),
            nn.BatchNorm2d(c_out),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = self.body(x)
        return x + y if self.use_residual else y


class SeparableConv(nn.Sequential):
    """Depthwise 3x3 then pointwise 1x1, each followed by batch norm and ReLU6."""

    def __init__(self, c_in: int, c_out: int) -> None:
        super().__init__(_conv_bn_act(c_in, c_in, k=3, groups=c_in), _conv_bn_act(c_in, c_out, k=1))


class DepthNet(nn.Module):
    """Light U-Net: normalised RGB (B, 3, H, W) -> relative depth (B, 1, H, W), larger = farther.

    The input must already be normalised with `normalize_rgb`; `TorchDepthPrior` does that and the
    uint8 conversion for callers.
    """

    def __init__(self, config: DepthNetConfig | None = None) -> None:
        super().__init__()
        self.config = config = config or DepthNetConfig()
        w = config.widths
        if len(config.blocks_per_level) != len(w) - 1:
            raise ValueError("blocks_per_level needs one entry per encoder level after the stem")
        self.stem = _conv_bn_act(3, w[0], k=3, stride=2)
        self.encoder = nn.ModuleList()
        for i, n in enumerate(config.blocks_per_level):
            blocks = [InvertedResidual(w[i], w[i + 1], stride=2, expansion=config.expansion)]
            blocks += [
                InvertedResidual(w[i + 1], w[i + 1], expansion=config.expansion)
                for _ in range(n - 1)
            ]
            self.encoder.append(nn.Sequential(*blocks))
        # Global context: a tabletop's depth is mostly a tilted plane whose slope only the whole
        # image reveals, more than the bottleneck's receptive field covers.
        self.context = nn.Sequential(nn.Conv2d(w[-1], w[-1], 1), nn.ReLU6(inplace=True))
        self.decoder = nn.ModuleList()
        dec_out = [config.decoder_width, *w[1:-1]]
        for i in range(len(w) - 2, -1, -1):
            c_up = w[-1] if i == len(w) - 2 else dec_out[i + 1]
            self.decoder.append(SeparableConv(c_up + w[i], dec_out[i]))
        self.refine = nn.Sequential(
            *(
                InvertedResidual(dec_out[1], dec_out[1], expansion=config.expansion)
                for _ in range(config.refine_blocks)
            )
        )
        for block in self.refine:
            nn.init.zeros_(block.body[-1].weight)
        # The output is predicted at half resolution and upsampled: full-resolution layers would
        # cost about as much as the whole rest of the network on a CPU.
        self.head = nn.Conv2d(dec_out[0], 1, 3, padding=1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h, w = x.shape[-2:]
        s = 2 ** len(self.config.widths)
        pad_h, pad_w = (-h) % s, (-w) % s
        if pad_h or pad_w:
            x = F.pad(x, (0, pad_w, 0, pad_h), mode="replicate")
        skips = [self.stem(x)]
        for level in self.encoder:
            skips.append(level(skips[-1]))
        y = skips.pop()
        y = y + self.context(F.adaptive_avg_pool2d(y, 1))
        for k, stage in enumerate(self.decoder):
            skip = skips.pop()
            y = F.interpolate(y, size=skip.shape[-2:], mode="bilinear", align_corners=False)
            y = stage(torch.cat([y, skip], dim=1))
            if k == len(self.decoder) - 2:  # the quarter-resolution stage
                y = self.refine(y)
        y = F.interpolate(self.head(y), size=x.shape[-2:], mode="bilinear", align_corners=False)
        return y[..., :h, :w]


def load_grown(model: DepthNet, state_dict: dict[str, torch.Tensor]) -> list[str]:
    """Load weights of a network with fewer refine blocks into `model`; returns the parameter
    names left at their (identity) initialisation. Any other mismatch raises."""
    try:
        missing, unexpected = model.load_state_dict(state_dict, strict=False)
    except RuntimeError as e:  # shapes differ: another architecture
        raise ValueError(f"weights do not fit this DepthNet: {e}") from e
    grown = [k for k in missing if k.startswith("refine.")]
    if unexpected or len(grown) != len(missing):
        raise ValueError(
            "weights do not fit this DepthNet apart from new refine blocks: "
            f"missing {sorted(set(missing) - set(grown))}, unexpected {sorted(unexpected)}"
        )
    return grown


def normalize_rgb(rgb_uint8: torch.Tensor) -> torch.Tensor:
    """(B, H, W, 3) uint8 -> (B, 3, H, W) float32 normalised with the ImageNet mean and std."""
    x = rgb_uint8.permute(0, 3, 1, 2).float().div_(255.0)
    mean = torch.tensor(IMAGENET_MEAN, device=x.device).view(1, 3, 1, 1)
    std = torch.tensor(IMAGENET_STD, device=x.device).view(1, 3, 1, 1)
    return (x - mean) / std


def count_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())
