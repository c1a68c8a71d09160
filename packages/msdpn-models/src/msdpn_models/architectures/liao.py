"""Liao et al. (ICRA 2017), "Parse geometry from a line": residual depth over K bins."""

from __future__ import annotations

import itertools

import torch
import torch.nn.functional as F
from torch import nn

from msdpn_models.architectures.base import DepthModel
from msdpn_models.blocks import BinHead, ResNetEncoder, conv_bn, default_bins


class _UpConv(nn.Sequential):
    """x2 bilinear upsampling, then 3x3 conv-BN-ReLU: (B, cin, h, w) -> (B, cout, 2h, 2w)."""

    def __init__(self, cin: int, cout: int) -> None:
        super().__init__(nn.Conv2d(cin, cout, 3, 1, 1, bias=False), nn.BatchNorm2d(cout))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = F.interpolate(x, scale_factor=2.0, mode="bilinear", align_corners=False)
        return conv_bn(x, self[0], self[1], relu=True)


class Liao(DepthModel):
    """ResNet-50 encoder, five [x2 bilinear upsampling + 3x3 conv-BN-ReLU] blocks 2048 -> 64,
    and a 3x3 conv to K bin logits whose softmax-weighted bin centres give the output.

    The five x2 steps take the 1/32 feature to 32x its size (256x320 for a 228x304 input, the
    size the paper's 39.8 GMACs imply); the logits are then bilinearly resized to the input
    size before the softmax read-out, so any input size works.

    Args:
        input_method: ``"ref-d"`` (default; the bins are residuals added to ref-d),
            ``"proj-d"`` or ``"rgb"`` (the bins are log-spaced depths), see :func:`default_bins`.
        backbone: ``"resnet50"`` (the paper) or ``"resnet18"`` / ``"resnet34"``.
        num_bins: K (80 by default).
        bin_range: (low, high) metres of the bin centres; the default depends on the input method.
    """

    def __init__(
        self,
        input_method: str = "ref-d",
        backbone: str = "resnet50",
        num_bins: int = 80,
        bin_range: tuple[float, float] | None = None,
    ) -> None:
        super().__init__(input_method)
        self.encoder = ResNetEncoder(backbone, self.in_channels)
        c = self.encoder.channels[4]
        widths = [c // 2**i for i in range(6)]  # 2048, 1024, 512, 256, 128, 64
        self.decoder = nn.ModuleList(_UpConv(a, b) for a, b in itertools.pairwise(widths))
        self.head = BinHead(widths[-1], default_bins(input_method, num_bins, bin_range))

    def _forward(
        self, x: torch.Tensor, reference: torch.Tensor | None, **extra: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        h = self.encoder(x)[4]
        for block in self.decoder:
            h = block(h)
        return self.head(h, (x.shape[2], x.shape[3]))
