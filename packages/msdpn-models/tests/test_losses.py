"""Losses: masking, per-valid-pixel normalisation, Eq. 5, Liao's L_r + L_c, shape errors."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F
from msdpn_models.blocks import bin_centres
from msdpn_models.losses import (
    LiaoLoss,
    MaskedL1,
    ResidualL1,
    bin_targets,
    loss_for,
    masked_l1,
    residual_l1,
)


def test_masked_l1_ignores_pixels_without_ground_truth() -> None:
    gt = torch.tensor([[[[1.0, 0.0], [3.0, 0.0]]]])
    pred = torch.tensor([[[[2.0, 50.0], [1.0, -7.0]]]], requires_grad=True)
    loss = masked_l1(pred, gt)
    assert torch.isclose(loss, torch.tensor((1.0 + 2.0) / 2))  # mean over the 2 valid pixels
    loss.backward()
    assert torch.equal(pred.grad[gt == 0], torch.zeros(2))
    assert torch.allclose(pred.grad[gt > 0], torch.tensor([0.5, -0.5]))


def test_normalised_over_valid_pixels_of_the_whole_batch() -> None:
    gt = torch.zeros(2, 1, 3, 3)
    gt[0, 0, 0, 0], gt[1, 0, :2, :2] = 2.0, 4.0  # 1 + 4 valid pixels
    pred = torch.zeros_like(gt)
    assert torch.isclose(masked_l1(pred, gt), torch.tensor((2.0 + 4 * 4.0) / 5))


def test_no_valid_pixel_gives_zero_with_a_graph() -> None:
    pred = torch.rand(1, 1, 4, 4, requires_grad=True)
    loss = masked_l1(pred, torch.zeros(1, 1, 4, 4))
    assert loss.item() == 0.0 and loss.requires_grad


def test_residual_l1_is_eq5_on_the_model_output() -> None:
    torch.manual_seed(0)
    gt = torch.rand(2, 1, 5, 6) * 5
    gt[:, :, ::2] = 0
    ref, res = torch.rand(2, 1, 5, 6) * 5, torch.randn(2, 1, 5, 6)
    pred = res + ref  # what a ref-d model returns
    eq5 = ((gt - (res + ref)).abs() * (gt > 0)).sum() / (gt > 0).sum()
    assert torch.allclose(residual_l1(pred, gt, ref), eq5)
    assert torch.allclose(residual_l1(pred, gt, ref), masked_l1(pred, gt))


def test_shape_mismatches_are_one_line_errors() -> None:
    gt = torch.rand(1, 1, 4, 4)
    with pytest.raises(
        ValueError, match=r"pred must be \(1, 1, 4, 4\) like gt, got \(1, 1, 4, 5\)"
    ):
        masked_l1(torch.rand(1, 1, 4, 5), gt)
    with pytest.raises(ValueError, match="reference must be"):
        residual_l1(gt, gt, torch.rand(1, 1, 3, 4))
    with pytest.raises(ValueError, match="this loss needs reference"):
        ResidualL1()(gt, gt)
    with pytest.raises(ValueError, match="logits must be"):
        LiaoLoss(residual=False)(gt, gt, logits=torch.rand(1, 5, 4, 3), centres=torch.arange(5.0))


def test_bin_targets_pick_the_nearest_centre() -> None:
    lin = bin_centres(5, -2.0, 2.0, "linear")  # -2 -1 0 1 2
    t = torch.tensor([-9.0, -1.4, -0.6, 0.2, 1.6, 7.0])
    assert bin_targets(t, lin).tolist() == [0, 1, 1, 2, 4, 4]
    log = bin_centres(3, 1.0, 100.0, "log")  # 1 10 100: split at sqrt(10), sqrt(1000)
    assert bin_targets(torch.tensor([3.0, 3.3, 31.0, 32.0]), log).tolist() == [0, 1, 1, 2]


def test_liao_loss_is_l1_plus_masked_cross_entropy() -> None:
    torch.manual_seed(0)
    centres = bin_centres(8, -2.0, 2.0, "linear")
    gt = torch.rand(2, 1, 4, 5) * 4 + 1
    gt[:, :, 0] = 0
    ref = gt + torch.randn_like(gt).clamp(-2, 2)
    logits = torch.randn(2, 8, 4, 5)
    pred = ref + (logits.softmax(1) * centres.view(1, -1, 1, 1)).sum(1, keepdim=True)
    valid = gt[:, 0] > 0
    target = bin_targets((gt - ref)[:, 0], centres)
    ce = F.cross_entropy(logits.permute(0, 2, 3, 1)[valid], target[valid])
    got = loss_for("ref-d", "liao", weight=0.5)(pred, gt, ref, logits=logits, centres=centres)
    assert torch.allclose(got, residual_l1(pred, gt, ref) + 0.5 * ce)
    # logits at pixels without ground truth do not matter
    logits2 = logits.clone()
    logits2[:, :, 0] = 100 * torch.randn(2, 8, 5)
    again = loss_for("ref-d", "liao", weight=0.5)(pred, gt, ref, logits=logits2, centres=centres)
    assert torch.allclose(got, again)


def test_loss_for() -> None:
    assert type(loss_for("proj-d")) is MaskedL1 and type(loss_for("rgb")) is MaskedL1
    assert type(loss_for("ref-d")) is ResidualL1
    liao = loss_for("proj-d", "liao")
    assert isinstance(liao, LiaoLoss) and not liao.residual
    with pytest.raises(ValueError, match="loss kind must be one of"):
        loss_for("proj-d", "l2")
    with pytest.raises(ValueError, match="input_method must be"):
        loss_for("depth")
