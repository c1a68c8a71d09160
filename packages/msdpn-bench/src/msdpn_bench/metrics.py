"""Depth metrics of the paper (Sec. IV-C): RMSE, REL and delta_1..3 over pixels with ground truth.

Every image contributes six float64 sums (valid pixels, squared error, relative error, and the
three delta counts), computed in float64 from the float32 tensors, so the split-wide numbers are
the paper's formulas evaluated over all valid pixels at once, independent of batching:

- RMSE = sqrt(sum_l (pred_l - gt_l)^2 / N)
- REL = sum_l |pred_l - gt_l| / gt_l / N
- delta_n = 100 * #{l : max(pred_l / gt_l, gt_l / pred_l) < 1.25^n} / N

with N the number of valid pixels of the split (``mode="pixels"``, the default). With
``mode="images"`` each image's metrics are computed first and then averaged over images.
A prediction ``<= 0`` is never within a delta threshold (its ratio is undefined).

Three groups are added on request (:data:`EXTRA_METRICS`, ``--metrics bands,edges``): RMSE and
REL by the rows' distance from the laser's line (:mod:`msdpn_bench.bands`), iBims-1's
depth-boundary errors (:mod:`msdpn_bench.edges`) and the KITTI depth completion benchmark's
RMSE, MAE, iRMSE and iMAE (:mod:`msdpn_bench.kitti_dc`; on by default on that dataset's protocol).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any, Literal

import numpy as np
import torch
from msdpn_core.errors import MsdpnError

from msdpn_bench.bands import BAND_NAMES, BandMetrics, band_metrics, band_sums
from msdpn_bench.edges import EdgeMetrics, edge_errors, edge_metrics
from msdpn_bench.kitti_dc import KittiDcMetrics, kitti_dc_metrics, kitti_dc_sums

#: Factor from metres to each reporting unit.
UNIT_SCALE: dict[str, float] = {"m": 1.0, "mm": 1000.0}

#: The delta thresholds 1.25^n, n = 1, 2, 3.
DELTA_THRESHOLDS: tuple[float, float, float] = (1.25, 1.25**2, 1.25**3)

Mode = Literal["pixels", "images"]
#: The metrics a mean over seeds averages (and gives a spread of).
SPREAD_KEYS = ("rmse", "rel", "delta1", "delta2", "delta3")
#: The metric groups an evaluation adds on request (``--metrics``).
EXTRA_METRICS = ("bands", "edges", "kitti-dc")

# Column order of the per-image sums.
_N, _SE, _REL, _D1, _D2, _D3 = range(6)


@dataclass(frozen=True)
class DepthMetrics:
    """Metrics over one set of pixels.

    Attributes:
        rmse: root mean squared error in ``units``.
        rel: mean absolute relative error (unitless).
        delta1, delta2, delta3: percent of pixels within 1.25^n.
        pixels: valid pixels counted.
        images: images with at least one valid pixel.
        units: ``"m"`` or ``"mm"``, the unit of ``rmse``.
        mode: ``"pixels"`` (pooled over the split) or ``"images"`` (mean of per-image values).
    """

    rmse: float
    rel: float
    delta1: float
    delta2: float
    delta3: float
    pixels: int
    images: int
    units: str
    mode: str
    #: The seeds' own metrics, in seed order, when these are their mean (:meth:`mean_of`).
    seeds: tuple[DepthMetrics, ...] = ()
    #: RMSE and REL per band of rows (:data:`~msdpn_bench.bands.BAND_NAMES`), when asked for.
    bands: dict[str, BandMetrics] | None = None
    #: iBims-1's depth-boundary errors, when asked for.
    edges: EdgeMetrics | None = None
    #: The KITTI depth completion benchmark's metrics, when asked for.
    kitti_dc: KittiDcMetrics | None = None

    def as_dict(self) -> dict[str, Any]:
        """The metrics as a JSON-ready dict, units stated (``rmse_units``, ``delta_units``); a
        mean over seeds adds each metric's standard deviation (``std``) and the seeds' own."""
        d: dict[str, Any] = {
            "rmse": self.rmse, "rel": self.rel,
            "delta1": self.delta1, "delta2": self.delta2, "delta3": self.delta3,
            "rmse_units": self.units, "delta_units": "%",
            "pixels": self.pixels, "images": self.images, "mode": self.mode,
        }
        if self.seeds:
            d["std"] = {key: self.std(key) for key in SPREAD_KEYS}
            d["seeds"] = [m.as_dict() for m in self.seeds]
        if self.bands is not None:
            d["bands"] = {name: band.as_dict() for name, band in self.bands.items()}
        if self.edges is not None:
            d["edges"] = self.edges.as_dict()
        if self.kitti_dc is not None:
            d["kitti_dc"] = self.kitti_dc.as_dict()
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> DepthMetrics:
        """The metrics :meth:`as_dict` wrote."""
        bands = {name: BandMetrics.from_dict(b) for name, b in d["bands"].items()} if "bands" in d else None
        return cls(d["rmse"], d["rel"], d["delta1"], d["delta2"], d["delta3"], d["pixels"], d["images"],
                   d["rmse_units"], d["mode"], tuple(cls.from_dict(m) for m in d.get("seeds", ())),
                   bands, EdgeMetrics.from_dict(d["edges"]) if "edges" in d else None,
                   KittiDcMetrics.from_dict(d["kitti_dc"]) if "kitti_dc" in d else None)

    @classmethod
    def mean_of(cls, per_seed: Sequence[DepthMetrics]) -> DepthMetrics:
        """The mean of several seeds' metrics of one row (one seed: its metrics as they are)."""
        if len(per_seed) == 1:
            return per_seed[0]
        first = per_seed[0]
        means = {key: float(np.mean([getattr(m, key) for m in per_seed])) for key in SPREAD_KEYS}
        bands = edges = None
        if all(m.bands is not None for m in per_seed):
            bands = {name: BandMetrics(float(np.mean([m.bands[name].rmse for m in per_seed])),  # type: ignore[index]
                                       float(np.mean([m.bands[name].rel for m in per_seed])),  # type: ignore[index]
                                       band.pixels, band.images)
                     for name, band in first.bands.items()}  # type: ignore[union-attr]
        if all(m.edges is not None for m in per_seed):
            edges = EdgeMetrics(float(np.mean([m.edges.acc for m in per_seed])),  # type: ignore[union-attr]
                                float(np.mean([m.edges.comp for m in per_seed])),  # type: ignore[union-attr]
                                first.edges.images)  # type: ignore[union-attr]
        kitti_dc = None
        if all(m.kitti_dc is not None for m in per_seed):
            kitti_dc = KittiDcMetrics.mean_of([m.kitti_dc for m in per_seed])  # type: ignore[misc]
        return cls(**means, pixels=first.pixels, images=first.images, units=first.units, mode=first.mode,
                   seeds=tuple(per_seed), bands=bands, edges=edges, kitti_dc=kitti_dc)

    def std(self, key: str) -> float:
        """The sample standard deviation of metric ``key`` over the seeds (0 for one seed)."""
        if len(self.seeds) < 2:
            return 0.0
        return float(np.std([getattr(m, key) for m in self.seeds], ddof=1))


def check_units(units: str) -> str:
    """Return ``units`` if it is a known reporting unit, else raise :class:`MsdpnError`."""
    if units not in UNIT_SCALE:
        raise MsdpnError(f"unknown depth units {units!r}; expected one of {sorted(UNIT_SCALE)}")
    return units


def scored_pixels(pred: torch.Tensor, gt: torch.Tensor, mask: torch.Tensor | None = None
                  ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """The pixels a metric scores: ``pred`` and ``gt`` as ``(B, H*W)`` float64 on the CPU, the
    ``(B, H*W)`` bool of pixels with finite ground truth > 0 (and inside ``mask``), and ``gt``
    with 1 elsewhere, safe to divide by."""
    p = pred.detach().to("cpu", torch.float64).flatten(1)
    g = gt.detach().to("cpu", torch.float64).flatten(1)
    valid = torch.isfinite(g) & (g > 0)
    if mask is not None:
        valid &= mask.detach().to("cpu", torch.bool).flatten(1)
    return p, g, valid, torch.where(valid, g, torch.ones_like(g))


def image_sums(pred: torch.Tensor, gt: torch.Tensor, mask: torch.Tensor | None = None) -> np.ndarray:
    """Per-image float64 sums of the metrics' numerators.

    Args:
        pred: ``(B, 1, H, W)`` predicted depth, metres.
        gt: ``(B, 1, H, W)`` ground-truth depth, metres; ``0`` (or non-finite) = no ground truth.
        mask: optional ``(B, 1, H, W)`` bool; pixels outside it are ignored as well.

    Returns:
        ``(B, 6)`` float64: valid pixels, sum of squared errors (m^2), sum of relative errors,
        and the counts within 1.25, 1.25^2, 1.25^3.
    """
    if pred.shape != gt.shape:
        raise MsdpnError(f"prediction shape {tuple(pred.shape)} != ground truth {tuple(gt.shape)}")
    p, g, valid, g_safe = scored_pixels(pred, gt, mask)
    err = torch.where(valid, p - g, torch.zeros_like(g))
    positive = valid & (p > 0)
    p_safe = torch.where(positive, p, torch.ones_like(p))
    ratio = torch.where(positive, torch.maximum(p_safe / g_safe, g_safe / p_safe), torch.inf)
    sums = [valid.sum(1, dtype=torch.float64), (err * err).sum(1), (err.abs() / g_safe).sum(1)]
    sums += [(ratio < t).sum(1, dtype=torch.float64) for t in DELTA_THRESHOLDS]
    return torch.stack(sums, dim=1).numpy()


def metrics_from_sums(sums: np.ndarray, units: str = "m", mode: Mode = "pixels") -> DepthMetrics:
    """Reduce per-image sums (``(K, 6)`` from :func:`image_sums`) to :class:`DepthMetrics`.

    Images without valid pixels are left out. With no valid pixel at all every metric is NaN.
    """
    scale = UNIT_SCALE[check_units(units)]
    sums = np.asarray(sums, dtype=np.float64).reshape(-1, 6)
    sums = sums[sums[:, _N] > 0]
    images = len(sums)
    pixels = int(sums[:, _N].sum())
    if images == 0:
        nan = float("nan")
        return DepthMetrics(nan, nan, nan, nan, nan, 0, 0, units, mode)
    if mode == "pixels":
        total = sums.sum(axis=0)
        n = total[_N]
        rmse = np.sqrt(total[_SE] / n)
        rel = total[_REL] / n
        deltas = 100.0 * total[_D1:] / n
    elif mode == "images":
        n = sums[:, _N]
        rmse = np.sqrt(sums[:, _SE] / n).mean()
        rel = (sums[:, _REL] / n).mean()
        deltas = 100.0 * (sums[:, _D1:] / n[:, None]).mean(axis=0)
    else:
        raise MsdpnError(f"unknown metric mode {mode!r}; expected 'pixels' or 'images'")
    return DepthMetrics(
        float(rmse * scale), float(rel), float(deltas[0]), float(deltas[1]), float(deltas[2]),
        pixels, images, units, mode,
    )


def check_extras(names: Sequence[str]) -> tuple[str, ...]:
    """``names`` if each is one of :data:`EXTRA_METRICS`, else :class:`MsdpnError`."""
    unknown = [n for n in names if n not in EXTRA_METRICS]
    if unknown:
        raise MsdpnError(f"unknown metrics {', '.join(unknown)}; --metrics takes {', '.join(EXTRA_METRICS)}")
    return tuple(names)


class MetricAccumulator:
    """Collects per-image sums over a split, then reports overall and per-sequence metrics.

    Memory is six float64 numbers per image (and 15 for the bands, 2 for the edges, 5 for the
    benchmark's), so a whole split costs nothing to keep; the result does not depend on batch
    size or order.

    Args:
        units: the reporting unit of RMSE (the store's ``depth_units``): ``"m"`` or ``"mm"``.
        extras: the metric groups to add (:data:`EXTRA_METRICS`).
    """

    def __init__(self, units: str = "m", extras: Sequence[str] = ()) -> None:
        self.units = check_units(units)
        self.extras = check_extras(extras)
        self._sums: list[np.ndarray] = []
        self._bands: list[np.ndarray] = []
        self._edges: list[np.ndarray] = []
        self._kitti_dc: list[np.ndarray] = []
        self._sequences: list[str] = []

    def update(self, pred: torch.Tensor, gt: torch.Tensor, mask: torch.Tensor | None = None,
               sequences: list[str] | None = None, laser_row: np.ndarray | None = None) -> None:
        """Add a batch: ``pred`` and ``gt`` ``(B, 1, H, W)`` metres, ``sequences`` B names, and
        with the ``bands`` extra each image's laser row ``(B,)`` (:func:`msdpn_bench.bands.laser_rows`)."""
        sums = image_sums(pred, gt, mask)
        names = list(sequences) if sequences is not None else [""] * len(sums)
        if len(names) != len(sums):
            raise MsdpnError(f"{len(names)} sequence names for a batch of {len(sums)} images")
        if "bands" in self.extras:
            if laser_row is None or len(laser_row) != len(sums):
                raise MsdpnError("the bands metrics need each image's laser row")
            self._bands.append(band_sums(pred, gt, mask, np.asarray(laser_row, np.float64)))
        if "edges" in self.extras:
            self._edges.append(edge_errors(pred, gt, mask))
        if "kitti-dc" in self.extras:
            self._kitti_dc.append(kitti_dc_sums(*scored_pixels(pred, gt, mask)))
        self._sums.append(sums)
        self._sequences.extend(names)

    @property
    def sums(self) -> np.ndarray:
        """``(K, 6)`` float64: the per-image sums of every image added so far."""
        return np.concatenate(self._sums) if self._sums else np.zeros((0, 6))

    def result(self, mode: Mode = "pixels") -> DepthMetrics:
        """Metrics over every image added."""
        return self._metrics(np.ones(len(self._sequences), bool), mode)

    def by_sequence(self, mode: Mode = "pixels") -> dict[str, DepthMetrics]:
        """Metrics per sequence (e.g. NCLT's test dates, the paper's Fig. 6), in name order."""
        names = np.asarray(self._sequences)
        return {str(name): self._metrics(names == name, mode) for name in sorted(set(self._sequences))}

    def _metrics(self, images: np.ndarray, mode: Mode) -> DepthMetrics:
        """The metrics of the images ``images`` ``(K,)`` bool selects, extras included."""
        metrics = metrics_from_sums(self.sums[images], self.units, mode)
        if "bands" in self.extras:
            sums = np.concatenate(self._bands) if self._bands else np.zeros((0, len(BAND_NAMES), 3))
            metrics = replace(metrics, bands=band_metrics(sums[images], UNIT_SCALE[self.units], mode))
        if "edges" in self.extras:
            errors = np.concatenate(self._edges) if self._edges else np.zeros((0, 2))
            metrics = replace(metrics, edges=edge_metrics(errors[images]))
        if "kitti-dc" in self.extras:
            sums = np.concatenate(self._kitti_dc) if self._kitti_dc else np.zeros((0, 5))
            metrics = replace(metrics, kitti_dc=kitti_dc_metrics(sums[images]))
        return metrics
