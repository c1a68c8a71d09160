"""Ma and Karaman (ICRA 2018), "Sparse-to-dense": ResNet + UpProj decoder."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from msdpn_models.architectures.base import DepthModel
from msdpn_models.blocks import ResNetEncoder, UpProj, conv_bn


class MaKaraman(DepthModel):
    """ResNet encoder, 1x1 conv-BN bridge halving the channels, four UpProj halving them again,
    a 3x3 conv to 1 channel (no bias), and bilinear upsampling (align_corners) to the input size.

    With ResNet-50: 2048 -> 1024 -> 512 -> 256 -> 128 -> 64 -> 1; with ResNet-18:
    512 -> 256 -> 128 -> 64 -> 32 -> 16 -> 1. The decoder's four 2x un-poolings bring 1/32
    resolution to 1/2; the bilinear step covers the rest and any input size.

    Args:
        input_method: ``"proj-d"`` (default), ``"ref-d"`` or ``"rgb"``.
        backbone: ``"resnet50"`` (the paper's baseline), ``"resnet18"`` or ``"resnet34"``.
    """

    def __init__(self, input_method: str = "proj-d", backbone: str = "resnet50") -> None:
        super().__init__(input_method)
        self.encoder = ResNetEncoder(backbone, self.in_channels)
        c = self.encoder.channels[4] // 2
        self.bridge = nn.Sequential(nn.Conv2d(2 * c, c, 1, bias=False), nn.BatchNorm2d(c))
        self.decoder = nn.Sequential(*(UpProj(c // 2**i, c // 2 ** (i + 1)) for i in range(4)))
        self.head = nn.Conv2d(c // 16, 1, 3, 1, 1, bias=False)

    def _forward(
        self, x: torch.Tensor, reference: torch.Tensor | None, **extra: torch.Tensor
    ) -> torch.Tensor:
        h = self.decoder(conv_bn(self.encoder(x)[4], *self.bridge))
        h = conv_bn(h, self.head)
        return F.interpolate(h, size=tuple(x.shape[2:]), mode="bilinear", align_corners=True)
