"""Evaluation: a checkpoint on one split of a store, with the paper's metrics.

The checkpoint fixes the model, its input method and the view (size, crop, dropout); the store
fixes the reporting unit (its ``depth_units``). Metrics are pooled over every valid pixel of the
split by default (the paper's formula), or averaged over images with ``mode="images"``, overall
and per sequence (NCLT's per-date figures). ``metrics=("bands", "edges")`` adds the error by
the rows' distance from the laser's line and iBims-1's depth-boundary errors (docs/concepts/metrics.md).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from msdpn_data.handle import DatasetHandle
from msdpn_data.loading import keep_freed_memory, prepare_loader_process
from msdpn_data.views import DropoutConfig
from torch import nn
from torch.utils.data import DataLoader, Dataset
from tqdm import tqdm

from msdpn_bench import run_views
from msdpn_bench.bands import BAND_NAMES, laser_rows
from msdpn_bench.checkpoint import restore
from msdpn_bench.distributed import pick_device
from msdpn_bench.metrics import DepthMetrics, MetricAccumulator, Mode, check_extras
from msdpn_bench.run_models import accepts_sparse, clamp_depth, model_inputs


@dataclass(frozen=True)
class EvalResult:
    """Metrics of one model on one split.

    Attributes:
        overall: over the whole split.
        by_sequence: per sequence name, in name order.
        dataset, split: what was evaluated; ``units`` is the RMSE unit (the store's).
        model, input_method, checkpoint: what was evaluated with.
        info: anything else (frames, keep ratio).
    """

    overall: DepthMetrics
    by_sequence: dict[str, DepthMetrics]
    dataset: str
    split: str
    units: str
    model: str
    input_method: str
    checkpoint: str
    info: dict[str, Any] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready: every metric with its units."""
        return {
            "dataset": self.dataset, "split": self.split, "rmse_units": self.units,
            "model": self.model, "input_method": self.input_method, "checkpoint": self.checkpoint,
            "overall": self.overall.as_dict(),
            "by_sequence": {k: v.as_dict() for k, v in self.by_sequence.items()},
            **self.info,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> EvalResult:
        """The result :meth:`as_dict` wrote."""
        fields = ("dataset", "split", "rmse_units", "model", "input_method", "checkpoint", "overall", "by_sequence")
        return cls(DepthMetrics.from_dict(d["overall"]),
                   {k: DepthMetrics.from_dict(v) for k, v in d["by_sequence"].items()},
                   d["dataset"], d["split"], d["rmse_units"], d["model"], d["input_method"], d["checkpoint"],
                   {k: v for k, v in d.items() if k not in fields})

    def to_json(self) -> str:
        """:meth:`as_dict` as indented JSON."""
        return json.dumps(self.as_dict(), indent=2) + "\n"

    def to_text(self) -> str:
        """A small fixed-width table: overall, then per sequence; units in the header."""
        head = (f"{self.model} ({self.input_method}) on {self.dataset} [{self.split}], "
                f"{self.overall.mode} mode, RMSE in {self.units}, delta in %")
        rows = [("all", self.overall)] + list(self.by_sequence.items())
        width = max(len(name) for name, _ in rows)
        lines = [head, f"{'sequence':<{width}}  {'RMSE':>10}  {'REL':>7}  {'d1':>6}  {'d2':>6}  {'d3':>6}  {'images':>6}"]
        digits = 1 if self.units == "mm" else 3
        for name, m in rows:
            lines.append(f"{name:<{width}}  {m.rmse:>10.{digits}f}  {m.rel:>7.4f}  {m.delta1:>6.2f}  "
                         f"{m.delta2:>6.2f}  {m.delta3:>6.2f}  {m.images:>6d}")
        if self.overall.bands is not None:
            lines += ["", f"by rows' distance from the laser's row (RMSE in {self.units}; line +-5 %, "
                      "near 5-20 %, far > 20 % of the height)",
                      f"{'band':<10}  {'RMSE':>10}  {'REL':>7}  {'pixels':>9}  {'images':>6}"]
            for band in BAND_NAMES:
                b = self.overall.bands[band]
                lines.append(f"{band:<10}  {b.rmse:>10.{digits}f}  {b.rel:>7.4f}  {b.pixels:>9d}  {b.images:>6d}")
        if self.overall.edges is not None:
            e = self.overall.edges
            lines += ["", f"depth boundaries (iBims-1): eps_acc {e.acc:.2f} px, eps_comp {e.comp:.2f} px "
                      f"over {e.images} images with ground-truth edges"]
        if self.overall.kitti_dc is not None:
            k = self.overall.kitti_dc
            lines += ["", f"KITTI depth completion benchmark (mean over {k.images} images): RMSE {k.rmse:.1f} mm, "
                      f"MAE {k.mae:.1f} mm, iRMSE {k.irmse:.2f} 1/km, iMAE {k.imae:.2f} 1/km"]
        if "depth_range" in self.info:
            lines += ["", *meaning(self.overall, self.units, self.info["depth_range"])]
        return "\n".join(lines) + "\n"


def meaning(m: DepthMetrics, units: str, depth_range: tuple[float, float]) -> list[str]:
    """What the overall figures mean, in the store's units and against its depth range (metres)."""
    lo, hi = depth_range
    rmse_m = m.rmse / 1000 if units == "mm" else m.rmse
    digits = 1 if units == "mm" else 3
    return [f"what these mean: RMSE {m.rmse:.{digits}f} {units} is the typical error of one pixel's depth (large "
            f"errors weigh more), {100 * rmse_m / (hi - lo):.1f} % of this store's {lo:g}-{hi:g} m of valid depth;",
            f"REL {m.rel:.4f}: a pixel is off by {100 * m.rel:.1f} % of its true depth on average; d1 {m.delta1:.2f} %: "
            f"the share of pixels within a factor 1.25 of their true depth (d2: 1.25^2 = 1.56, d3: 1.25^3 = 1.95)."]


@torch.inference_mode()
def evaluate_model(model: nn.Module, dataset: Dataset, input_method: str, *, units: str,
                   depth_range: tuple[float, float] | None = None, batch_size: int = 8,
                   device: torch.device | str = "cpu", num_workers: int = 0,
                   progress: bool = False, extras: tuple[str, ...] = ()) -> MetricAccumulator:
    """Run ``model`` over a view and accumulate the metrics (per image and sequence).

    Args:
        model: any registered model (put in eval mode here).
        dataset: a :class:`~msdpn_data.views.DepthView` (or a subset of one).
        input_method: the model's input method.
        units: the RMSE unit, the store's ``depth_units``.
        depth_range: predictions are clamped to it (:func:`~msdpn_bench.run_models.clamp_depth`).
        extras: metric groups to add (``msdpn_bench.metrics.EXTRA_METRICS``); the bands take each
            frame's laser row from its ``proj_d``.
    """
    device = torch.device(device)
    model.to(device).eval()
    acc = MetricAccumulator(units, extras)
    keep_freed_memory()  # the forward's buffers are reused, not faulted in again (msdpn_data.loading)
    loader = DataLoader(dataset, batch_size=batch_size, shuffle=False, num_workers=num_workers,
                        worker_init_fn=prepare_loader_process, pin_memory=device.type == "cuda")
    sparse = accepts_sparse(model)
    for batch in tqdm(loader, desc="evaluate", unit="batch", leave=False, disable=not progress):
        args, kwargs, targets = model_inputs(batch, input_method, device, sparse=sparse)
        pred = clamp_depth(model(*args, **kwargs).float(), depth_range)
        acc.update(pred, targets["gt"], targets["mask"], sequences=list(batch["meta"]["sequence"]),
                   laser_row=laser_rows(batch["proj_d"]) if "bands" in extras else None)
    return acc


def evaluate(checkpoint: str | Path, dataset: DatasetHandle, *, split: str | None = None,
             mode: Mode | None = None, batch_size: int | None = None, device: str = "auto",
             dropout: DropoutConfig | None = None, progress: bool = True,
             metrics: tuple[str, ...] = (), lines: int | None = None, line_protocol: str | None = None) -> EvalResult:
    """Evaluate ``checkpoint`` on ``split`` (default: the run's ``data.eval_split``).

    Args:
        checkpoint: a ``.safetensors`` checkpoint from ``msdpn-bench train``.
        dataset: the dataset (:func:`msdpn_data.catalog.open_dataset`).
        mode: ``"pixels"`` (pooled, the paper) or ``"images"``; default: the run's ``eval.mode``.
        dropout: evaluate with another scan dropout than the run's (the dropout study).
        metrics: metric groups to add: ``"bands"``, ``"edges"``, ``"kitti-dc"``
            (``msdpn_bench.metrics.EXTRA_METRICS``).
        lines: evaluate on N lines of the LiDAR instead of the run's input (the lines sweep).
        line_protocol: their recipe (default: ``rings``).
    """
    restored = restore(checkpoint)
    cfg = restored.config
    data = dataset
    split = split or cfg.data.eval_split
    dropout = dropout or run_views.dropout_config(cfg)
    view = run_views.view(cfg, data, split, train=False, dropout=dropout, lines=lines, line_protocol=line_protocol)
    dev = pick_device(device)
    acc = evaluate_model(restored.model, view, restored.input_method, units=data.depth_units,
                         depth_range=restored.depth_range,
                         batch_size=batch_size or cfg.eval.batch_size, device=dev, progress=progress,
                         extras=check_extras(metrics))
    mode = mode or cfg.eval.mode
    spec = view.spec
    seen = {"lines": spec.lines, "line_protocol": spec.line_protocol or "rings"} if spec.lines is not None else {}
    return EvalResult(acc.result(mode), acc.by_sequence(mode), data.name, split,
                      data.depth_units, restored.name, restored.input_method, str(checkpoint),
                      {"frames": len(view), "flagged_left_out": view.left_out, "keep_ratio": dropout.keep_ratio,
                       **seen, "input_size": list(cfg.size), "epochs": restored.meta.get("epoch"),
                       "depth_range": list(data.depth_range)})
