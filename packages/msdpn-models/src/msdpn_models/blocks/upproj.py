"""Laina et al.'s up-projection (UpProj) and Cheng et al.'s skip-concatenating variant (UpProj_Cat).

Both start with a convolution of a 2x un-pooled map, three quarters of which are zeros.
:func:`unpool_conv` computes that convolution without multiplying the zeros, as a stride-2
transposed convolution: the same function (up to float summation order) in a quarter of the
multiply-accumulates. Inside :func:`reference_unpool` it runs as written (un-pool, then a dense
convolution), which is the computation the papers' FLOPs count;
:func:`msdpn_models.complexity.profile_model` counts that.
"""

from __future__ import annotations

import contextlib
import contextvars
from collections.abc import Iterator

import torch
import torch.nn.functional as F
from torch import nn

from msdpn_models.blocks.fused import (
    conv_bn,
    folded,
    frozen,
    frozen_unpool_conv,
    unfused,
    unpool_output_padding,
)
from msdpn_models.blocks.phases import phase_unpool_conv

_REFERENCE = contextvars.ContextVar("msdpn_reference_unpool", default=False)


@contextlib.contextmanager
def reference_unpool() -> Iterator[None]:
    """Within this block, :func:`unpool_conv` un-pools and runs the dense convolution, and every
    layer runs as written (:func:`~msdpn_models.blocks.fused.unfused`)."""
    token = _REFERENCE.set(True)
    try:
        with unfused():
            yield
    finally:
        _REFERENCE.reset(token)


def unpool(x: torch.Tensor, size: tuple[int, int] | None = None) -> torch.Tensor:
    """2x un-pooling: each value goes to the top-left of its 2x2 cell, zeros elsewhere.

    Args:
        x: (B, C, h, w).
        size: optional (H, W) <= (2h, 2w) to crop the result to, keeping the top-left part
            (how Cheng et al. fit odd skip sizes).

    Returns:
        (B, C, 2h, 2w), or (B, C, H, W) when ``size`` is given.
    """
    b, c, h, w = x.shape
    out = x.new_zeros(b, c, 2 * h, 2 * w)
    out[:, :, ::2, ::2] = x
    if size is not None:
        out = out[:, :, : size[0], : size[1]]
    return out


def unpool_conv(
    x: torch.Tensor, weight: torch.Tensor, size: tuple[int, int] | None = None
) -> torch.Tensor:
    """``conv2d(unpool(x, size), weight, padding=k // 2)`` for an odd k x k ``weight`` (no bias).

    Un-pooled row 2i holds x's row i and odd rows are zeros, so output row o of the 'same'
    convolution (padding p = k // 2) is the sum over i of x[i] * weight[2i - o + p]: a stride-2
    transposed convolution of ``x`` itself, whose kernel is ``weight`` flipped (and in/out
    swapped). oneDNN runs it without touching the zeros, k*k*cin*cout MACs per input pixel.
    In an ONNX export the same MACs are four small convolutions instead (see
    :mod:`~msdpn_models.blocks.phases`).

    Args:
        x: (B, cin, h, w).
        weight: (cout, cin, k, k), k odd.
        size: optional (H, W) to crop to (top-left), as :func:`unpool`, with H in {2h - 1, 2h}
            and W in {2w - 1, 2w}: cropping only an all-zero last row or column keeps the
            fast path exact.

    Returns:
        (B, cout, 2h, 2w), or (B, cout, H, W) with ``size``.
    """
    k = weight.shape[-1]
    _check_crop(x, size)
    if _REFERENCE.get():
        return F.conv2d(unpool(x, size), weight, padding=k // 2)
    if torch.onnx.is_in_onnx_export():
        return phase_unpool_conv(x, weight, size=size)
    # the kernel (cin, cout, k, k), channels-last (cin, k, k, cout) in memory, as a 2D
    # transpose, which is also autograd's way back: a 4D permuting copy is 2.5x slower
    cout, cin = weight.shape[:2]
    kernel = weight.flip(2, 3).reshape(cout, -1).t().contiguous()
    kernel = kernel.view(cin, k, k, cout).permute(0, 3, 1, 2)
    if size is None or torch.jit.is_tracing():  # a trace would freeze output_padding at one size
        out = F.conv_transpose2d(x, kernel, stride=2, padding=k // 2, output_padding=1)
        return out if size is None else out[:, :, : size[0], : size[1]]
    # a cropped view would keep the larger map's strides, on which BatchNorm and ReLU take
    # torch's slow strided paths (BN's backward about 20x slower on a CPU)
    pad = unpool_output_padding(x, size)
    return F.conv_transpose2d(x, kernel, stride=2, padding=k // 2, output_padding=pad)


def _check_crop(x: torch.Tensor, size: tuple[int, int] | None) -> None:
    h, w = x.shape[2], x.shape[3]
    if size is not None and not (2 * h - 1 <= size[0] <= 2 * h and 2 * w - 1 <= size[1] <= 2 * w):
        raise ValueError(f"unpool_conv: cannot crop {(2 * h, 2 * w)} to {tuple(size)}")


def unpool_conv_bn(
    x: torch.Tensor,
    conv: nn.Conv2d,
    bn: nn.BatchNorm2d | None = None,
    size: tuple[int, int] | None = None,
    *,
    relu: bool = False,
) -> torch.Tensor:
    """``relu(bn(conv(unpool(x, size))))`` with ``conv`` a 'same' k x k convolution without bias
    (see :func:`unpool_conv`); the BN and the ReLU optional, one oneDNN call where
    :func:`~msdpn_models.blocks.fused.frozen` allows. ``x`` (B, cin, h, w) -> (B, cout, H, W)."""
    if frozen(x, bn):
        _check_crop(x, size)
        return frozen_unpool_conv(x, conv, bn, size or (2 * x.shape[2], 2 * x.shape[3]), relu)
    if torch.onnx.is_in_onnx_export() and not _REFERENCE.get() and not (bn is not None and bn.training):
        _check_crop(x, size)
        # the BN folded and the ReLU applied per phase, where onnxruntime fuses both into the
        # phase convolutions: after the shuffle they would be passes over the full-size map
        return phase_unpool_conv(x, *folded(conv, bn), size, relu=relu)
    out = unpool_conv(x, conv.weight, size)
    if bn is not None:
        out = bn(out)
    return F.relu(out, inplace=True) if relu else out


def _conv_bn(cin: int, cout: int, k: int) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(cin, cout, k, 1, k // 2, bias=False), nn.BatchNorm2d(cout))


class UpProj(nn.Module):
    """Un-pool, then [5x5 conv-BN-ReLU, 3x3 conv-BN] + [5x5 conv-BN] shortcut, added, ReLU.

    ``forward(x (B, cin, h, w), size=None) -> (B, cout, 2h, 2w)`` (or ``size``, see :func:`unpool`).
    """

    def __init__(self, cin: int, cout: int) -> None:
        super().__init__()
        self.conv1 = _conv_bn(cin, cout, 5)
        self.conv2 = _conv_bn(cout, cout, 3)
        self.shortcut = _conv_bn(cin, cout, 5)

    def forward(self, x: torch.Tensor, size: tuple[int, int] | None = None) -> torch.Tensor:
        main = unpool_conv_bn(x, *self.conv1, size, relu=True)
        short = unpool_conv_bn(x, *self.shortcut, size)
        return conv_bn(main, *self.conv2, relu=True, residual=short)


class UpProjCat(nn.Module):
    """Cheng et al.'s UpProj_Cat: UpProj whose main branch concatenates an encoder skip.

    Un-pool and crop to the skip's size, then 5x5 conv-BN-ReLU, concatenate the skip,
    3x3 conv (2 cout -> cout)-BN-ReLU, 3x3 conv-BN; plus a 5x5 conv-BN shortcut of the
    un-pooled input; added, ReLU.

    ``forward(x (B, cin, h, w), skip (B, cout, H, W)) -> (B, cout, H, W)``, H <= 2h, W <= 2w.
    """

    def __init__(self, cin: int, cout: int) -> None:
        super().__init__()
        self.conv1 = _conv_bn(cin, cout, 5)
        self.fuse = _conv_bn(2 * cout, cout, 3)
        self.conv2 = _conv_bn(cout, cout, 3)
        self.shortcut = _conv_bn(cin, cout, 5)

    def forward(self, x: torch.Tensor, skip: torch.Tensor) -> torch.Tensor:
        size = (skip.shape[2], skip.shape[3])
        main = unpool_conv_bn(x, *self.conv1, size, relu=True)
        short = unpool_conv_bn(x, *self.shortcut, size)
        out = conv_bn(torch.cat((main, skip), dim=1), *self.fuse, relu=True)
        return conv_bn(out, *self.conv2, relu=True, residual=short)
