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


@pytest.mark.parametrize(("stage_input", "unused"), [("features", ["heads.0.weight"]), ("rgbd+map", [])])
def test_msdpn_passes_check_model_with_each_stage_input(stage_input: str, unused: list[str]) -> None:
    # the default, "map", is the registered model's own check above; with "features" stage 2
    # takes what stage 1's head reads, so that head only serves loss.stages="all"
    assert msdpn_models.get_card("msdpn").defaults["stage_input"] == "map"
    check_model("msdpn", input_methods=["ref-d"], sizes=((37, 53), (29, 43)), batch=1,
                config={"stage_input": stage_input}, unused_parameters=unused)


# --- the card's takes_sparse, stage_outputs and input_sizes against what the model does ----------

def _card(**fields) -> msdpn_models.ModelCard:
    return msdpn_models.ModelCard(name="placeholder", paper="test", summary="a placeholder", **fields)


class ReadsSparse(Placeholder):
    def forward(self, rgb, depth=None, sparse=None):
        out = super().forward(rgb, depth)
        return out if sparse is None else torch.where(sparse > 0, sparse, out)


class IgnoresExtras(Placeholder):
    def forward(self, rgb, depth=None, **extra):
        return super().forward(rgb, depth)


class Stages(Placeholder):
    def forward(self, rgb, depth=None, return_stages=False):
        out = super().forward(rgb, depth)
        return [out * 0.5, out] if return_stages else out


def test_card_flags_that_match_the_model_pass():
    check_model(ReadsSparse("rgb"), sizes=SIZES[:1], card=_card(takes_sparse=True), torchscript=False, onnx=False)
    check_model(IgnoresExtras("proj-d"), sizes=SIZES[:1], card=_card(), torchscript=False, onnx=False)
    check_model(Stages("ref-d"), sizes=SIZES[:1], card=_card(stage_outputs=True), torchscript=False, onnx=False)


@pytest.mark.parametrize(
    ("model", "fields", "message"),
    [
        (Placeholder("proj-d"), {"takes_sparse": True}, r"takes_sparse=True, but forward\(..., sparse=hits\) raised "
                                                        "TypeError"),
        (IgnoresExtras("proj-d"), {"takes_sparse": True}, "takes_sparse=True, but the output does not change"),
        (ReadsSparse("proj-d"), {}, "takes_sparse=False, but the output changes with sparse=: set takes_sparse=True"),
        (Placeholder("proj-d"), {"stage_outputs": True}, r"stage_outputs=True, but forward\(..., return_stages=True\) "
                                                         "raised TypeError"),
        (IgnoresExtras("proj-d"), {"stage_outputs": True}, "returned Tensor, not a list"),
        (Stages("proj-d"), {}, "returns a list: set stage_outputs=True"),
    ],
)
def test_a_card_that_says_otherwise_fails(model, fields, message):
    with pytest.raises(AssertionError, match=rf"check_model\({type(model).__name__} \[.+\]\): .*{message}"):
        check_model(model, sizes=SIZES[:1], card=_card(**fields), torchscript=False, onnx=False)


class EvenOnly(Placeholder):
    """Works only at even sizes of at least 16x16, as its card says."""

    def forward(self, rgb, depth=None):
        h, w = rgb.shape[-2:]
        if h % 2 or w % 2 or h < 16 or w < 16:
            raise ValueError(f"EvenOnly needs even sizes of at least 16x16, got {h}x{w}")
        return super().forward(rgb, depth)


def test_input_sizes_fit_the_default_sizes_and_refuse_others():
    sizes = msdpn_models.InputSizes(multiple=2, minimum=(16, 16))
    assert str(sizes) == "multiples of 2, at least 16x16 (HxW)" and str(msdpn_models.InputSizes()) == "any size"
    assert sizes.problem((19, 29)) == "height 19 is not a multiple of 2" and sizes.problem((8, 20)) == \
        "height 8 is below the minimum 16"
    assert sizes.fit((57, 83)) == (58, 84) and sizes.fit((1, 1)) == (16, 16) and sizes.accepts((16, 18))
    report = check_model(EvenOnly("proj-d"), card=_card(input_sizes=sizes), onnx=False)
    assert report.methods[0].sizes == ((64, 80), (58, 84), (46, 62))  # DEFAULT_SIZES, rounded up
    with pytest.raises(ValueError, match=r"size 19x29 is not one its card accepts \(width 29|height 19"):
        check_model(EvenOnly("proj-d"), sizes=SIZES, card=_card(input_sizes=sizes))
    # without the card the odd default sizes break it
    with pytest.raises(AssertionError, match="forward at 57x83 raised ValueError"):
        check_model(EvenOnly("proj-d"), onnx=False, torchscript=False)
    with pytest.raises(ValueError, match="multiple must be"):
        msdpn_models.InputSizes(multiple=0)
    with pytest.raises(ValueError, match="input_sizes must be a msdpn_models.InputSizes"):
        _card(input_sizes=(32, 32))


def test_list_models_takes_a_pattern_as_timm_does():
    everything = msdpn_models.list_models()
    assert msdpn_models.list_models("*") == everything and "msdpn" in everything
    assert msdpn_models.list_models("msdpn*") == [n for n in everything if n.startswith("msdpn")]
    assert msdpn_models.list_models("*-cspn") == ["cheng-cspn"]
    assert msdpn_models.list_models(["liao", "ma-*"]) == ["liao", "ma-karaman"]
    assert msdpn_models.list_models("MSDPN*") == [] and msdpn_models.list_models("nothing*") == []


def test_builtin_cards_say_what_msdpn_bench_used_to_guess():
    assert msdpn_models.get_card("cheng-cspn").takes_sparse
    assert not any(msdpn_models.get_card(n).takes_sparse for n in ("msdpn", "liao", "ma-karaman"))
    assert msdpn_models.get_card("msdpn").stage_outputs
    assert all(str(msdpn_models.get_card(n).input_sizes) == "any size" for n in msdpn_models.list_models())
    model = msdpn_models.create_model("cheng-cspn", input_method="ref-d")
    assert msdpn_models.card_of(model) is msdpn_models.get_card("cheng-cspn")
    assert msdpn_models.card_of(nn.Conv2d(1, 1, 1)) is None and msdpn_models.card_of("msdpn") is None
