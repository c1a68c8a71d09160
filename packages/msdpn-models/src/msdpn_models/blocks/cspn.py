"""Convolutional spatial propagation (Cheng et al., ECCV 2018)."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

#: the 8 neighbours' offsets (dy, dx), in the order of the affinity channels: row-major, centre left out
NEIGHBOURS: tuple[tuple[int, int], ...] = (
    (-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1),
)  # fmt: skip


#: affinity normalisations: "abs" (Cheng et al.'s released code), "signed" (the paper's formula)
AFFINITY_NORMS: tuple[str, ...] = ("abs", "signed")


def normalize_affinity(
    affinity: torch.Tensor, norm: str = "abs", eps: float = 1e-8
) -> torch.Tensor:
    """Turn 8 raw affinities into 9 propagation weights.

    The 8 neighbour weights are the affinities divided by the sum of their absolute values and
    the centre weight is 1 minus their sum, so every pixel's 9 weights sum to exactly 1.

    - ``norm="signed"``: the paper's formula on the raw, signed affinities. Neighbour weights
      may be negative and the centre weight lies in [0, 2], so the rows' absolute sums reach 3
      and an untrained network's propagation can grow without bound over 24 steps.
    - ``norm="abs"`` (default): as Cheng et al.'s released code (``8sum_abs``), the absolute
      values of the affinities are taken first; the neighbour weights are then a convex
      combination (they sum to 1, centre weight 0), and propagation is stable from the start.

    All-zero affinities give centre weight 1 (no change) in both.

    Args:
        affinity: (B, 8, H, W) raw affinities, channels in :data:`NEIGHBOURS` order.
        norm: one of :data:`AFFINITY_NORMS`.
        eps: floor of the absolute sum.

    Returns:
        (B, 9, H, W) weights over the 3x3 neighbourhood in row-major order (centre = channel 4).
    """
    if norm not in AFFINITY_NORMS:
        raise ValueError(f"affinity norm must be one of {list(AFFINITY_NORMS)}, got {norm!r}")
    a = affinity.abs() if norm == "abs" else affinity
    w = a / affinity.abs().sum(dim=1, keepdim=True).clamp_min(eps)
    centre = 1.0 - w.sum(dim=1, keepdim=True)
    return torch.cat((w[:, :4], centre, w[:, 4:]), dim=1)


def _shifted(x: torch.Tensor) -> list[torch.Tensor]:
    """(B, 1, H, W) -> nine (B, 1, H, W) views: the 3x3 neighbours of every pixel, row-major,
    zero padded.

    Shifted slices with constant bounds (no shape arithmetic), so traced and ONNX-exported
    models keep working at other input sizes.
    """
    p = F.pad(x, (1, 1, 1, 1))
    return [
        p[:, :, dy : (dy - 2) or None, dx : (dx - 2) or None] for dy in range(3) for dx in range(3)
    ]


def _propagate(depth: torch.Tensor, weights: list[torch.Tensor]) -> torch.Tensor:
    """One step, sum_j weights[j] * (depth's neighbour j): (B, 1, H, W) metres.

    Nine multiply-adds of one-channel maps, with nothing (B, 9, H, W) written per step: CSPN's
    24 steps at full resolution cost more than the network that feeds them otherwise.
    """
    out = None
    for w, neighbour in zip(weights, _shifted(depth), strict=True):
        out = w * neighbour if out is None else torch.addcmul(out, w, neighbour)
    return out


class CSPN(nn.Module):
    """Propagate a depth map with learned 3x3 affinities, re-imposing sparse depths every step.

    One step: d(x) <- sum over the 3x3 neighbourhood of weight_j(x) * d(x + o_j); then
    d <- sparse wherever sparse > 0. Neighbours outside the image do not exist: their
    affinities are zeroed before normalisation, so border pixels are not pulled towards 0
    (Cheng et al.'s code gets the same by normalising over the weights that arrive at a pixel).

    Args:
        steps: propagation steps (24 as in Cheng et al.).
        norm: affinity normalisation, see :func:`normalize_affinity`.
    """

    def __init__(self, steps: int = 24, norm: str = "abs") -> None:
        super().__init__()
        if steps < 0:
            raise ValueError(f"cspn steps must be >= 0, got {steps}")
        if norm not in AFFINITY_NORMS:
            raise ValueError(f"affinity norm must be one of {list(AFFINITY_NORMS)}, got {norm!r}")
        self.steps = steps
        self.norm = norm

    def forward(
        self, depth: torch.Tensor, affinity: torch.Tensor, sparse: torch.Tensor | None = None
    ) -> torch.Tensor:
        """Refine ``depth``.

        Args:
            depth: (B, 1, H, W) initial depth, metres.
            affinity: (B, 8, H, W) raw affinities (see :func:`normalize_affinity`).
            sparse: optional (B, 1, H, W) measured depths, metres, 0 = none; valid values are
                re-imposed after every step.

        Returns:
            (B, 1, H, W) propagated depth, metres.
        """
        around = _shifted(torch.ones_like(depth))
        inside = torch.cat(around[:4] + around[5:], dim=1)  # (B, 8, H, W), 0 off the image
        weights = normalize_affinity(affinity * inside, self.norm)
        planes = [w.contiguous() for w in weights.split(1, dim=1)]  # nine (B, 1, H, W)
        valid = None if sparse is None else sparse > 0
        for _ in range(self.steps):
            depth = _propagate(depth, planes)
            if valid is not None:
                depth = torch.where(valid, sparse, depth)
        return depth
