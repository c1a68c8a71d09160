"""Cross Stage Feature Aggregation (MSDPN, Eq. 3)."""

from __future__ import annotations

import torch
from torch import nn

from msdpn_models.blocks.fused import conv_bn

#: the CSFA variants of Table II
CSFA_MODES: tuple[str, ...] = ("none", "connection", "conv")


class CSFA(nn.Module):
    """The terms stage n adds at the inputs of its ResNet blocks conv2_x..conv5_x.

    Eq. 3: X_{n,k} = X_{n,k-} + phi(X_{n-1,k}) + psi(Y_{n-1,k}), with X_{n-1,k} stage n-1's
    encoder feature at site k and Y_{n-1,k} its decoder output at the same resolution.

    Modes: ``"conv"``: phi and psi are 1x1 convolutions without bias (one pair per site);
    ``"connection"``: identities (plain adds); ``"none"``: nothing is added (naive stacking).

    Args:
        channels: channels at the four sites, (64, 64, 128, 256) for ResNet-18.
        mode: one of :data:`CSFA_MODES`.
    """

    def __init__(self, channels: tuple[int, ...], mode: str = "conv") -> None:
        super().__init__()
        if mode not in CSFA_MODES:
            raise ValueError(f"csfa must be one of {list(CSFA_MODES)}, got {mode!r}")
        self.mode = mode
        if mode == "conv":
            self.phi = nn.ModuleList(nn.Conv2d(c, c, 1, bias=False) for c in channels)
            self.psi = nn.ModuleList(nn.Conv2d(c, c, 1, bias=False) for c in channels)

    def forward(
        self, enc: list[torch.Tensor], dec: list[torch.Tensor]
    ) -> list[torch.Tensor | None] | None:
        """Aggregate stage n-1's features.

        Args:
            enc: stage n-1's encoder features at the four sites, ``enc[k]`` (B, c_k, h_k, w_k).
            dec: stage n-1's decoder outputs at the same sites and sizes.

        Returns:
            The four additive terms for stage n's encoder, or None for ``"none"``.
        """
        if self.mode == "none":
            return None
        if self.mode == "connection":
            return [e + d for e, d in zip(enc, dec, strict=True)]
        pairs = zip(self.phi, self.psi, enc, dec, strict=True)
        # psi's convolution adds phi's output as it writes its own (one pass where fused)
        return [conv_bn(d, q, residual=conv_bn(e, p)) for p, q, e, d in pairs]
