"""The conformance helper: passes a conforming placeholder, catches each way a model can break."""

from __future__ import annotations

import msdpn_models
import pytest
import torch
import torch.nn.functional as F
from msdpn_models import UnknownModelError
from msdpn_models.testing import check_model
from torch import nn

SIZES = ((24, 32), (19, 29))


class Placeholder(nn.Module):
    """A conforming model (tests only): conv at 1/2 resolution, resized back to the input."""

    def __init__(self, input_method: str = "proj-d") -> None:
        super().__init__()
        self.input_method = input_method
        self.down = nn.Conv2d(3 if input_method == "rgb" else 4, 4, 3, stride=2, padding=1)
        self.head = nn.Conv2d(4, 1, 3, padding=1)

    def features(self, rgb: torch.Tensor, depth: torch.Tensor | None) -> torch.Tensor:
        x = rgb if self.input_method == "rgb" else torch.cat([rgb, depth / 10.0], dim=1)
        y = torch.relu(self.down(x))
        return self.head(F.interpolate(y, size=x.shape[-2:], mode="bilinear", align_corners=False))

    def forward(self, rgb: torch.Tensor, depth: torch.Tensor | None = None) -> torch.Tensor:
        out = self.features(rgb, depth)
        return depth + out if self.input_method == "ref-d" else out


@pytest.mark.parametrize("method", ["rgb", "proj-d", "ref-d"])
def test_conforming_model_passes(method):
    model = Placeholder(method)
    before = {k: v.clone() for k, v in model.state_dict().items()}
    report = check_model(model, sizes=SIZES)
    [result] = report.methods
    assert (report.model, result.input_method, result.sizes) == ("Placeholder", method, SIZES)
    assert result.parameters == 4
    assert result.torchscript_error is not None and result.torchscript_error < 1e-5
    assert result.onnx_error is not None and result.onnx_error < 1e-4
    after = model.state_dict()
    assert all(torch.equal(before[k], after[k]) for k in before)  # checked on a copy


class CropsToEven(Placeholder):
    def forward(self, rgb, depth=None):
        return super().forward(rgb, depth)[..., : rgb.shape[-2] // 2 * 2, : rgb.shape[-1] // 2 * 2]


class NonFinite(Placeholder):
    def forward(self, rgb, depth=None):
        return torch.log(super().forward(rgb, depth) - 100.0)


class Unused(Placeholder):
    def __init__(self, input_method="proj-d"):
        super().__init__(input_method)
        self.spare = nn.Linear(2, 2)


class Detached(Placeholder):
    def forward(self, rgb, depth=None):
        return super().forward(rgb, depth).detach().requires_grad_()


class NoResidual(Placeholder):
    def forward(self, rgb, depth=None):
        return self.features(rgb, depth)  # for ref-d it forgets to add ref-d


class UsesDepthForRgb(Placeholder):
    def forward(self, rgb, depth=None):
        out = super().forward(rgb)
        return out if depth is None else out + 1.0


class FixedWidth(Placeholder):
    """Eager works at any size, but int() bakes the traced width in as a constant."""

    def forward(self, rgb, depth=None):
        ramp = torch.arange(int(rgb.shape[-1]), dtype=rgb.dtype) / 100.0
        return super().forward(rgb, depth) + ramp


class NotExportable(Placeholder):
    def forward(self, rgb, depth=None):
        out = super().forward(rgb, depth)
        return out + torch.linalg.svdvals(rgb[:, 0]).sum() * 0.0


@pytest.mark.parametrize(
    ("model", "kwargs", "message"),
    [
        (CropsToEven("proj-d"), {}, r"output shape \(2, 1, 18, 28\) at input 19x29, "
                                    r"expected \(2, 1, 19, 29\)"),
        (NonFinite("proj-d"), {}, "non-finite values"),
        (Unused("ref-d"), {}, "2 parameter.* get no gradient .*spare.weight, spare.bias"),
        (Detached("proj-d"), {}, "get no gradient"),
        (NoResidual("ref-d"), {}, r"must return ref-d .*max \|output - ref-d\|"),
        (UsesDepthForRgb("rgb"), {}, "must ignore its depth input"),
        (FixedWidth("proj-d"), {}, r"TorchScript at 19x29 raised"),
        (FixedWidth("proj-d"), {"torchscript": False}, r"ONNX \(onnxruntime\) at batch 2, 19x29"),
        (NotExportable("proj-d"), {"torchscript": False}, "ONNX export failed"),
    ],
)
def test_broken_model_fails_with_a_clear_message(model, kwargs, message):
    with pytest.raises(AssertionError, match=rf"check_model\({type(model).__name__} \[.+\]\): "
                                             f".*{message}"):
        check_model(model, sizes=SIZES, **kwargs)


def test_unused_parameters_can_be_declared():
    report = check_model(Unused("ref-d"), sizes=SIZES[:1], unused_parameters=["spare.*"],
                         torchscript=False, onnx=False)
    assert report.methods[0].parameters == 6
    assert report.methods[0].torchscript_error is None and report.methods[0].onnx_error is None


def test_custom_zero_residual():
    def zero_head(model):
        with torch.no_grad():
            model.head.weight.zero_()
            model.head.bias.zero_()

    check_model(Placeholder("ref-d"), sizes=SIZES[:1], zero_residual=zero_head, onnx=False)
    with pytest.raises(AssertionError, match="must return ref-d"):
        check_model(NoResidual("ref-d"), sizes=SIZES[:1], zero_residual=zero_head, onnx=False)


def test_a_module_needs_its_input_method():
    model = nn.Conv2d(4, 1, 1)
    with pytest.raises(ValueError, match="pass input_methods="):
        check_model(model)
    with pytest.raises(UnknownModelError, match="did you mean msdpn"):
        check_model("msdnp")


# --- every registered model, the built-ins included, honours the contract ------------------------

#: The ResNet-50 baselines are checked with ResNet-18 encoders: the same code, a quarter the time.
LIGHT_CONFIG = {"ma-karaman": {"backbone": "resnet18"}, "liao": {"backbone": "resnet18"}}


@pytest.mark.parametrize("name", msdpn_models.list_models())
def test_every_registered_model_passes_check_model(name: str) -> None:
    card = msdpn_models.get_card(name)
    default = card.defaults.get("input_method", card.input_methods[0])
    for method in card.input_methods:
        # exporting is the slow part: once per model, with its default input method
        exported = method == default
        check_model(name, input_methods=[method], sizes=((37, 53), (29, 43)), batch=1,
                    config=LIGHT_CONFIG.get(name), torchscript=exported, onnx=exported)
