"""``example-unet``: a three-level U-Net, small enough to train on a laptop CPU.

It shows what a model must do to plug into msdpn: take every input method, add its output to
``ref-d`` as a residual (Eq. 5 of the paper), accept any input size, and normalise RGB itself.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

_IMAGENET_MEAN = (0.485, 0.456, 0.406)
_IMAGENET_STD = (0.229, 0.224, 0.225)


def _conv_bn_relu(in_ch: int, out_ch: int, stride: int = 1) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(in_ch, out_ch, 3, stride=stride, padding=1, bias=False),
        nn.BatchNorm2d(out_ch),
        nn.ReLU(inplace=True),
    )


class ExampleUNet(nn.Module):
    """Encoder 1, 1/2, 1/4 of the input; decoder back up with skips; a 3x3 depth head.

    Args:
        input_method: ``"rgb"`` (3 input channels), ``"proj-d"`` or ``"ref-d"`` (4: RGB and the
            depth image).
        width: channels at full resolution; doubled at each level down.
        depth_scale: metres; the depth input is divided by it so the network sees values near 1.
    """

    def __init__(self, input_method: str = "proj-d", width: int = 16,
                 depth_scale: float = 10.0) -> None:
        super().__init__()
        if input_method not in ("rgb", "proj-d", "ref-d"):
            raise ValueError(f"example-unet: unknown input_method {input_method!r}")
        self.input_method = input_method
        self.depth_scale = depth_scale
        in_ch = 3 if input_method == "rgb" else 4
        self.enc0 = _conv_bn_relu(in_ch, width)
        self.enc1 = _conv_bn_relu(width, 2 * width, stride=2)
        self.enc2 = _conv_bn_relu(2 * width, 4 * width, stride=2)
        self.dec1 = _conv_bn_relu(6 * width, 2 * width)
        self.dec0 = _conv_bn_relu(3 * width, width)
        self.head = nn.Conv2d(width, 1, 3, padding=1)
        self.register_buffer("mean", torch.tensor(_IMAGENET_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(_IMAGENET_STD).view(1, 3, 1, 1), persistent=False)

    def forward(self, rgb: torch.Tensor, depth: torch.Tensor | None = None) -> torch.Tensor:
        """Predict depth.

        Args:
            rgb: ``(B, 3, H, W)`` in [0, 1]; any H and W.
            depth: ``(B, 1, H, W)`` metres, 0 = no value: proj-d or ref-d. Ignored (may be None)
                for ``input_method="rgb"``.

        Returns:
            ``(B, 1, H, W)`` metres. For ``ref-d``: ``depth`` plus the predicted residual.
        """
        x = (rgb - self.mean) / self.std
        if self.input_method != "rgb":
            if depth is None:
                raise ValueError(f"example-unet ({self.input_method}) needs a depth image")
            x = torch.cat([x, depth / self.depth_scale], dim=1)
        e0 = self.enc0(x)
        e1 = self.enc1(e0)
        e2 = self.enc2(e1)
        # Upsampling to the skip's own size (not by x2) is what makes odd sizes work.
        d1 = self.dec1(torch.cat([_resize_like(e2, e1), e1], dim=1))
        d0 = self.dec0(torch.cat([_resize_like(d1, e0), e0], dim=1))
        out = self.head(d0)
        if self.input_method == "ref-d":
            return depth + out  # Eq. 5: the network predicts the residual to ref-d, in metres
        return F.softplus(out)  # positive metres

    @torch.inference_mode()
    def predict(self, rgb: torch.Tensor, depth: torch.Tensor | None = None) -> torch.Tensor:
        """Inference in eval mode: rgb ``(B, 3, H, W)`` in [0, 1], depth ``(B, 1, H, W)`` m
        -> ``(B, 1, H, W)`` m. Restores the training mode afterwards."""
        was_training = self.training
        self.eval()
        try:
            return self(rgb, depth)
        finally:
            self.train(was_training)


def _resize_like(x: torch.Tensor, like: torch.Tensor) -> torch.Tensor:
    return F.interpolate(x, size=like.shape[-2:], mode="bilinear", align_corners=False)
