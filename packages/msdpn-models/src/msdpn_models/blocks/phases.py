"""The ONNX form of the un-pool convolution: four small convolutions and one DepthToSpace.

:func:`~msdpn_models.blocks.unpool_conv` is a stride-2 transposed convolution, which
onnxruntime's CPU provider computes through col2im, about twice as slow as the same MACs in
plain convolutions. Output pixel (2i + a, 2j + b) of the 'same' k x k convolution of an
un-pooled map meets its non-zeros only through the kernel taps of one parity per axis (for
k = 5: 3x3, 3x2, 2x3 and 2x2 sub-kernels), so each output phase (a, b) is a small convolution
of the map itself, and a DepthToSpace interleaves the four.

The graph is written by hand (an autograd Function's ``symbolic``) rather than traced, so that
each phase is one Conv with its own asymmetric ``pads`` (a traced Pad, shared by the main and
shortcut branches after onnxruntime's common-subexpression pass, is not fused into either
Conv), the ReLU follows its Conv directly (fused), and the phases concatenate in the order a
DCR DepthToSpace reads (no reshapes).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F


def phase_taps(k: int, phase: int) -> tuple[int, int, int]:
    """For output rows 2i + phase of a k-tap 'same' convolution of an un-pooled signal: the
    first kernel tap that meets a non-zero input, and the lowest and highest input offsets."""
    pad = k // 2
    first = next(t for t in range(k) if (phase + t - pad) % 2 == 0)
    last = first + 2 * ((k - 1 - first) // 2)
    return first, (phase + first - pad) // 2, (phase + last - pad) // 2


def phase_unpool_conv(
    x: torch.Tensor,
    weight: torch.Tensor,
    bias: torch.Tensor | None = None,
    size: tuple[int, int] | None = None,
    *,
    relu: bool = False,
) -> torch.Tensor:
    """``relu(conv2d(unpool(x, size), weight, bias, padding=k // 2))``, exported as the module
    docstring says (the crop one Slice of both axes); in PyTorch (which only an export's trace
    runs) a transposed convolution.

    Args:
        x: (B, cin, h, w).
        weight: (cout, cin, k, k), k odd.
        bias: (cout,) or None.
        size: optional (H, W) to crop to, as :func:`~msdpn_models.blocks.unpool`; traced sizes
            stay dynamic in the graph.
        relu: apply ReLU.

    Returns:
        (B, cout, 2h, 2w), or (B, cout, H, W) with ``size``.
    """
    # a Function takes traced sizes as a tensor only (as 0-dim tensors its trace fails)
    crop = None if size is None else torch.stack([torch.as_tensor(n) for n in size])
    return _PhaseConvolutions.apply(x, weight, bias, crop, relu)


class _PhaseConvolutions(torch.autograd.Function):
    @staticmethod
    def forward(ctx, x, weight, bias, crop, relu):  # type: ignore[no-untyped-def, override]
        k = weight.shape[-1]
        kernel = weight.flip(2, 3).transpose(0, 1)
        out = F.conv_transpose2d(x, kernel, bias, stride=2, padding=k // 2, output_padding=1)
        out = F.relu(out) if relu else out
        return out if crop is None else out[:, :, : crop[0], : crop[1]]

    @staticmethod
    def symbolic(g, x, weight, bias, crop, relu):  # type: ignore[no-untyped-def]
        k = weight.type().sizes()[-1]

        def ints(*values: int):  # type: ignore[no-untyped-def]
            return g.op("Constant", value_t=torch.tensor(values, dtype=torch.int64))

        def absent(value) -> bool:  # type: ignore[no-untyped-def]
            return value is None or value.node().mustBeNone()

        with_bias = () if absent(bias) else (bias,)
        phases = []
        for a in (0, 1):
            ta, y0, y1 = phase_taps(k, a)
            for b in (0, 1):
                tb, x0, x1 = phase_taps(k, b)
                # the sub-kernel weight[:, :, ta::2, tb::2], folded to a constant on export (a
                # Slice with steps is not)
                rows = g.op("Gather", weight, ints(*range(ta, k, 2)), axis_i=2)
                sub = g.op("Gather", rows, ints(*range(tb, k, 2)), axis_i=3)
                # output row i reads input rows i + y0 .. i + y1 (y0 <= 0 <= y1)
                conv = g.op("Conv", x, sub, *with_bias, kernel_shape_i=[y1 - y0 + 1, x1 - x0 + 1],
                            pads_i=[-y0, -x0, y1, x1], strides_i=[1, 1])  # fmt: skip
                phases.append(g.op("Relu", conv) if relu else conv)
        # DCR reads channel (2a + b) * cout + c as phase (a, b) of channel c
        out = g.op("DepthToSpace", g.op("Concat", *phases, axis_i=1), blocksize_i=2, mode_s="DCR")
        return out if absent(crop) else g.op("Slice", out, ints(0, 0), crop, ints(2, 3))
