"""The four built-in architectures and their model cards.

:data:`BUILTIN_MODELS` is what the registry registers through the ``msdpn.models`` hook:
``(name, builder, card)``. A built-in's builder is its class: the registry checks the keyword
arguments against the class's signature (:meth:`msdpn_models.registry.ModelEntry.build`).
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from typing import Any

from torch import nn

from msdpn_models.architectures.base import DepthModel
from msdpn_models.architectures.cheng_cspn import ChengCSPN
from msdpn_models.architectures.liao import Liao
from msdpn_models.architectures.ma_karaman import MaKaraman
from msdpn_models.architectures.msdpn import MSDPN
from msdpn_models.cards import ModelCard


def _defaults(cls: type) -> dict[str, Any]:
    params = inspect.signature(cls.__init__).parameters
    return {k: p.default for k, p in params.items() if k != "self"}


_MSDPN_CARD = ModelCard(
    name="msdpn",
    paper="Lim, Gil and Myung, 'MSDPN: Monocular Depth Prediction with Partial Laser Observation using Multi-stage Neural Networks', IROS 2020",
    summary="N stacked ResNet-18 U-Nets (UpProj + UpProj_Cat decoders) joined by Cross Stage Feature Aggregation.",
    backbone="2xRes-18",
    defaults=_defaults(MSDPN),
    paper_params=47.4e6,
    paper_macs=30.0e9,
    stage_outputs=True,
    notes=(
        "stage n > 1 takes stage n-1's raw 1-channel head output (the residual for ref-d); "
        "stage_input='features' gives it stage n-1's last decoder feature map instead, "
        "'rgbd+map' the network's input with that output (docs/models/msdpn.md)",
        "CSFA sites: the stem output before max-pooling, layer1, layer2, layer3 outputs; "
        "the aggregated feature is what the next stage's CSFA and the decoder skips see",
        "decoder outputs are cropped (top-left) to the encoder feature's size",
        "head='bins' (Table I's L_r + L_c) replaces the last 64->1 head by Liao's bin head",
    ),
    recipe=(
        "trained with L_r alone (Eq. 4 or 5), the paper's choice (Table I)",
        "the shared recipe is the paper's Sec. IV-B: Adam, lr 1e-4 decayed by 0.98 per epoch, "
        "weight decay 1e-4, batch 20, 30 epochs",
        "initialisation: the paper is silent; msdpn-bench starts every model of a comparison from "
        "ImageNet encoders (docs/reproducing.md)",
    ),
)

_MA_CARD = ModelCard(
    name="ma-karaman",
    paper="Ma and Karaman, 'Sparse-to-Dense: Depth Prediction from Sparse Depth Samples and a Single Image', ICRA 2018",
    summary="ResNet-50 with a 1x1 conv-BN bridge, four UpProj blocks, a 3x3 conv and bilinear upsampling.",
    backbone="Res-50",
    defaults=_defaults(MaKaraman),
    paper_params=63.6e6,
    paper_macs=42.8e9,
    notes=("backbone='resnet18' halves a 512-channel bridge: 512->256, UpProj to 16 channels",),
    recipe=(
        "trained with L1 (its paper's best loss, the same as L_r)",
        "its paper trains with SGD (lr 0.01, reduced to 20% every 5 epochs, weight decay 1e-4); "
        "msdpn-bench keeps the comparison's shared recipe, so that the rows differ only in the model",
    ),
)

_LIAO_CARD = ModelCard(
    name="liao",
    paper="Liao et al., 'Parse Geometry from a Line: Monocular Depth Estimation with Partial Laser Observation', ICRA 2017",
    summary="ResNet-50, five x2-upsampling + 3x3 conv-BN-ReLU blocks, K-bin classification read out as soft bin centres.",
    backbone="Res-50",
    defaults=_defaults(Liao),
    paper_params=48.7e6,
    paper_macs=39.8e9,
    notes=(
        "K = 80 bins (reproduces 48.70M params / 39.98 GMACs)",
        "ref-d: residual bins evenly spaced over [-10, 10] m; proj-d / rgb: depth bins log-spaced over [0.1, 80] m",
        "bilinear x2 upsampling; logits resized to the input size before the softmax",
    ),
    loss="liao",
    recipe=(
        "trained with its paper's tightly coupled loss, L_r + L_c (regression plus bin "
        "classification), the baseline at full strength; --set loss.kind=l1 trains it with L_r",
        "optimiser, schedule, data and augmentation: the comparison's shared recipe",
    ),
)

_CHENG_CARD = ModelCard(
    name="cheng-cspn",
    paper="Cheng, Wang and Yang, 'Depth Estimation via Affinity Learned with Convolutional Spatial Propagation Network', ECCV 2018",
    summary="ResNet-18 U-Net with initial-depth and 8-affinity heads, then 24 steps of CSPN re-imposing the sparse depths.",
    backbone="Res-18",
    defaults=_defaults(ChengCSPN),
    takes_sparse=True,
    notes=(
        "re-imposes sparse= when given, else the proj-d input; nothing for ref-d/rgb without sparse=",
        "ref-d: the residual is added to ref-d before propagation",
        "cspn_norm='abs' (default): |affinities| first, as the released code (stable); 'signed': the paper's formula",
        "centre weight applied to the current depth, as in the paper (the released code uses the initial one)",
        "backbone='resnet18' (default) matches the public KITTI network (cspn_unet), whose guided "
        "decoder is sized for ResNet-18 channels: 23.61M params, 15.30G MACs at 228x304 "
        "(45.81G at KITTI's 228x912)",
        "backbone='resnet50' matches the public NYU network (guided decoder 2048-1024-512-256-64): "
        "218.12M params, 130.82G MACs at 228x304, as counted here; the MSDPN paper's remark that "
        "Cheng et al. use ResNet-50 most likely refers to it",
        "msdpn-bench compare picks the variant per dataset protocol: resnet18 on KITTI (Table IV), "
        "resnet50 on indoor data (msdpn_bench/protocols.py)",
    ),
    recipe=(
        "trained with L1 on its output after propagation (its paper's loss)",
        "optimiser, schedule, data and augmentation: the comparison's shared recipe; its paper's own "
        "schedule is not applied, so that the rows differ only in the model",
    ),
)

#: (name, builder, card) of every built-in model
BUILTIN_MODELS: list[tuple[str, Callable[..., nn.Module], ModelCard]] = [
    ("msdpn", MSDPN, _MSDPN_CARD),
    ("ma-karaman", MaKaraman, _MA_CARD),
    ("liao", Liao, _LIAO_CARD),
    ("cheng-cspn", ChengCSPN, _CHENG_CARD),
]

__all__ = ["BUILTIN_MODELS", "MSDPN", "ChengCSPN", "DepthModel", "Liao", "MaKaraman"]
