"""The paper's metrics, checked against hand-computed values and against batching."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from msdpn_bench.metrics import MetricAccumulator, image_sums, metrics_from_sums


def _img(values: list[float]) -> torch.Tensor:
    return torch.tensor(values, dtype=torch.float32).reshape(1, 1, 1, -1)


def test_hand_computed_values_over_valid_pixels_only() -> None:
    gt = _img([1.0, 2.0, 4.0, 0.0])          # the last pixel has no ground truth
    pred = _img([1.2, 3.0, 4.0, 123.0])
    acc = MetricAccumulator(units="m")
    acc.update(pred, gt)
    m = acc.result()
    assert m.pixels == 3 and m.images == 1
    assert m.rmse == pytest.approx(math.sqrt((0.2**2 + 1.0**2 + 0.0) / 3), rel=1e-6)
    assert m.rel == pytest.approx((0.2 / 1 + 1.0 / 2 + 0) / 3, rel=1e-6)
    # ratios 1.2, 1.5, 1.0 -> below 1.25: 2 of 3; below 1.5625: 3; below 1.953: 3
    assert m.delta1 == pytest.approx(200 / 3)
    assert m.delta2 == pytest.approx(100.0)
    assert m.delta3 == pytest.approx(100.0)


def test_millimetres_scale_rmse_only() -> None:
    gt, pred = _img([1.0, 2.0]), _img([1.1, 2.0])
    acc_m, acc_mm = MetricAccumulator("m"), MetricAccumulator("mm")
    acc_m.update(pred, gt)
    acc_mm.update(pred, gt)
    assert acc_mm.result().rmse == pytest.approx(1000 * acc_m.result().rmse)
    assert acc_mm.result().rel == acc_m.result().rel
    assert acc_mm.result().as_dict()["rmse_units"] == "mm"


def test_non_positive_predictions_are_never_accurate() -> None:
    m = metrics_from_sums(image_sums(_img([-1.0, 0.0]), _img([1.0, 1.0])))
    assert m.delta1 == 0.0 and m.delta3 == 0.0


def test_pooled_over_pixels_differs_from_mean_over_images() -> None:
    # image 1: 1 valid pixel, error 3; image 2: 3 valid pixels, error 0
    pred = torch.tensor([[4.0, 0, 0, 0], [1.0, 1.0, 1.0, 7.0]]).reshape(2, 1, 1, 4)
    gt = torch.tensor([[1.0, 0, 0, 0], [1.0, 1.0, 1.0, 7.0]]).reshape(2, 1, 1, 4)
    acc = MetricAccumulator()
    acc.update(pred, gt)
    assert acc.result("pixels").rmse == pytest.approx(math.sqrt(9 / 5))
    assert acc.result("images").rmse == pytest.approx((3.0 + 0.0) / 2)


def test_mask_and_mismatched_shapes() -> None:
    gt, pred = _img([1.0, 1.0]), _img([1.0, 9.0])
    mask = torch.tensor([True, False]).reshape(1, 1, 1, 2)
    acc = MetricAccumulator()
    acc.update(pred, gt, mask)
    assert acc.result().rmse == 0.0 and acc.result().pixels == 1
    with pytest.raises(Exception, match="shape"):
        image_sums(pred, gt[..., :1])


def test_result_independent_of_batching_and_per_sequence() -> None:
    rng = np.random.default_rng(0)
    gt = torch.from_numpy(rng.uniform(0.5, 10, (6, 1, 8, 8)).astype(np.float32))
    gt[gt < 1.0] = 0
    pred = gt * torch.from_numpy(rng.uniform(0.7, 1.4, gt.shape).astype(np.float32)) + 0.1
    names = ["a", "a", "b", "b", "b", "c"]
    one = MetricAccumulator("mm")
    one.update(pred, gt, sequences=names)
    split = MetricAccumulator("mm")
    for i in range(6):
        split.update(pred[i:i + 1], gt[i:i + 1], sequences=names[i:i + 1])
    assert one.result() == split.result()
    per = one.by_sequence()
    assert list(per) == ["a", "b", "c"]
    sub = MetricAccumulator("mm")
    sub.update(pred[2:5], gt[2:5])
    assert per["b"] == sub.result()
    # independently computed in numpy float64
    g, p = gt.numpy().astype(np.float64), pred.numpy().astype(np.float64)
    v = g > 0
    assert one.result().rmse == pytest.approx(1000 * np.sqrt(np.mean((p[v] - g[v]) ** 2)), rel=1e-12)
    ratio = np.maximum(p[v] / g[v], g[v] / p[v])
    assert one.result().delta1 == pytest.approx(100 * np.mean(ratio < 1.25), rel=1e-12)


def test_no_valid_pixel_gives_nan() -> None:
    m = MetricAccumulator().result()
    assert math.isnan(m.rmse) and m.pixels == 0


def test_evaluation_runs_without_autograd(tiny_store) -> None:  # noqa: ANN001
    # with autograd on, every batch built a graph and the fused inference path never ran
    from msdpn_bench.evaluate import evaluate_model
    from msdpn_data.views import DepthView
    from msdpn_models import create_model

    model, modes = create_model("example-unet", input_method="ref-d"), []
    model.register_forward_hook(lambda *_: modes.append(torch.is_grad_enabled()))
    view = DepthView(tiny_store, split="test", input_method="ref-d", size=(48, 64))
    acc = evaluate_model(model, view, "ref-d", units="m", batch_size=4)
    assert modes == [False, False] and math.isfinite(acc.result().rmse)
