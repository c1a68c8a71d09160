"""Cheng et al. (ECCV 2018), "Depth estimation via affinity learned with CSPN"."""

from __future__ import annotations

import torch
from torch import nn

from msdpn_models.architectures.base import DepthModel
from msdpn_models.blocks import CSPN, ResNetUNet, unpool_conv


class ChengCSPN(DepthModel):
    """The ResNet U-Net (as one MSDPN stage) with two full-resolution 3x3 heads, an initial
    depth (64 -> 1) and 8 affinities (64 -> 8), followed by CSPN propagation.

    For ``"ref-d"`` the initial depth is the residual head plus ref-d, and that depth is what
    CSPN propagates (so ref-d's residual rule holds before propagation). The depths re-imposed
    after every step are ``sparse=`` when given, else the proj-d input itself; with ref-d or rgb
    and no ``sparse=``, nothing is re-imposed.

    Args:
        input_method: ``"proj-d"`` (default), ``"ref-d"`` or ``"rgb"``.
        backbone: ``"resnet18"`` (default, as MSDPN's comparison) or ``"resnet50"``.
        cspn_steps: propagation steps (24).
        cspn_norm: affinity normalisation, ``"abs"`` (default, Cheng et al.'s code: stable from
            initialisation) or ``"signed"`` (the paper's formula); see
            :func:`~msdpn_models.blocks.normalize_affinity`.
    """

    adds_reference = True

    def __init__(
        self,
        input_method: str = "proj-d",
        backbone: str = "resnet18",
        cspn_steps: int = 24,
        cspn_norm: str = "abs",
    ) -> None:
        super().__init__(input_method)
        self.unet = ResNetUNet(backbone, self.in_channels)
        width = self.unet.out_channels
        self.depth_head = nn.Conv2d(width, 1, 3, 1, 1, bias=False)
        self.affinity_head = nn.Conv2d(width, 8, 3, 1, 1, bias=False)
        self.cspn = CSPN(cspn_steps, cspn_norm)

    def _forward(
        self,
        x: torch.Tensor,
        reference: torch.Tensor | None,
        sparse: torch.Tensor | None = None,
        **extra: torch.Tensor,
    ) -> torch.Tensor:
        if sparse is None and self.input_method == "proj-d":
            sparse = x[:, 3:4]  # the proj-d channel, metres (not normalised)
        _, dec = self.unet(x)
        weight = torch.cat((self.depth_head.weight, self.affinity_head.weight))
        heads = unpool_conv(dec[0], weight, (x.shape[2], x.shape[3]))
        init, affinity = heads[:, :1], heads[:, 1:]
        if reference is not None:
            init = init + reference
        if sparse is not None and sparse.shape != init.shape:
            raise ValueError(f"sparse must be {tuple(init.shape)}, got {tuple(sparse.shape)}")
        return self.cspn(init, affinity, sparse)
