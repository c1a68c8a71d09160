"""Building blocks: ResNet encoders, up-projections, CSFA, CSPN, a bin head, fused inference."""

from msdpn_models.blocks.bins import BinHead, bin_centres, default_bins
from msdpn_models.blocks.csfa import CSFA, CSFA_MODES
from msdpn_models.blocks.cspn import AFFINITY_NORMS, CSPN, NEIGHBOURS, normalize_affinity
from msdpn_models.blocks.fused import conv_bn, unfused
from msdpn_models.blocks.resnet import ResNetEncoder, load_imagenet_weights
from msdpn_models.blocks.unet import ResNetUNet
from msdpn_models.blocks.upproj import (
    UpProj,
    UpProjCat,
    reference_unpool,
    unpool,
    unpool_conv,
    unpool_conv_bn,
)

__all__ = [
    "AFFINITY_NORMS",
    "CSFA",
    "CSFA_MODES",
    "CSPN",
    "NEIGHBOURS",
    "BinHead",
    "ResNetEncoder",
    "ResNetUNet",
    "UpProj",
    "UpProjCat",
    "bin_centres",
    "conv_bn",
    "default_bins",
    "load_imagenet_weights",
    "normalize_affinity",
    "reference_unpool",
    "unfused",
    "unpool",
    "unpool_conv",
    "unpool_conv_bn",
]
