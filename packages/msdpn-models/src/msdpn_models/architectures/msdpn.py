"""MSDPN (Lim, Gil and Myung, IROS 2020): N stacked ResNet U-Nets joined by CSFA."""

from __future__ import annotations

import torch
from torch import nn

from msdpn_models.architectures.base import DepthModel
from msdpn_models.blocks import CSFA, BinHead, ResNetUNet, default_bins, unpool_conv_bn


class MSDPN(DepthModel):
    """Multi-Stage Depth Prediction Network (Fig. 3).

    Stage 1 is a ResNet U-Net (:class:`~msdpn_models.blocks.ResNetUNet`) on RGB (+ depth);
    stage n > 1 is another, with its own stem, on stage n-1's 1-channel prediction (the raw head
    output, i.e. the residual for ref-d). Between stages, CSFA (Eq. 3) adds stage n-1's encoder
    and decoder features at the inputs of stage n's conv2_x..conv5_x. Each stage ends in an
    un-pool to full resolution and a 3x3 conv 64 -> 1 (no bias); the last stage's output is the
    prediction. ``model(rgb, depth, return_stages=True)`` returns every stage's prediction
    instead, a list of N (B, 1, H, W) depths in metres, last stage last (for ref-d each is ref-d
    plus that stage's residual; with ``head="bins"`` the last is the bin read-out), for
    per-stage supervision.

    Args:
        input_method: ``"rgb"``, ``"proj-d"`` or ``"ref-d"``.
        stages: number of stages N (the paper: 1, 2 (default) or 4).
        csfa: ``"conv"`` (default), ``"connection"`` or ``"none"`` (Table II).
        backbone: ``"resnet18"`` (the paper), ``"resnet34"`` or ``"resnet50"``.
        head: ``"regression"`` (the paper's final model) or ``"bins"``: the last stage
            predicts ``num_bins`` bin logits read out as Liao et al. do (Table I's L_r + L_c).
        num_bins, bin_range: the bins of ``head="bins"`` (see :func:`~msdpn_models.blocks.bins.default_bins`).
    """

    def __init__(
        self,
        input_method: str = "ref-d",
        stages: int = 2,
        csfa: str = "conv",
        backbone: str = "resnet18",
        head: str = "regression",
        num_bins: int = 80,
        bin_range: tuple[float, float] | None = None,
    ) -> None:
        super().__init__(input_method)
        if stages < 1:
            raise ValueError(f"stages must be >= 1, got {stages}")
        if head not in ("regression", "bins"):
            raise ValueError(f"head must be 'regression' or 'bins', got {head!r}")
        self.stages = nn.ModuleList(
            ResNetUNet(backbone, self.in_channels if n == 0 else 1) for n in range(stages)
        )
        sites = self.stages[0].encoder.channels[:4]
        self.csfa = nn.ModuleList(CSFA(sites, csfa) for _ in range(stages - 1))
        width = self.stages[0].out_channels
        heads: list[nn.Module] = [nn.Conv2d(width, 1, 3, 1, 1, bias=False) for _ in range(stages)]
        if head == "bins":
            heads[-1] = BinHead(width, default_bins(input_method, num_bins, bin_range))
        self.heads = nn.ModuleList(heads)

    def _forward(
        self,
        x: torch.Tensor,
        reference: torch.Tensor | None,
        return_stages: bool = False,
        **extra: torch.Tensor,
    ) -> torch.Tensor | tuple[torch.Tensor, torch.Tensor] | list[torch.Tensor]:
        """The stages on ``x`` (B, in_channels, H, W).

        Returns the last stage's (B, 1, H, W) output (with the bin head: and its logits
        (B, K, H, W)); with ``return_stages``, the list of every stage's output, last stage
        last, to which :class:`DepthModel` adds ref-d one by one.
        """
        size = (x.shape[2], x.shape[3])
        inject = None
        outputs = []
        for n, stage in enumerate(self.stages):
            enc, dec = stage(x, inject)
            if n + 1 < len(self.stages):
                inject = self.csfa[n](enc[:4], dec)
                x = unpool_conv_bn(dec[0], self.heads[n], size=size)
                outputs.append(x)
        last = self.heads[-1]
        if isinstance(last, BinHead):
            value, logits = last.readout(unpool_conv_bn(dec[0], last.conv, size=size))
        else:
            value, logits = unpool_conv_bn(dec[0], last, size=size), None
        out = [*outputs, value] if return_stages else value
        return out if logits is None else (out, logits)
