"""``--metrics bands,edges`` on depth maps whose answers are known: an offset in one band only,
a step edge found where it is, a shifted edge found as far off as it was shifted."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from msdpn_bench.bands import BAND_NAMES, laser_rows
from msdpn_bench.edges import MAX_DISTANCE
from msdpn_bench.metrics import DepthMetrics, MetricAccumulator
from msdpn_core.errors import MsdpnError

H, W = 100, 20


def _t(a: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(np.asarray(a, np.float32)).reshape(-1, 1, *np.shape(a)[-2:])


def _scan_at(rows: list[int]) -> torch.Tensor:
    proj = np.zeros((H, W), np.float32)
    for i, r in enumerate(rows):
        proj[r, i % W] = 7.0
    return _t(proj)


def test_laser_row_is_the_median_row_of_the_scans_hits() -> None:
    rows = laser_rows(torch.cat([_scan_at([40, 40, 41]), _scan_at([10, 20]), _t(np.zeros((H, W)))]))
    assert rows[0] == 40.0 and rows[1] == 15.0 and math.isnan(rows[2])


def test_constant_offset_in_one_band_only() -> None:
    """Laser row 50 of 100: the line holds rows 45-55, near above 30-44, near below 56-70."""
    gt = np.full((H, W), 5.0)
    pred = gt.copy()
    pred[56:71] += 0.5  # near below, every row of it and nothing else
    acc = MetricAccumulator("mm", extras=("bands",))
    acc.update(_t(pred), _t(gt), laser_row=laser_rows(_scan_at([50] * 7)))
    bands = acc.result().bands
    assert list(bands) == list(BAND_NAMES)
    rows = {"far_above": 30, "near_above": 15, "line": 11, "near_below": 15, "far_below": 29}
    for name, n in rows.items():
        assert bands[name].pixels == n * W and bands[name].images == 1, name
        want_rmse, want_rel = (500.0, 0.1) if name == "near_below" else (0.0, 0.0)
        assert bands[name].rmse == pytest.approx(want_rmse, abs=1e-3), name
        assert bands[name].rel == pytest.approx(want_rel, abs=1e-7), name
    overall = acc.result()
    assert overall.rmse == pytest.approx(500.0 * math.sqrt(15 / H), abs=1e-3)
    assert DepthMetrics.from_dict(overall.as_dict()) == overall  # the bands survive JSON


def test_bands_pool_pixels_or_average_images() -> None:
    """Two frames, laser rows 20 and 80: each pixel is banded by its own frame's row."""
    gt = np.full((2, H, W), 2.0)
    pred = gt.copy()
    pred[0, 20] += 1.0  # frame 0: error on its laser's row
    pred[1, :, :10] += 1.0  # frame 1: half of every row
    acc = MetricAccumulator("m", extras=("bands",))
    acc.update(_t(pred), _t(gt), laser_row=np.array([20.0, 80.0]))
    pooled, mean = acc.result("pixels").bands["line"], acc.result("images").bands["line"]
    assert pooled.pixels == 2 * 11 * W and pooled.images == 2
    assert pooled.rmse == pytest.approx(math.sqrt((W + 11 * W / 2) / (2 * 11 * W)))
    assert mean.rmse == pytest.approx((math.sqrt(1 / 11) + math.sqrt(0.5)) / 2)
    assert acc.result().bands["far_above"].images == 1  # frame 1 only: frame 0 has 20 rows above


def test_a_frame_without_a_laser_row_adds_to_no_band() -> None:
    acc = MetricAccumulator("m", extras=("bands",))
    acc.update(_t(np.ones((H, W))), _t(np.ones((H, W))), laser_row=np.array([np.nan]))
    assert all(b.pixels == 0 and math.isnan(b.rmse) for b in acc.result().bands.values())
    assert acc.result().pixels == H * W
    with pytest.raises(MsdpnError, match="laser row"):
        acc.update(_t(np.ones((H, W))), _t(np.ones((H, W))))
    with pytest.raises(MsdpnError, match="unknown metrics"):
        MetricAccumulator("m", extras=("corners",))


def _step(column: int, size: int = 64, near: float = 2.0, far: float = 6.0) -> np.ndarray:
    """A step from ``near`` to ``far`` centred on ``column`` (which holds their mean), so that its
    edge is that one column: Canny marks both columns of a step between two pixels."""
    depth = np.full((size, size), far)
    depth[:, :column] = near
    depth[:, column] = (near + far) / 2
    return depth


def _edges(pred: np.ndarray, gt: np.ndarray, mask: np.ndarray | None = None):  # noqa: ANN202
    acc = MetricAccumulator("m", extras=("edges",))
    acc.update(_t(pred), _t(gt), None if mask is None else torch.from_numpy(mask).reshape(1, 1, *mask.shape))
    return acc.result().edges


def test_a_step_edge_found_where_it_is() -> None:
    e = _edges(_step(32), _step(32))
    assert e.acc == 0.0 and e.comp == 0.0 and e.images == 1


@pytest.mark.parametrize("shift", [2, 5])
def test_a_shifted_edge_is_off_by_the_shift(shift: int) -> None:
    e = _edges(_step(32 + shift), _step(32))
    assert e.acc == pytest.approx(shift, abs=0.05) and e.comp == pytest.approx(shift, abs=0.05)


def test_edges_beyond_the_neighbourhood_or_missing() -> None:
    far = _edges(_step(50), _step(20))  # 30 px off: none within 10 px
    assert far.acc == MAX_DISTANCE and far.comp == MAX_DISTANCE
    flat = _edges(np.full((64, 64), 3.0), _step(32))  # the prediction has no edge at all
    assert flat.acc == MAX_DISTANCE and flat.comp == MAX_DISTANCE
    none = _edges(_step(32), np.full((64, 64), 3.0))  # no ground-truth edge: the image does not count
    assert none.images == 0 and math.isnan(none.acc)


def test_ground_truth_edges_only_where_ground_truth_is() -> None:
    """A step in a region without ground truth is no edge to find, nor the border of the hole."""
    gt, mask = _step(32), np.ones((64, 64), bool)
    mask[:, 20:44] = False
    assert _edges(_step(32), gt, mask).images == 0
    gt = np.where(mask, gt, 0.0)  # the same hole as missing ground truth (0)
    assert _edges(_step(32), gt).images == 0


def test_kitti_dc_metrics_are_per_image_means_in_mm_and_per_km() -> None:
    """Two images: one off by a constant 0.5 m everywhere (gt 5 m, pred 5.5 m), one exact; the
    benchmark averages images, so its RMSE is (500 + 0) / 2 mm, and iMAE (1/5 - 1/5.5) / 2 1/m."""
    gt = np.full((2, H, W), 5.0)
    gt[1, :50] = 0.0  # half of the second image has no ground truth: it still weighs one image
    pred = gt.copy()
    pred[0] += 0.5
    pred[1, :50] = 3.0  # where there is no ground truth nothing counts
    acc = MetricAccumulator("m", extras=("kitti-dc",))
    acc.update(_t(pred), _t(gt))
    k = acc.result().kitti_dc
    assert k.images == 2
    assert k.rmse == pytest.approx(250.0) and k.mae == pytest.approx(250.0)
    inverse = 1000.0 * (1 / 5.0 - 1 / 5.5)  # 1/km
    assert k.irmse == pytest.approx(inverse / 2) and k.imae == pytest.approx(inverse / 2)
    assert acc.result().rmse == pytest.approx(0.5 * math.sqrt(H * W / (H * W + 50 * W)))  # ours pools pixels
    assert DepthMetrics.from_dict(acc.result().as_dict()) == acc.result()
    assert acc.result().as_dict()["kitti_dc"]["units"] == {"rmse": "mm", "mae": "mm", "irmse": "1/km", "imae": "1/km"}
    # RMSE and MAE differ where the error does; a prediction at 0 counts as 1 mm, finitely
    pred = np.full((1, H, W), 5.0)
    pred[0, 0, :10] = 0.0
    acc = MetricAccumulator("m", extras=("kitti-dc",))
    acc.update(_t(pred), _t(np.full((1, H, W), 5.0)))
    k = acc.result().kitti_dc
    n = H * W
    assert k.mae == pytest.approx(1000 * 10 * 4.999 / n) and k.rmse == pytest.approx(1000 * math.sqrt(10 * 4.999**2 / n))
    assert k.imae == pytest.approx(1000 * 10 * (1000 - 0.2) / n)
    with pytest.raises(MsdpnError, match="--metrics takes bands, edges, kitti-dc"):
        MetricAccumulator("m", extras=("kitti",))
