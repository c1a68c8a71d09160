"""Laina et al.'s up-projection (UpProj) and Cheng et al.'s skip-concatenating variant (UpProj_Cat).

Both start with a convolution of a 2x un-pooled map, three quarters of which are zeros.
:func:`unpool_conv` computes that convolution without multiplying the zeros: the result is
the same (up to float summation order), in about a quarter of the multiply-accumulates. Inside
:func:`reference_unpool` it runs as written (un-pool, then a dense convolution), which is the
computation the papers' FLOPs count; :func:`msdpn_models.profile.profile_model` counts that.
"""

from __future__ import annotations

import contextlib
import contextvars
from collections.abc import Iterator

import torch
import torch.nn.functional as F
from torch import nn

_REFERENCE = contextvars.ContextVar("msdpn_reference_unpool", default=False)


@contextlib.contextmanager
def reference_unpool() -> Iterator[None]:
    """Within this block, :func:`unpool_conv` un-pools and runs the dense convolution."""
    token = _REFERENCE.set(True)
    try:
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


def _phase_taps(k: int, phase: int) -> tuple[int, int, int]:
    """For output rows 2i + phase of a k-tap 'same' convolution of an un-pooled signal: the
    first kernel tap that meets a non-zero input, and the lowest and highest input offsets."""
    pad = k // 2
    first = next(t for t in range(k) if (phase + t - pad) % 2 == 0)
    last = first + 2 * ((k - 1 - first) // 2)
    return first, (phase + first - pad) // 2, (phase + last - pad) // 2


def phase_kernels(weight: torch.Tensor) -> list[torch.Tensor]:
    """The four sub-kernels of :func:`unpool_conv` for output phases (0,0), (0,1), (1,0), (1,1)."""
    k = weight.shape[-1]
    return [
        weight[:, :, _phase_taps(k, a)[0] :: 2, _phase_taps(k, b)[0] :: 2].contiguous()
        for a in (0, 1)
        for b in (0, 1)
    ]


class PhaseKernelCache:
    """Keeps :func:`phase_kernels` of a module's weights while they do not change.

    Used only where no gradient is recorded and nothing is traced (inference): slicing and
    concatenating big 5x5 weights on every call costs more than some of the convolutions.
    """

    def __init__(self) -> None:
        self._key: tuple | None = None
        self._kernels: list[torch.Tensor] = []

    def get(self, *weights: torch.Tensor) -> list[torch.Tensor] | None:
        """The kernels of ``torch.cat(weights)``, or None when they must be rebuilt per call."""
        if torch.jit.is_tracing() or (
            torch.is_grad_enabled() and any(w.requires_grad for w in weights)
        ):
            return None
        key = (
            torch.is_inference_mode_enabled(),
            *((w.data_ptr(), w._version, w.shape) for w in weights),
        )
        if key != self._key:
            self._kernels = phase_kernels(torch.cat(weights))
            self._key = key
        return self._kernels


def unpool_conv(
    x: torch.Tensor,
    weight: torch.Tensor,
    size: tuple[int, int] | None = None,
    kernels: list[torch.Tensor] | None = None,
) -> torch.Tensor:
    """``conv2d(unpool(x, size), weight, padding=k // 2)`` for an odd k x k ``weight`` (no bias).

    Output pixel (2i + a, 2j + b) only meets the un-pooled map's non-zeros through the kernel
    taps of one parity, so the result is four small convolutions of ``x`` itself (for k = 5:
    3x3, 3x2, 2x3 and 2x2 kernels), interleaved with ``pixel_shuffle``.

    Args:
        x: (B, cin, h, w).
        weight: (cout, cin, k, k), k in {3, 5}.
        size: optional (H, W) to crop to (top-left), as :func:`unpool`, with H in {2h - 1, 2h}
            and W in {2w - 1, 2w}: cropping only an all-zero last row or column keeps the
            fast path exact.

        kernels: ``phase_kernels(weight)`` if already at hand; ``weight`` then only gives k
            (and is what the reference path would use, so pass kernels only outside
            :func:`reference_unpool`).

    Returns:
        (B, cout, 2h, 2w), or (B, cout, H, W) with ``size``.
    """
    k = weight.shape[-1]
    h, w = x.shape[2], x.shape[3]
    if size is not None and not (2 * h - 1 <= size[0] <= 2 * h and 2 * w - 1 <= size[1] <= 2 * w):
        raise ValueError(f"unpool_conv: cannot crop {(2 * h, 2 * w)} to {tuple(size)}")
    if _REFERENCE.get():
        return F.conv2d(unpool(x, size), weight, padding=k // 2)
    if kernels is None:
        kernels = phase_kernels(weight)
    padded = F.pad(x, (1, 1, 1, 1))
    phases = []
    for a in (0, 1):
        _, y0, y1 = _phase_taps(k, a)
        for b in (0, 1):
            _, x0, x1 = _phase_taps(k, b)
            # input rows i + y0 .. i + y1 for every output row i; bounds relative to the ends
            window = padded[:, :, 1 + y0 : (y1 - 1) or None, 1 + x0 : (x1 - 1) or None]
            phases.append(F.conv2d(window, kernels[2 * a + b]))
    out = torch.stack(phases, dim=2).flatten(1, 2)  # channel c * 4 + 2a + b
    out = F.pixel_shuffle(out, 2)
    if size is not None:
        out = out[:, :, : size[0], : size[1]]
    return out


def _conv_bn(cin: int, cout: int, k: int) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(cin, cout, k, 1, k // 2, bias=False), nn.BatchNorm2d(cout))


class UpProj(nn.Module):
    """Un-pool, then [5x5 conv-BN-ReLU, 3x3 conv-BN] + [5x5 conv-BN] shortcut, added, ReLU.

    ``forward(x (B, cin, h, w), size=None) -> (B, cout, 2h, 2w)`` (or ``size``, see :func:`unpool`).
    The two 5x5 convolutions of the un-pooled map run as one :func:`unpool_conv`.
    """

    def __init__(self, cin: int, cout: int) -> None:
        super().__init__()
        self.conv1 = _conv_bn(cin, cout, 5)
        self.conv2 = _conv_bn(cout, cout, 3)
        self.shortcut = _conv_bn(cin, cout, 5)
        self.relu = nn.ReLU(inplace=True)
        self._kernels = PhaseKernelCache()

    def forward(self, x: torch.Tensor, size: tuple[int, int] | None = None) -> torch.Tensor:
        main, short = _unpooled_pair(x, self.conv1, self.shortcut, size, self._kernels)
        out = self.conv2(self.relu(main))
        return self.relu(out + short)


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
        self.relu = nn.ReLU(inplace=True)
        self._kernels = PhaseKernelCache()

    def forward(self, x: torch.Tensor, skip: torch.Tensor) -> torch.Tensor:
        size = (skip.shape[2], skip.shape[3])
        main, short = _unpooled_pair(x, self.conv1, self.shortcut, size, self._kernels)
        out = torch.cat((self.relu(main), skip), dim=1)
        out = self.conv2(self.relu(self.fuse(out)))
        return self.relu(out + short)


def _unpooled_pair(
    x: torch.Tensor,
    first: nn.Sequential,
    second: nn.Sequential,
    size: tuple[int, int] | None,
    cache: PhaseKernelCache,
) -> tuple[torch.Tensor, torch.Tensor]:
    """BN(conv(unpool(x))) for two conv-BN pairs that share the un-pooled input, in one pass."""
    cout = first[0].out_channels
    w1, w2 = first[0].weight, second[0].weight
    kernels = None if _REFERENCE.get() else cache.get(w1, w2)
    both = unpool_conv(x, torch.cat((w1, w2)) if kernels is None else w1, size, kernels)
    return first[1](both[:, :cout]), second[1](both[:, cout:])
