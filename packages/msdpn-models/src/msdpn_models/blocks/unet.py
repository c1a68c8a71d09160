"""The ResNet U-Net shared by MSDPN's stages and Cheng et al.'s CSPN backbone."""

from __future__ import annotations

import torch
from torch import nn

from msdpn_models.blocks.fused import conv_bn
from msdpn_models.blocks.resnet import ResNetEncoder
from msdpn_models.blocks.upproj import UpProj, UpProjCat


class ResNetUNet(nn.Module):
    """ResNet encoder, 3x3 conv-BN bridge (no ReLU), UpProj + three UpProj_Cat, full-res un-pool.

    For ResNet-18 the decoder is UpProj 512->256, UpProj_Cat 256->128 (skip: layer2),
    128->64 (skip: layer1), 64->64 (skip: the stem's conv1 output); for ResNet-50 the same with
    2048->1024->512->256->64. Every decoder output is cropped to its encoder feature's size, so
    any input size works and decoder feature ``k`` lines up with encoder feature ``k`` (CSFA).
    Heads (3x3 convs of ``up4`` un-pooled to the input size, see
    :func:`~msdpn_models.blocks.upproj.unpool_conv`) belong to the caller.
    """

    def __init__(self, arch: str = "resnet18", in_channels: int = 4) -> None:
        super().__init__()
        self.encoder = ResNetEncoder(arch, in_channels)
        c = self.encoder.channels
        self.bridge = nn.Sequential(
            nn.Conv2d(c[4], c[4], 3, 1, 1, bias=False), nn.BatchNorm2d(c[4])
        )
        self.up1 = UpProj(c[4], c[3])
        self.up2 = UpProjCat(c[3], c[2])
        self.up3 = UpProjCat(c[2], c[1])
        self.up4 = UpProjCat(c[1], c[0])
        #: channels of the full-resolution feature the heads take
        self.out_channels = c[0]

    def forward(
        self, x: torch.Tensor, inject: list[torch.Tensor | None] | None = None
    ) -> tuple[list[torch.Tensor], list[torch.Tensor]]:
        """Run the U-Net on ``x`` (B, C, H, W).

        Args:
            inject: CSFA terms added at the inputs of the encoder's layer1..layer4 (see
                :meth:`ResNetEncoder.forward`).

        Returns:
            ``(enc, dec)``: ``enc`` the five encoder features (stem .. layer4); ``dec`` the
            decoder outputs ordered by site, ``[up4 (B, c0, H/2, W/2), up3 (B, c1, H/4, W/4),
            up2 (B, c2, H/8, W/8), up1 (B, c3, H/16, W/16)]``, each the size of ``enc[k]``.
        """
        enc = self.encoder(x, inject)
        size = [(f.shape[2], f.shape[3]) for f in enc]
        d1 = self.up1(conv_bn(enc[4], *self.bridge), size[3])
        d2 = self.up2(d1, enc[2])
        d3 = self.up3(d2, enc[1])
        d4 = self.up4(d3, enc[0])
        return enc, [d4, d3, d2, d1]
