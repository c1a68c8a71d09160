"""What every built-in model shares: input checks, ImageNet normalisation, the ref-d residual rule."""

from __future__ import annotations

import abc

import torch
from msdpn_core.inputs import INPUT_METHODS
from torch import nn

from msdpn_models.blocks.bins import BinHead

#: ImageNet statistics the encoders were pre-trained with (RGB in [0, 1])
IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


class DepthModel(nn.Module, abc.ABC):
    """Base of the built-in models: ``model(rgb, depth=None, **extra) -> (B, 1, H, W)`` metres.

    The network sees the ImageNet-normalised RGB, concatenated with the depth image in metres
    for ``"proj-d"`` and ``"ref-d"`` (4 channels), or RGB alone for ``"rgb"`` (3 channels).
    For ``"ref-d"`` the network's output is a residual added to the ref-d input (Eq. 5).

    Subclasses implement :meth:`_forward`. Keywords a model does not use are ignored, so a
    caller can pass the same extras (e.g. ``sparse=``) to every model. The network runs on a
    channels-last copy of its input: oneDNN's convolutions read and write that layout directly.
    """

    #: subclasses that add the reference themselves (before a refinement step) set this
    adds_reference: bool = False

    def __init__(self, input_method: str) -> None:
        super().__init__()
        if input_method not in INPUT_METHODS:
            raise ValueError(
                f"input_method must be one of {list(INPUT_METHODS)}, got {input_method!r}"
            )
        self.input_method = input_method
        self.in_channels = 3 if input_method == "rgb" else 4
        # fixed, not learnt and not saved: part of the model's definition
        self.register_buffer(
            "rgb_mean", torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1), persistent=False
        )
        self.register_buffer(
            "rgb_std", torch.tensor(IMAGENET_STD).view(1, 3, 1, 1), persistent=False
        )

    def forward(
        self,
        rgb: torch.Tensor,
        depth: torch.Tensor | None = None,
        *,
        return_logits: bool = False,
        **extra: torch.Tensor,
    ) -> torch.Tensor | list[torch.Tensor] | tuple[torch.Tensor | list[torch.Tensor], torch.Tensor]:
        """Predict depth.

        Args:
            rgb: (B, 3, H, W) float in [0, 1]; any H, W.
            depth: (B, 1, H, W) metres, 0 = no value: the proj-d or ref-d image. Required for
                those input methods, ignored for ``"rgb"``.
            return_logits: also return the bin logits (B, K, H, W) of a model with a bin head
                (for Liao et al.'s classification loss).
            **extra: model-specific inputs, e.g. ``sparse`` (B, 1, H, W) metres for cheng-cspn,
                or flags such as msdpn's ``return_stages``.

        Returns:
            (B, 1, H, W) depth in metres, or ``(depth, logits)`` with ``return_logits``; a
            model whose :meth:`_forward` returns a list of depths (msdpn's ``return_stages``)
            returns that list in place of ``depth``, the ref-d rule applied to each.
        """
        x = self._input(rgb, depth)
        reference = depth if self.input_method == "ref-d" else None
        out = self._forward(x, reference=reference, **extra)
        out, logits = out if isinstance(out, tuple) else (out, None)
        if reference is not None and not self.adds_reference:
            out = [o + reference for o in out] if isinstance(out, list) else out + reference
        if return_logits:
            if logits is None:
                raise ValueError(f"{type(self).__name__} has no bin head, so no logits to return")
            return out, logits
        return out

    @property
    def bin_centres(self) -> torch.Tensor:
        """(K,) bin centres of the model's bin head, metres (residuals for ref-d, else depths).

        Raises AttributeError for a model without a bin head.
        """
        for module in self.modules():
            if isinstance(module, BinHead):
                return module.centres
        raise AttributeError(f"{type(self).__name__} has no bin head")

    @torch.inference_mode()
    def predict(
        self, rgb: torch.Tensor, depth: torch.Tensor | None = None, **extra: torch.Tensor
    ) -> torch.Tensor:
        """Predict depth for inference: eval mode (restored afterwards), no autograd.

        Args:
            rgb: (B, 3, H, W) float in [0, 1]; any H, W.
            depth: (B, 1, H, W) metres, 0 = no value (the proj-d or ref-d image; None for "rgb").
            **extra: model-specific inputs, e.g. ``sparse`` (B, 1, H, W) metres for cheng-cspn.

        Returns:
            (B, 1, H, W) depth in metres.
        """
        was_training = self.training
        self.eval()
        try:
            return self(rgb, depth, **extra)
        finally:
            self.train(was_training)

    def _input(self, rgb: torch.Tensor, depth: torch.Tensor | None) -> torch.Tensor:
        if rgb.dim() != 4 or rgb.shape[1] != 3:
            raise ValueError(f"rgb must be (B, 3, H, W), got {tuple(rgb.shape)}")
        x = (rgb - self.rgb_mean) / self.rgb_std
        if self.input_method != "rgb":
            if depth is None:
                raise ValueError(
                    f"input_method {self.input_method!r} needs a depth image (B, 1, H, W)"
                )
            b, _, h, w = rgb.shape
            if tuple(depth.shape) != (b, 1, h, w):
                raise ValueError(
                    f"depth must be {(b, 1, h, w)} to match rgb, got {tuple(depth.shape)}"
                )
            x = torch.cat((x, depth.to(x.dtype)), dim=1)
        return x.contiguous(memory_format=torch.channels_last)

    @abc.abstractmethod
    def _forward(
        self, x: torch.Tensor, reference: torch.Tensor | None, **extra: torch.Tensor
    ) -> torch.Tensor | list[torch.Tensor] | tuple[torch.Tensor | list[torch.Tensor], torch.Tensor]:
        """The network on ``x`` (B, in_channels, H, W): (B, 1, H, W), or a list of such
        (e.g. every stage's), optionally with logits (B, K, H, W); ``reference`` (B, 1, H, W)
        metres is ref-d (else None)."""
