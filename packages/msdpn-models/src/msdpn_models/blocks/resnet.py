"""ResNet-18/34/50 encoders (no avgpool, no fc) with torchvision's state_dict keys.

The module tree mirrors ``torchvision.models.resnet`` (``conv1``, ``bn1``, ``layer1.0.conv1``,
``layer1.0.downsample.0`` ...), so an ImageNet checkpoint saved by torchvision loads with
:func:`load_imagenet_weights` without torchvision installed.
"""

from __future__ import annotations

import math
from pathlib import Path

import torch
from torch import nn

from msdpn_models.blocks.fused import conv_bn

#: name -> (block type, blocks per stage)
_LAYOUTS: dict[str, tuple[str, tuple[int, int, int, int]]] = {
    "resnet18": ("basic", (2, 2, 2, 2)),
    "resnet34": ("basic", (3, 4, 6, 3)),
    "resnet50": ("bottleneck", (3, 4, 6, 3)),
}


class BasicBlock(nn.Module):
    """Two 3x3 conv-BN layers with an identity (or 1x1 conv-BN) shortcut."""

    expansion = 1

    def __init__(self, inplanes: int, planes: int, stride: int = 1) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(inplanes, planes, 3, stride, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(planes)
        self.conv2 = nn.Conv2d(planes, planes, 3, 1, 1, bias=False)
        self.bn2 = nn.BatchNorm2d(planes)
        self.downsample = _downsample(inplanes, planes * self.expansion, stride)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        identity = x if self.downsample is None else conv_bn(x, *self.downsample)
        out = conv_bn(x, self.conv1, self.bn1, relu=True)
        return conv_bn(out, self.conv2, self.bn2, relu=True, residual=identity)


class Bottleneck(nn.Module):
    """1x1 - 3x3 (strided, as torchvision's v1.5) - 1x1 conv-BN layers with a shortcut."""

    expansion = 4

    def __init__(self, inplanes: int, planes: int, stride: int = 1) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(inplanes, planes, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(planes)
        self.conv2 = nn.Conv2d(planes, planes, 3, stride, 1, bias=False)
        self.bn2 = nn.BatchNorm2d(planes)
        self.conv3 = nn.Conv2d(planes, planes * self.expansion, 1, bias=False)
        self.bn3 = nn.BatchNorm2d(planes * self.expansion)
        self.downsample = _downsample(inplanes, planes * self.expansion, stride)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        identity = x if self.downsample is None else conv_bn(x, *self.downsample)
        out = conv_bn(x, self.conv1, self.bn1, relu=True)
        out = conv_bn(out, self.conv2, self.bn2, relu=True)
        return conv_bn(out, self.conv3, self.bn3, relu=True, residual=identity)


def _downsample(inplanes: int, outplanes: int, stride: int) -> nn.Sequential | None:
    if stride == 1 and inplanes == outplanes:
        return None
    return nn.Sequential(
        nn.Conv2d(inplanes, outplanes, 1, stride, bias=False), nn.BatchNorm2d(outplanes)
    )


class ResNetEncoder(nn.Module):
    """A torchvision-layout ResNet without its average pooling and classifier.

    Args:
        arch: ``"resnet18"``, ``"resnet34"`` or ``"resnet50"``.
        in_channels: input channels of the 7x7 stem (3 for RGB, 4 for RGB + depth, 1 for a
            depth map).

    :meth:`forward` returns the five feature maps a U-Net decoder needs, for an input
    ``(B, in_channels, H, W)``:

    ``[stem (B, 64, H/2, W/2), layer1 (B, c1, H/4, W/4), layer2 (B, c2, H/8, W/8),
    layer3 (B, c3, H/16, W/16), layer4 (B, c4, H/32, W/32)]``, sizes rounded up;
    ``c1..c4`` = :attr:`channels` [1:] (64, 128, 256, 512 for ResNet-18/34;
    256, 512, 1024, 2048 for ResNet-50). The stem feature is taken after ReLU, before max-pooling.
    """

    def __init__(self, arch: str = "resnet18", in_channels: int = 3) -> None:
        super().__init__()
        if arch not in _LAYOUTS:
            raise ValueError(f"unknown ResNet {arch!r}; choose one of {sorted(_LAYOUTS)}")
        kind, counts = _LAYOUTS[arch]
        block = BasicBlock if kind == "basic" else Bottleneck
        self.arch = arch
        self.in_channels = in_channels
        self.conv1 = nn.Conv2d(in_channels, 64, 7, 2, 3, bias=False)
        self.bn1 = nn.BatchNorm2d(64)
        self.maxpool = nn.MaxPool2d(3, 2, 1)
        inplanes = 64
        layers = []
        for i, (planes, count) in enumerate(zip((64, 128, 256, 512), counts, strict=True)):
            blocks = []
            for j in range(count):
                blocks.append(block(inplanes, planes, 2 if (i > 0 and j == 0) else 1))
                inplanes = planes * block.expansion
            layers.append(nn.Sequential(*blocks))
        self.layer1, self.layer2, self.layer3, self.layer4 = layers
        #: channels of the five features returned by :meth:`forward`
        self.channels: tuple[int, ...] = (64, *(p * block.expansion for p in (64, 128, 256, 512)))
        _init_weights(self)

    def forward(
        self, x: torch.Tensor, inject: list[torch.Tensor | None] | None = None
    ) -> list[torch.Tensor]:
        """Encode ``x`` (B, in_channels, H, W) into the five features (see the class docstring).

        Args:
            inject: optional additive terms at the inputs of ``layer1..layer4`` (CSFA, Eq. 3):
                ``inject[k]`` is added to feature ``k`` (stem, layer1, layer2, layer3) before it
                enters the next block. The returned feature ``k`` includes the addition.
        """
        feats = [conv_bn(x, self.conv1, self.bn1, relu=True)]
        layers = (self.layer1, self.layer2, self.layer3, self.layer4)
        for k, layer in enumerate(layers):
            if inject is not None and inject[k] is not None:
                feats[k] = feats[k] + inject[k]
            h = self.maxpool(feats[k]) if k == 0 else feats[k]
            feats.append(layer(h))
        return feats


def _init_weights(module: nn.Module) -> None:
    """He (fan-out) init for convs and unit/zero BN, as torchvision initialises a ResNet."""
    for m in module.modules():
        if isinstance(m, nn.Conv2d):
            nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="relu")
        elif isinstance(m, nn.BatchNorm2d):
            nn.init.ones_(m.weight)
            nn.init.zeros_(m.bias)


def load_imagenet_weights(
    encoder: ResNetEncoder,
    path: str | Path,
    stem: str = "rgb",
    generator: torch.Generator | None = None,
) -> None:
    """Load a torchvision ImageNet checkpoint (``.pth`` state_dict or ``.safetensors``) into ``encoder``.

    ``fc.*`` is dropped. All other keys must match the encoder's exactly (strict load), so a
    checkpoint of another depth fails loudly.

    The 7x7 stem depends on ``encoder.in_channels``:

    - 3 channels: loaded as is.
    - 4 channels (RGB + depth), ``stem="rgb"`` (default): the checkpoint's RGB filters fill input
      channels 0-2 and ``bn1`` is loaded; the depth channel's filter is drawn as sparse-to-dense
      initialises its (new) stem, normal(0, sqrt(2 / n)) with n = 7 * 7 * 64.
    - any other count, or ``stem="reinit"``: the stem (``conv1`` and ``bn1``) is not loaded and
      keeps sparse-to-dense's initialisation: conv normal(0, sqrt(2 / n)), BN weight 1, bias 0.
      This is what sparse-to-dense (Ma and Karaman, ICRA 2018) does for every non-RGB input.

    Args:
        encoder: the encoder to fill in place.
        path: the checkpoint file.
        stem: ``"rgb"`` or ``"reinit"``, see above.
        generator: random generator for the freshly drawn stem weights (reproducibility).
    """
    if stem not in ("rgb", "reinit"):
        raise ValueError(f"stem must be 'rgb' or 'reinit', got {stem!r}")
    path = Path(path)
    if path.suffix == ".safetensors":
        from safetensors.torch import load_file

        state = load_file(str(path))
    else:
        state = torch.load(path, map_location="cpu", weights_only=True)
    if not isinstance(state, dict):
        raise ValueError(f"{path}: expected a state_dict, got {type(state).__name__}")
    state = {k: v for k, v in state.items() if not k.startswith("fc.")}
    own = encoder.state_dict()
    # checkpoints older than torch 0.4.1 have no BN step counters
    for key in own:
        if key.endswith("num_batches_tracked"):
            state.setdefault(key, own[key])
    keep_stem = encoder.in_channels == 3 or (encoder.in_channels == 4 and stem == "rgb")
    std = math.sqrt(2.0 / (7 * 7 * 64))
    if encoder.in_channels != 3:
        rgb = state.pop("conv1.weight", None)
        weight = torch.empty_like(own["conv1.weight"]).normal_(0.0, std, generator=generator)
        if keep_stem:
            if rgb is None or rgb.shape[1] != 3:
                raise ValueError(f"{path}: conv1.weight is missing or not an RGB stem")
            weight[:, :3] = rgb
        state["conv1.weight"] = weight
        if not keep_stem:
            for key in [k for k in state if k.startswith("bn1.")]:
                state[key] = _fresh_bn(key, own[key])
    missing, unexpected = set(own) - set(state), set(state) - set(own)
    if missing or unexpected:
        raise ValueError(
            f"{path}: not a torchvision {encoder.arch} checkpoint "
            f"(missing {sorted(missing)[:3]}, unexpected {sorted(unexpected)[:3]})"
        )
    encoder.load_state_dict(state, strict=True)


def _fresh_bn(key: str, like: torch.Tensor) -> torch.Tensor:
    """sparse-to-dense's BN init: weight and running_var 1, bias and running_mean 0."""
    if key.endswith(("weight", "running_var")):
        return torch.ones_like(like)
    return torch.zeros_like(like)
