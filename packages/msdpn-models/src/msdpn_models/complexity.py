"""Params and multiply-accumulates of a model, counted with torch's own FlopCounterMode."""

from __future__ import annotations

from typing import NamedTuple

import torch
from torch import nn
from torch.utils.flop_counter import FlopCounterMode

from msdpn_models.blocks.fused import unfused
from msdpn_models.blocks.upproj import reference_unpool


class Profile(NamedTuple):
    """``params``: trainable and frozen parameters (buffers excluded); ``macs``:
    multiply-accumulates of one forward pass (what the paper calls FLOPs)."""

    params: int
    macs: int


def profile_model(
    model: nn.Module, input_size: tuple[int, int] = (228, 304), input_method: str | None = None
) -> Profile:
    """Count ``model``'s params and the MACs of one forward pass at batch 1.

    MACs are FlopCounterMode's flops / 2 (it counts a multiply and an add per MAC), so only
    matrix multiplies and convolutions count; element-wise work (BN, ReLU, CSPN's propagation,
    interpolation) does not, as in the paper's numbers. Convolutions of un-pooled maps are
    counted as written, dense over the zeros (:func:`~msdpn_models.blocks.reference_unpool`),
    which is how the papers count them; the models' forward pass skips the zeros and executes
    fewer MACs (see ``executed_macs``).

    The inputs are made on the model's device: build the model under ``torch.device("meta")``
    to profile big models without allocating or computing anything.

    Args:
        model: called as ``model(rgb (1, 3, H, W), depth (1, 1, H, W))``.
        input_size: (H, W) pixels.
        input_method: ``"rgb"`` passes no depth; ``None`` takes ``model.input_method`` if the
            model has one, else passes a depth image.
    """
    rgb, depth = _probe_inputs(model, input_size, input_method)
    was_training = model.training
    model.eval()
    try:
        with torch.no_grad(), reference_unpool(), FlopCounterMode(display=False) as counter:
            model(rgb, depth)
    finally:
        model.train(was_training)
    params = sum(p.numel() for p in model.parameters())
    return Profile(params=params, macs=counter.get_total_flops() // 2)


def executed_macs(
    model: nn.Module, input_size: tuple[int, int] = (228, 304), input_method: str | None = None
) -> int:
    """MACs the model's forward pass actually executes at batch 1 (zeros of un-pooled maps
    skipped), counted like :func:`profile_model`. It runs the layers unfused
    (:func:`~msdpn_models.blocks.unfused`), as torch's counter sees them: fusing BN, ReLU and
    adds into the convolutions changes none of their MACs."""
    rgb, depth = _probe_inputs(model, input_size, input_method)
    with torch.no_grad(), unfused(), FlopCounterMode(display=False) as counter:
        model(rgb, depth)
    return counter.get_total_flops() // 2


def _probe_inputs(
    model: nn.Module, input_size: tuple[int, int], input_method: str | None
) -> tuple[torch.Tensor, torch.Tensor | None]:
    """Random rgb ``(1, 3, H, W)`` and depth ``(1, 1, H, W)`` (``None`` for ``"rgb"``) on the
    model's device; ``input_method=None`` takes the model's own, else proj-d."""
    method = input_method or getattr(model, "input_method", "proj-d")
    param = next(model.parameters(), None)
    device = param.device if param is not None else torch.device("cpu")
    h, w = input_size
    rgb = torch.rand(1, 3, h, w, device=device)
    return rgb, None if method == "rgb" else torch.rand(1, 1, h, w, device=device)
