"""A classification head over depth (or residual-depth) bins, read out as a soft expectation."""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from msdpn_models.blocks.fused import conv_bn

#: residual bins for ref-d: evenly spaced, metres
RESIDUAL_RANGE = (-10.0, 10.0)
#: depth bins without a reference (proj-d, rgb): evenly spaced in log depth, metres
DEPTH_RANGE = (0.1, 80.0)


def default_bins(
    input_method: str, num_bins: int = 80, bin_range: tuple[float, float] | None = None
) -> torch.Tensor:
    """(num_bins,) bin centres, metres, for what a bin head regresses under ``input_method``.

    With ``"ref-d"`` the head regresses the residual D - R: centres evenly spaced over
    ``bin_range`` (default :data:`RESIDUAL_RANGE`). With ``"proj-d"`` or ``"rgb"`` there is no
    reference, so it regresses depth itself: centres evenly spaced in log depth over
    ``bin_range`` (default :data:`DEPTH_RANGE`).
    """
    if input_method == "ref-d":
        low, high = bin_range or RESIDUAL_RANGE
        return bin_centres(num_bins, low, high, "linear")
    low, high = bin_range or DEPTH_RANGE
    return bin_centres(num_bins, low, high, "log")


def bin_centres(num_bins: int, low: float, high: float, spacing: str) -> torch.Tensor:
    """(num_bins,) bin centres from ``low`` to ``high`` (both included), metres.

    ``spacing="linear"`` spaces them evenly (residuals, which may be negative);
    ``spacing="log"`` evenly in log depth (absolute depth, ``0 < low``).
    """
    if num_bins < 2 or not high > low:
        raise ValueError(f"need num_bins >= 2 and high > low, got {num_bins}, ({low}, {high})")
    if spacing == "linear":
        return torch.linspace(low, high, num_bins)
    if spacing == "log":
        if low <= 0:
            raise ValueError(f"log-spaced bins need low > 0, got {low}")
        return torch.logspace(math.log10(low), math.log10(high), num_bins)
    raise ValueError(f"spacing must be 'linear' or 'log', got {spacing!r}")


class BinHead(nn.Module):
    """3x3 conv (no bias) to K bin logits; the value is the softmax-weighted sum of bin centres.

    ``forward(x (B, C, h, w), size=None) -> (value (B, 1, H, W) metres, logits (B, K, H, W))``;
    with ``size=(H, W)`` the logits are bilinearly resized to it before the read-out, so value
    and logits stay consistent at the output resolution. The centres are a fixed buffer,
    :attr:`centres` (K,) metres.
    """

    def __init__(self, cin: int, centres: torch.Tensor) -> None:
        super().__init__()
        self.conv = nn.Conv2d(cin, centres.numel(), 3, 1, 1, bias=False)
        self.register_buffer("centres", centres.float().clone(), persistent=False)

    def forward(
        self, x: torch.Tensor, size: tuple[int, int] | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        logits = conv_bn(x, self.conv)
        if size is not None and tuple(logits.shape[2:]) != tuple(size):
            logits = F.interpolate(logits, size=size, mode="bilinear", align_corners=False)
        return self.readout(logits)

    def readout(self, logits: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(value (B, 1, H, W) metres, logits) from logits (B, K, H, W)."""
        # sum(softmax * centres) as sum(e * centres) / sum(e) with e = exp(logits - max): the
        # probabilities are never normalised in a (B, K, H, W) pass of their own, and
        # onnxruntime's Softmax over channels (it transposes) took 6x as long as these reductions
        e = (logits - logits.amax(dim=1, keepdim=True)).exp()
        weighted = (e * self.centres.view(1, -1, 1, 1)).sum(dim=1, keepdim=True)
        return weighted / e.sum(dim=1, keepdim=True), logits
