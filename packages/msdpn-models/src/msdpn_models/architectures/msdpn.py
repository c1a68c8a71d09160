"""MSDPN (Lim, Gil and Myung, IROS 2020): N stacked ResNet U-Nets joined by CSFA."""

from __future__ import annotations

import torch
from torch import nn

from msdpn_models.architectures.base import DepthModel
from msdpn_models.blocks import CSFA, BinHead, ResNetUNet, default_bins, unpool, unpool_conv_bn

#: What stage n > 1 takes besides CSFA (``stage_input``; docs/models/msdpn.md): stage n-1's
#: 1-channel head output, its decoder's last feature map, or the network's input with that output.
STAGE_INPUTS: tuple[str, ...] = ("map", "features", "rgbd+map")


class MSDPN(DepthModel):
    """Multi-Stage Depth Prediction Network (Fig. 3).

    Stage 1 is a ResNet U-Net (:class:`~msdpn_models.blocks.ResNetUNet`) on RGB (+ depth);
    stage n > 1 is another, with its own stem, on what ``stage_input`` says (by default stage
    n-1's 1-channel prediction: the raw head output, i.e. the residual for ref-d). Between
    stages, CSFA (Eq. 3) adds stage n-1's encoder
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
        stage_input: what stage n > 1 takes besides CSFA (the paper is silent): ``"map"``
            (default), stage n-1's raw 1-channel head output (B, 1, H, W); ``"features"``, the
            feature map that head reads, stage n-1's last decoder output un-pooled to the input
            size (B, 64, H, W), as MSPN passes features on; ``"rgbd+map"``, the network's input
            (normalised RGB, and the depth image unless ``input_method="rgb"``) with that map
            (B, in_channels + 1, H, W).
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
        stage_input: str = "map",
    ) -> None:
        super().__init__(input_method)
        if stages < 1:
            raise ValueError(f"stages must be >= 1, got {stages}")
        if head not in ("regression", "bins"):
            raise ValueError(f"head must be 'regression' or 'bins', got {head!r}")
        if stage_input not in STAGE_INPUTS:
            raise ValueError(f"stage_input must be one of {list(STAGE_INPUTS)}, got {stage_input!r}")
        self.stage_input = stage_input
        first = ResNetUNet(backbone, self.in_channels)
        later = {"map": 1, "features": first.out_channels, "rgbd+map": self.in_channels + 1}[stage_input]
        self.stages = nn.ModuleList([first, *(ResNetUNet(backbone, later) for _ in range(stages - 1))])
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
        given = x
        for n, stage in enumerate(self.stages):
            enc, dec = stage(x, inject)
            if n + 1 < len(self.stages):
                inject = self.csfa[n](enc[:4], dec)
                pred = unpool_conv_bn(dec[0], self.heads[n], size=size)
                outputs.append(pred)
                if self.stage_input == "map":
                    x = pred
                elif self.stage_input == "features":
                    x = unpool(dec[0], size)
                else:
                    x = torch.cat((given, pred), dim=1)
        last = self.heads[-1]
        if isinstance(last, BinHead):
            value, logits = last.readout(unpool_conv_bn(dec[0], last.conv, size=size))
        else:
            value, logits = unpool_conv_bn(dec[0], last, size=size), None
        out = [*outputs, value] if return_stages else value
        return out if logits is None else (out, logits)
