"""Frozen convolutions: eager CPU inference with BN folded, weights prepacked and ReLU fused.

In inference, a conv-BN(-ReLU) layer, with the residual add of a ResNet or UpProj block, is a
single oneDNN primitive: BN folds into the convolution's weight and bias, and oneDNN's post-ops
apply the add and the ReLU before the output is written. Repacking a weight into oneDNN's
blocked layout on every call is what makes batch-1 layers with big kernels and small maps (a
ResNet's layer4, UpProj 512 -> 256) slow in eager PyTorch, so the folded weights are packed once
and kept per convolution until a weight, a BN statistic or the input shape changes.

This runs only where nothing can notice the difference but the speed: autograd off, BN in
eval mode, float32 on a CPU with oneDNN and no autocast (whose bf16 the packed fp32 primitives
would silently drop), not tracing (TorchScript and ONNX exports record the
plain layers), outside :func:`unfused` and :func:`~msdpn_models.blocks.reference_unpool`.
Everywhere else :func:`conv_bn` runs the layers as written. The packed weights are a second copy
of the model's convolution weights.

The oneDNN calls are private PyTorch operators (``torch.ops.mkldnn._convolution_pointwise``
and its kin, :data:`FUSED_OPS`); a torch build without one of them runs the layers as written,
saying so in one log line.
"""

from __future__ import annotations

import contextlib
import contextvars
import functools
import logging
import weakref
from collections.abc import Iterator

import torch
import torch.nn.functional as F
from torch import nn

#: The private oneDNN operators (and overloads) the frozen path calls.
FUSED_OPS = (
    "_convolution_pointwise", "_convolution_pointwise.binary", "_convolution_transpose_pointwise",
    "_reorder_convolution_weight", "_reorder_convolution_transpose_weight",
)
_log = logging.getLogger(__name__)
_UNFUSED = contextvars.ContextVar("msdpn_unfused", default=False)
#: conv module -> (stamp of what the packed weight was made from, packed weight, bias)
_PACKED: weakref.WeakKeyDictionary[nn.Module, tuple[tuple, torch.Tensor, torch.Tensor | None]] = (
    weakref.WeakKeyDictionary()
)


@contextlib.contextmanager
def unfused() -> Iterator[None]:
    """Within this block every layer runs as written (conv, BN, add, ReLU), as in training."""
    token = _UNFUSED.set(True)
    try:
        yield
    finally:
        _UNFUSED.reset(token)


@functools.cache
def fused_ops_available() -> bool:
    """Whether this torch has every operator of :data:`FUSED_OPS` (said once, if not)."""
    missing = []
    for name in FUSED_OPS:
        op = torch.ops.mkldnn
        for part in name.split("."):
            op = getattr(op, part, None)
        if op is None:
            missing.append(name)
    if missing:
        _log.warning("msdpn: torch %s has no torch.ops.mkldnn.%s; frozen convolutions run as plain "
                     "PyTorch layers", torch.__version__, ", ".join(missing))
    return not missing


def frozen(x: torch.Tensor, *bns: nn.BatchNorm2d | None) -> bool:
    """Whether convolutions of ``x`` (followed by ``bns``) may run frozen (module docstring)."""
    return (
        not _UNFUSED.get()
        and not torch.is_grad_enabled()
        and x.device.type == "cpu"
        and x.dtype == torch.float32
        and torch.backends.mkldnn.is_available()
        and torch.backends.mkldnn.enabled
        and not torch.is_autocast_enabled("cpu")
        and not torch.jit.is_tracing()
        and not any(bn is not None and bn.training for bn in bns)
        and fused_ops_available()
    )


def conv_bn(
    x: torch.Tensor,
    conv: nn.Conv2d,
    bn: nn.BatchNorm2d | None = None,
    *,
    relu: bool = False,
    residual: torch.Tensor | None = None,
) -> torch.Tensor:
    """``relu(bn(conv(x)) + residual)``, the BN, the residual and the ReLU each optional.

    Args:
        x: (B, cin, h, w).
        conv: a zero-padded convolution.
        bn: the BatchNorm2d on its output, or None.
        relu: apply ReLU last.
        residual: (B, cout, h', w') added before the ReLU, the shape of the conv's output.

    Returns:
        (B, cout, h', w'); one oneDNN call where :func:`frozen` allows.
    """
    if frozen(x, bn):
        weight, bias = _packed(conv, bn, x, transposed=None)
        return _pointwise(x, weight, bias, conv, relu, residual)
    out = conv(x)
    if bn is not None:
        out = bn(out)
    if residual is not None:
        out = out + residual
    return F.relu(out, inplace=True) if relu else out


def unpool_output_padding(x: torch.Tensor, size: tuple[int, int]) -> tuple[int, int]:
    """The ``output_padding`` (0 or 1 per axis) of a stride-2 'same' transposed convolution of
    ``x`` (B, C, h, w) with an odd kernel that ends at ``size`` (H, W), H in {2h - 1, 2h} and W in
    {2w - 1, 2w}: the un-pooled map cropped without a cropped view."""
    return size[0] - 2 * x.shape[2] + 1, size[1] - 2 * x.shape[3] + 1


def frozen_unpool_conv(
    x: torch.Tensor,
    conv: nn.Conv2d,
    bn: nn.BatchNorm2d | None,
    size: tuple[int, int],
    relu: bool = False,
) -> torch.Tensor:
    """Frozen ``relu(bn(unpool_conv(x, conv.weight, size)))``: the transposed convolution of
    :func:`~msdpn_models.blocks.unpool_conv`, with ``output_padding`` choosing the crop.

    Only where :func:`frozen` allows. ``x`` (B, cin, h, w); ``size`` (H, W) with H in
    {2h - 1, 2h}, W in {2w - 1, 2w}; returns (B, cout, H, W).
    """
    output_padding = unpool_output_padding(x, size)
    weight, bias = _packed(conv, bn, x, transposed=output_padding)
    pad = conv.kernel_size[0] // 2
    out = torch.ops.mkldnn._convolution_transpose_pointwise(
        x, weight, bias, [pad, pad], list(output_padding), [2, 2], [1, 1], 1, "none", [], ""
    )
    # a separate in-place ReLU: as a post-op, oneDNN 3.x's strided deconvolution ran 2-4x slower
    return out.relu_() if relu else out


def folded(conv: nn.Conv2d, bn: nn.BatchNorm2d | None) -> tuple[torch.Tensor, torch.Tensor | None]:
    """``conv``'s weight (cout, cin, k, k) and bias (cout,) with ``bn`` (in eval mode) folded in:
    ``bn(conv(x)) == conv2d(x, weight, bias)`` with ``conv``'s geometry."""
    weight, bias = conv.weight, conv.bias
    if bn is None:
        return weight, bias
    scale = bn.weight / torch.sqrt(bn.running_var + bn.eps)
    shift = bn.bias - bn.running_mean * scale
    return weight * scale.view(-1, 1, 1, 1), shift if bias is None else bias * scale + shift


def _pointwise(
    x: torch.Tensor,
    weight: torch.Tensor,
    bias: torch.Tensor | None,
    conv: nn.Conv2d,
    relu: bool,
    residual: torch.Tensor | None,
) -> torch.Tensor:
    geometry = (list(conv.padding), list(conv.stride), list(conv.dilation), conv.groups)
    if residual is None:
        return torch.ops.mkldnn._convolution_pointwise(
            x, weight, bias, *geometry, "relu" if relu else "none", [], ""
        )
    return torch.ops.mkldnn._convolution_pointwise.binary(
        x, residual, weight, bias, *geometry, "add", None, "relu" if relu else None, [], None
    )


def _packed(
    conv: nn.Conv2d,
    bn: nn.BatchNorm2d | None,
    x: torch.Tensor,
    transposed: tuple[int, int] | None,
) -> tuple[torch.Tensor, torch.Tensor | None]:
    """``conv``'s weight and bias with ``bn`` folded in, in the layout oneDNN picks for ``x``'s
    shape; for ``transposed=output_padding``, those of the stride-2 transposed convolution."""
    sources = [conv.weight, conv.bias]
    if bn is not None:
        sources += [bn.weight, bn.bias, bn.running_mean, bn.running_var]
    sources = [t for t in sources if t is not None]
    # inference tensors keep no version counter: their packed weights are not kept
    keep = not any(t.is_inference() for t in sources)
    stamp = (tuple(x.shape), transposed, *((t.data_ptr(), t._version) for t in sources if keep))
    entry = _PACKED.get(conv)
    if keep and entry is not None and entry[0] == stamp:
        return entry[1], entry[2]
    weight, bias = folded(conv, bn)
    weight = weight.detach()
    if transposed is None:
        geometry = (list(conv.padding), list(conv.stride), list(conv.dilation), conv.groups)
        packed = torch.ops.mkldnn._reorder_convolution_weight(weight, *geometry, list(x.shape))
    else:
        pad = conv.kernel_size[0] // 2
        flipped = weight.flip(2, 3).transpose(0, 1).contiguous()  # (cin, cout, k, k)
        packed = torch.ops.mkldnn._reorder_convolution_transpose_weight(
            flipped, [pad, pad], list(transposed), [2, 2], [1, 1], 1, list(x.shape)
        )
    bias = None if bias is None else bias.detach().contiguous()
    if keep:
        _PACKED[conv] = (stamp, packed, bias)
    return packed, bias
