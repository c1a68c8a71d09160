"""Training losses of the paper: masked L1 (Eq. 4), residual L1 against ref-d (Eq. 5), and
Liao et al.'s regression + classification loss (Table I).

Every loss is called as ``loss(pred, gt, reference=None, *, logits=None, centres=None)``:

- ``pred`` (B, 1, H, W) metres: the model's output. Models add ref-d themselves (Eq. 5's
  D_res + R), so ``pred`` is always a depth, never a bare residual.
- ``gt`` (B, 1, H, W) metres, 0 = no ground truth. Pixels with ``gt <= 0`` are ignored.
- ``reference`` (B, 1, H, W) metres: the ref-d input R (needed by the residual losses).
- ``logits`` (B, K, H, W) and ``centres`` (K,) metres: a bin head's output and its bin
  centres (needed by Liao's loss; get them with ``model(rgb, depth, return_logits=True)`` and
  ``model.bin_centres``).

Normalisation: the paper writes Eq. 4 and 5 as L1 norms (sums). Here every term is a mean over
the valid pixels of the whole batch (sum over valid pixels / their count), so the loss does not
scale with image size, batch size or how dense the ground truth is. A batch without any valid
pixel gives 0 (still attached to the graph). Shape mismatches raise ``ValueError``.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from msdpn_core.inputs import INPUT_METHODS
from torch import nn

from msdpn_models.cards import LOSS_KINDS


def _same_shape(name: str, t: torch.Tensor | None, like: torch.Tensor) -> torch.Tensor:
    if t is None:
        raise ValueError(f"this loss needs {name} {tuple(like.shape)}")
    if t.shape != like.shape:
        raise ValueError(f"{name} must be {tuple(like.shape)} like gt, got {tuple(t.shape)}")
    return t


def _masked_mean(values: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Mean of ``values`` over ``mask`` (same shape); 0 when the mask is empty."""
    return (values * mask).sum() / mask.sum().clamp_min(1)


def masked_l1(pred: torch.Tensor, gt: torch.Tensor) -> torch.Tensor:
    """Eq. 4: mean |gt - pred| over the pixels with gt > 0. pred, gt: (B, 1, H, W) metres."""
    _same_shape("pred", pred, gt)
    return _masked_mean((gt - pred).abs(), gt > 0)


def residual_l1(pred: torch.Tensor, gt: torch.Tensor, reference: torch.Tensor) -> torch.Tensor:
    """Eq. 5: mean |(gt - R) - D_res| over the pixels with gt > 0, with D_res = pred - R.

    Because the model's output already is D_res + R, this equals :func:`masked_l1` of
    ``pred`` (up to float rounding); it is computed on residuals to follow Eq. 5 and checks R.
    pred, gt, reference: (B, 1, H, W) metres.
    """
    _same_shape("pred", pred, gt)
    _same_shape("reference", reference, gt)
    return _masked_mean(((gt - reference) - (pred - reference)).abs(), gt > 0)


def bin_targets(target: torch.Tensor, centres: torch.Tensor) -> torch.Tensor:
    """Index of the nearest bin centre for every value of ``target`` (any shape, metres).

    Bins are split halfway between neighbouring centres: arithmetically, or geometrically when
    every centre is positive (log-spaced depth bins). Values beyond the ends go to the end bins.
    """
    c = centres.to(target.dtype)
    if bool((c > 0).all()):
        bounds = (c[1:] * c[:-1]).sqrt()
    else:
        bounds = (c[1:] + c[:-1]) / 2
    return torch.bucketize(target.contiguous(), bounds)


class MaskedL1(nn.Module):
    """Eq. 4 as a module (proj-d and rgb): see :func:`masked_l1`."""

    def forward(
        self,
        pred: torch.Tensor,
        gt: torch.Tensor,
        reference: torch.Tensor | None = None,
        *,
        logits: torch.Tensor | None = None,
        centres: torch.Tensor | None = None,
    ) -> torch.Tensor:
        return self.pixel_loss(pred, gt, reference)

    def pixel_loss(self, pred: torch.Tensor, gt: torch.Tensor, reference: torch.Tensor | None) -> torch.Tensor:
        """The loss of ``pred`` against ``gt``; ``reference`` is ref-d's input, where it is used."""
        return masked_l1(pred, gt)


class ResidualL1(MaskedL1):
    """Eq. 5 as a module (ref-d): see :func:`residual_l1`; ``reference`` is required."""

    def pixel_loss(self, pred: torch.Tensor, gt: torch.Tensor, reference: torch.Tensor | None) -> torch.Tensor:
        return residual_l1(pred, gt, _same_shape("reference", reference, gt))


class LiaoLoss(nn.Module):
    """Liao et al.'s tightly coupled loss: L_r + weight * L_c (Table I's "L_r + L_c").

    L_r is Eq. 5 (``residual=True``, ref-d) or Eq. 4. L_c is the softmax cross-entropy of the
    bin logits against the bin nearest to the target (gt - R for ref-d, gt otherwise; see
    :func:`bin_targets`), averaged over the pixels with gt > 0.
    """

    def __init__(self, residual: bool, weight: float = 1.0) -> None:
        super().__init__()
        self.residual = residual
        self.weight = weight

    def forward(
        self,
        pred: torch.Tensor,
        gt: torch.Tensor,
        reference: torch.Tensor | None = None,
        *,
        logits: torch.Tensor | None = None,
        centres: torch.Tensor | None = None,
    ) -> torch.Tensor:
        if self.residual:
            reference = _same_shape("reference", reference, gt)
            l_r, target = residual_l1(pred, gt, reference), gt - reference
        else:
            l_r, target = masked_l1(pred, gt), gt
        if logits is None or centres is None:
            raise ValueError(
                "Liao's loss needs logits (B, K, H, W) and centres (K,) from a bin head"
            )
        b, _, h, w = gt.shape
        if logits.dim() != 4 or tuple(logits.shape) != (b, centres.numel(), h, w):
            raise ValueError(
                f"logits must be {(b, centres.numel(), h, w)} for {centres.numel()} bins, got {tuple(logits.shape)}"
            )
        ce = F.cross_entropy(logits, bin_targets(target[:, 0], centres), reduction="none")
        return l_r + self.weight * _masked_mean(ce, gt[:, 0] > 0)


def loss_for(input_method: str, kind: str = "l1", weight: float = 1.0) -> nn.Module:
    """The paper's training loss for an input method.

    Args:
        input_method: ``"rgb"``, ``"proj-d"`` (Eq. 4) or ``"ref-d"`` (Eq. 5).
        kind: ``"l1"`` (L_r only, the paper's choice) or ``"liao"`` (L_r + L_c, Table I).
        weight: the weight of L_c for ``"liao"``.
    """
    if input_method not in INPUT_METHODS:
        raise ValueError(f"input_method must be one of {', '.join(INPUT_METHODS)}, got {input_method!r}")
    if kind not in LOSS_KINDS:
        raise ValueError(f"loss kind must be one of {list(LOSS_KINDS)}, got {kind!r}")
    residual = input_method == "ref-d"
    if kind == "liao":
        return LiaoLoss(residual, weight)
    return ResidualL1() if residual else MaskedL1()
