"""How the paper runs its experiments on each kind of dataset.

A store's ``dataset`` name selects a :class:`Protocol`; its settings sit between the preset and
the user's config file and ``--set`` overrides (:func:`msdpn_bench.config.build_config`), so
``--preset paper`` on a KITTI store trains and evaluates as the paper's Table IV does, with no
``--set``. Which experiments apply on which protocol, each experiment says itself
(:mod:`msdpn_bench.experiments`). docs/reproducing.md gives every protocol's settings and the
reasons for them.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any


@dataclass(frozen=True)
class Protocol:
    """One dataset family's way of running the paper's experiments.

    Attributes:
        name: ``"indoor"``, ``"kitti"``, ``"kitti-dc"`` or ``"nclt"``.
        what: the datasets and the paper's tables and figures it stands for.
        paper: the settings the ``paper`` preset takes on such a dataset (dotted keys, typed
            values: :data:`msdpn_bench.config.Settings`).
        quick: the settings the ``quick`` preset takes (the same geometry, smaller).
        metrics: the metric groups every evaluation of an experiment adds on such a dataset
            (:data:`msdpn_bench.metrics.EXTRA_METRICS`), besides those ``--metrics`` asks for.
    """

    name: str
    what: str
    paper: Mapping[str, Any] = field(default_factory=dict)
    quick: Mapping[str, Any] = field(default_factory=dict)
    metrics: tuple[str, ...] = ()

    def settings(self, preset: str) -> Mapping[str, Any]:
        """This protocol's settings for ``preset``."""
        return self.paper if preset == "paper" else self.quick


#: Indoor data (KAIST RGBD-scan, synthetic, a robot's own bags): Tables I-III and Fig. 5 at
#: 228x304. Cheng et al.'s indoor network is their ResNet-50 NYU one (its card says why).
INDOOR = Protocol(
    "indoor", "KAIST RGBD-scan and other indoor data: Tables I, II, III and Fig. 5",
    paper={"model_args.cheng-cspn.backbone": "resnet50"},
)

#: KITTI (Table IV): sparse-to-dense's crop of the lower 228x912 pixels, RGB and RGB + scan
#: rows, Cheng et al.'s KITTI network (ResNet-18). The quick preset keeps the crop at 1/4 size.
KITTI = Protocol(
    "kitti", "KITTI odometry or raw, 2D scans sliced from the Velodyne: Table IV",
    paper={"data.crop": "kitti", "data.size": (228, 912),
           "compare.models": ("liao", "ma-karaman", "cheng-cspn", "msdpn"),
           "compare.input_methods": ("rgb", "proj-d"), "model_args.cheng-cspn.backbone": "resnet18"},
    quick={"data.crop": "kitti", "data.size": (57, 228)},
)

#: The KITTI depth completion benchmark (``msdpn-data convert kitti-dc``), where depth-completion
#: work reports: trained on its train drives, evaluated on its 1,000-frame val_selection_cropped,
#: with the benchmark's metrics (RMSE and MAE in mm, iRMSE and iMAE in 1/km) beside ours. Every
#: frame is seen through the benchmark's crop, the bottom 352 rows and the middle 1216 columns,
#: which is the whole of a val_selection_cropped frame (KITTI's rows 130-370 do not fit it); the
#: quick preset keeps it at 1/4 size. The paper has no table on it: the rows are Table IV's.
KITTI_DC = Protocol(
    "kitti-dc", "KITTI depth completion (val_selection_cropped), the benchmark's metrics beside ours",
    paper={"data.crop": "kitti-dc", "data.size": (352, 1216), "data.train_split": "train",
           "data.eval_split": "val_selection_cropped",
           "compare.models": ("liao", "ma-karaman", "cheng-cspn", "msdpn"),
           "compare.input_methods": ("rgb", "proj-d"), "model_args.cheng-cspn.backbone": "resnet18"},
    quick={"data.crop": "kitti-dc", "data.size": (88, 304), "data.train_split": "train",
           "data.eval_split": "val_selection_cropped"},
    metrics=("kitti-dc",),
)

#: NCLT (Fig. 6): the upright Ladybug3 images are portrait, so the sample is 304x228 (H x W)
#: from the largest centred 3:4 box, never a squash to landscape; MSDPN with proj-d and ref-d,
#: evaluated per test date.
NCLT = Protocol(
    "nclt", "NCLT, proj-d against ref-d on unseen dates: Fig. 6",
    paper={"data.crop": "centre", "data.size": (304, 228), "compare.models": ("msdpn",),
           "compare.input_methods": ("proj-d", "ref-d")},
    quick={"data.crop": "centre", "data.size": (96, 72), "compare.input_methods": ("proj-d", "ref-d")},
)

PROTOCOLS: dict[str, Protocol] = {p.name: p for p in (INDOOR, KITTI, KITTI_DC, NCLT)}


def protocol_for(dataset: str) -> Protocol:
    """The protocol of a store whose ``dataset`` attribute is ``dataset`` (``"kitti-odometry"``,
    ``"kitti-raw"``, ``"kitti-dc"``, ``"nclt"``, ``"kaist"``, ``"synthetic"``, ...): indoor
    unless KITTI depth completion, KITTI or NCLT."""
    name = dataset.lower()
    if name.startswith("kitti-dc"):
        return KITTI_DC
    if name.startswith("kitti"):
        return KITTI
    if name.startswith("nclt"):
        return NCLT
    return INDOOR
