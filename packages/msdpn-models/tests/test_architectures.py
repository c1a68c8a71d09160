"""The four architectures: shapes at odd sizes, input methods, the ref-d rule, gradients, wiring."""

from __future__ import annotations

import pytest
import torch
from msdpn_models import ModelConfigError, create_model
from msdpn_models.architectures import BUILTIN_MODELS, MSDPN, ChengCSPN, Liao, MaKaraman
from msdpn_models.blocks import reference_unpool, unpool
from msdpn_models.cards import ModelCard
from torch import nn

BUILDERS = {name: builder for name, builder, _ in BUILTIN_MODELS}
SMALL = {
    "msdpn": {},
    "ma-karaman": {"backbone": "resnet18"},
    "liao": {"backbone": "resnet18"},
    "cheng-cspn": {},
}


def inputs(
    b: int = 1, h: int = 37, w: int = 53, seed: int = 0
) -> tuple[torch.Tensor, torch.Tensor]:
    gen = torch.Generator().manual_seed(seed)
    depth = torch.rand(b, 1, h, w, generator=gen) * 8
    depth[depth < 4] = 0  # sparse-ish: 0 = no value
    return torch.rand(b, 3, h, w, generator=gen), depth


def test_builtin_models_contract() -> None:
    assert [n for n, _, _ in BUILTIN_MODELS] == ["msdpn", "ma-karaman", "liao", "cheng-cspn"]
    for name, builder, card in BUILTIN_MODELS:
        assert isinstance(card, ModelCard) and card.name == name and callable(builder)
        assert card.defaults["input_method"] in card.input_methods
    # one check of the keys, the registry's, with its hint
    with pytest.raises(ModelConfigError, match="unknown config key\\(s\\) stage \\(did you mean stages\\?\\)"):
        create_model("msdpn", stage=3)


@pytest.mark.parametrize("name", list(BUILDERS))
@pytest.mark.parametrize("method", ["rgb", "proj-d", "ref-d"])
def test_any_size_and_every_input_method(name: str, method: str) -> None:
    model = BUILDERS[name](input_method=method, **SMALL[name]).eval()
    stem = next(m for m in model.modules() if isinstance(m, nn.Conv2d))
    assert stem.in_channels == (3 if method == "rgb" else 4)
    rgb, depth = inputs(2, 37, 53)
    with torch.no_grad():
        out = model(rgb, None if method == "rgb" else depth)
    assert tuple(out.shape) == (2, 1, 37, 53) and torch.isfinite(out).all()


def test_resnet50_variants_at_an_odd_size() -> None:
    with torch.device("meta"):  # shapes only: the same code path, nothing computed
        rgb, depth = torch.rand(1, 3, 45, 61), torch.rand(1, 1, 45, 61)
        for model in (
            MaKaraman(),
            Liao(),
            ChengCSPN(backbone="resnet50"),
            MSDPN(backbone="resnet50"),
        ):
            assert tuple(model.predict(rgb, depth).shape) == (1, 1, 45, 61)


def zero_heads(model: nn.Module) -> None:
    """Zero the final prediction convs, so the network's own output is exactly 0 (or uniform bins)."""
    heads = {
        MSDPN: ["heads.1"],
        MaKaraman: ["head"],
        Liao: ["head.conv"],
        ChengCSPN: ["depth_head", "affinity_head"],
    }
    for name in heads[type(model)]:
        nn.init.zeros_(model.get_submodule(name).weight)


@pytest.mark.parametrize("name", list(BUILDERS))
def test_ref_d_adds_the_residual_to_the_reference(name: str) -> None:
    model = BUILDERS[name](input_method="ref-d", **SMALL[name]).eval()
    rgb, ref = inputs(1, 33, 41)
    zero_heads(model)
    with torch.no_grad():
        # zero residual (liao: uniform softmax over symmetric bins, centre mean 0)
        assert torch.allclose(model(rgb, ref), ref, atol=1e-5)
        proj = model(rgb, torch.zeros_like(ref))
    assert torch.allclose(proj, torch.zeros_like(proj), atol=1e-5)


def test_ref_d_residual_is_the_network_output() -> None:
    torch.manual_seed(0)
    model = MSDPN(input_method="ref-d", stages=1).eval()
    rgb, ref = inputs(1, 33, 41)
    with torch.no_grad():
        x = torch.cat(((rgb - model.rgb_mean) / model.rgb_std, ref), 1)
        residual = model.heads[0](unpool(model.stages[0](x)[1][0], (33, 41)))
        assert torch.allclose(model(rgb, ref), residual + ref, atol=1e-6)


@pytest.mark.parametrize("name", ["msdpn", "cheng-cspn", "ma-karaman"])
def test_skipping_the_unpooled_zeros_changes_nothing(name: str) -> None:
    torch.manual_seed(0)
    model = BUILDERS[name](input_method="proj-d", **SMALL[name]).eval()
    rgb, depth = inputs(1, 35, 47)
    with torch.no_grad():
        fast = model(rgb, depth)
        with reference_unpool():
            want = model(rgb, depth)
    assert torch.allclose(fast, want, rtol=1e-4, atol=1e-4)


@pytest.mark.parametrize("method", ["ref-d", "proj-d"])
def test_msdpn_returns_every_stage(method: str) -> None:
    torch.manual_seed(0)
    model = MSDPN(input_method=method, stages=3).eval()
    rgb, depth = inputs(2, 33, 41)
    with torch.no_grad():
        stages = model(rgb, depth, return_stages=True)
        final = model(rgb, depth)
        # stage 1 by hand: its head on its own decoder output, plus ref-d for ref-d
        x = torch.cat(((rgb - model.rgb_mean) / model.rgb_std, depth), 1)
        residual = model.heads[0](unpool(model.stages[0](x)[1][0], (33, 41)))
    assert isinstance(stages, list) and len(stages) == 3
    assert all(tuple(s.shape) == (2, 1, 33, 41) for s in stages)
    assert torch.equal(stages[-1], final)
    reference = depth if method == "ref-d" else torch.zeros_like(depth)
    assert torch.allclose(stages[0], residual + reference, atol=1e-5)
    zero = MSDPN(input_method=method, stages=3).eval()
    for head in zero.heads:
        nn.init.zeros_(head.weight)
    with torch.no_grad():  # every stage's residual is 0: each prediction is ref-d (or 0)
        assert all(torch.equal(s, reference) for s in zero(rgb, depth, return_stages=True))


def test_msdpn_stages_with_a_bin_head() -> None:
    torch.manual_seed(0)
    model = MSDPN(input_method="ref-d", stages=2, head="bins", num_bins=16).eval()
    rgb, depth = inputs(1, 33, 41)
    with torch.no_grad():
        final, logits = model(rgb, depth, return_logits=True)
        stages, same_logits = model(rgb, depth, return_stages=True, return_logits=True)
    assert len(stages) == 2 and torch.equal(stages[-1], final) and torch.equal(logits, same_logits)
    readout = (logits.softmax(1) * model.bin_centres.view(1, -1, 1, 1)).sum(1, keepdim=True)
    assert torch.allclose(stages[-1], readout + depth, atol=1e-5)
    assert tuple(stages[0].shape) == (1, 1, 33, 41)


def test_gradients_flow_through_every_parameter() -> None:
    torch.manual_seed(0)
    model = MSDPN(input_method="proj-d", stages=2, csfa="conv").train()
    rgb, depth = inputs(2, 33, 41)
    model(rgb, depth).abs().mean().backward()
    for name, p in model.named_parameters():
        assert p.grad is not None and torch.isfinite(p.grad).all(), name
    assert model.csfa[0].phi[3].weight.grad.abs().sum() > 0
    assert model.csfa[0].psi[0].weight.grad.abs().sum() > 0


def test_cspn_gradients_reach_the_affinities() -> None:
    torch.manual_seed(0)
    model = ChengCSPN(cspn_steps=4).train()
    rgb, depth = inputs(2, 33, 41)
    model(rgb, depth).abs().mean().backward()
    assert model.affinity_head.weight.grad.abs().sum() > 0
    assert model.unet.encoder.conv1.weight.grad.abs().sum() > 0


def test_csfa_conv_with_zero_convs_is_naive_stacking() -> None:
    torch.manual_seed(0)
    conv = MSDPN(input_method="proj-d", csfa="conv").eval()
    for p in conv.csfa.parameters():
        nn.init.zeros_(p)
    naive = MSDPN(input_method="proj-d", csfa="none").eval()
    missing, unexpected = naive.load_state_dict(conv.state_dict(), strict=False)
    assert not missing and all(k.startswith("csfa.") for k in unexpected)
    linked = MSDPN(input_method="proj-d", csfa="connection").eval()
    linked.load_state_dict(naive.state_dict())
    rgb, depth = inputs(1, 33, 41)
    with torch.no_grad():
        assert torch.allclose(conv(rgb, depth), naive(rgb, depth), atol=1e-6)
        assert not torch.allclose(linked(rgb, depth), naive(rgb, depth), atol=1e-3)


def test_msdpn_stages_have_their_own_stems() -> None:
    model = MSDPN(input_method="ref-d", stages=4)
    assert [s.encoder.conv1.in_channels for s in model.stages] == [4, 1, 1, 1]
    assert len(model.csfa) == 3


@pytest.mark.parametrize(("stage_input", "method", "stems"), [
    ("map", "ref-d", [4, 1, 1]), ("features", "ref-d", [4, 64, 64]), ("rgbd+map", "ref-d", [4, 5, 5]),
    ("rgbd+map", "rgb", [3, 4, 4])])
def test_msdpn_stage_input_is_what_stage_two_sees(stage_input: str, method: str, stems: list[int]) -> None:
    torch.manual_seed(0)
    model = MSDPN(input_method=method, stages=3, stage_input=stage_input).eval()
    assert [s.encoder.conv1.in_channels for s in model.stages] == stems
    rgb, depth = inputs(2, 33, 41)
    depth = depth if method != "rgb" else None
    with torch.no_grad():
        # stage 2 by hand, on the input stage_input names, with stage 1's CSFA terms
        x = (rgb - model.rgb_mean) / model.rgb_std
        x = x if depth is None else torch.cat((x, depth), 1)
        enc, dec = model.stages[0](x)
        pred = model.heads[0](unpool(dec[0], (33, 41)))
        given = {"map": pred, "features": unpool(dec[0], (33, 41)), "rgbd+map": torch.cat((x, pred), 1)}[stage_input]
        second = model.heads[1](unpool(model.stages[1](given, model.csfa[0](enc[:4], dec))[1][0], (33, 41)))
        stages = model(rgb, depth, return_stages=True)
    reference = depth if method == "ref-d" else 0.0
    assert len(stages) == 3 and torch.allclose(stages[1], second + reference, atol=1e-4)
    model.train()
    model(rgb, depth).abs().mean().backward()  # every stem is on the path to the output
    assert all(s.encoder.conv1.weight.grad.abs().sum() > 0 for s in model.stages)
    with pytest.raises(ValueError, match="stage_input must be one of"):
        MSDPN(stage_input="image")


def test_cheng_cspn_reimposes_the_sparse_hits() -> None:
    torch.manual_seed(0)
    rgb, proj = inputs(1, 33, 41)
    hits = proj > 0
    with torch.no_grad():
        out = ChengCSPN(input_method="proj-d", cspn_steps=3).eval()(rgb, proj)
        assert torch.equal(out[hits], proj[hits])
        ref = torch.full_like(proj, 2.5)
        model = ChengCSPN(input_method="ref-d", cspn_steps=3).eval()
        assert torch.equal(model(rgb, ref, sparse=proj)[hits], proj[hits])
        assert not torch.equal(model(rgb, ref)[hits], proj[hits])


def test_bin_heads_return_logits() -> None:
    rgb, depth = inputs(1, 33, 41)
    liao = Liao(input_method="proj-d", backbone="resnet18", num_bins=16).eval()
    out, logits = liao(rgb, depth, return_logits=True)
    assert tuple(logits.shape) == (1, 16, 33, 41)
    assert liao.bin_centres.min() > 0  # depth bins without a reference
    assert torch.allclose(
        out, (logits.softmax(1) * liao.bin_centres.view(1, -1, 1, 1)).sum(1, keepdim=True)
    )
    msdpn = MSDPN(input_method="ref-d", stages=1, head="bins").eval()
    _, logits = msdpn(rgb, depth, return_logits=True)
    assert logits.shape[1] == 80 and msdpn.bin_centres.shape == (80,)
    assert not hasattr(MSDPN(stages=1), "bin_centres")
    with pytest.raises(ValueError, match="has no bin head"):
        MaKaraman(backbone="resnet18")(rgb, depth, return_logits=True)


def test_bad_inputs_are_refused() -> None:
    model = MSDPN(input_method="proj-d", stages=1).eval()
    rgb, depth = inputs(1, 33, 41)
    with pytest.raises(ValueError, match="needs a depth image"):
        model(rgb)
    with pytest.raises(ValueError, match=r"depth must be \(1, 1, 33, 41\)"):
        model(rgb, depth[:, :, :-1])
    with pytest.raises(ValueError, match="rgb must be"):
        model(rgb[:, :2], depth)
    with pytest.raises(ValueError, match="input_method must be one of"):
        MSDPN(input_method="lidar")


def test_predict_is_eval_and_no_grad() -> None:
    model = MSDPN(input_method="proj-d", stages=1).train()
    rgb, depth = inputs(1, 33, 41)
    out = model.predict(rgb, depth)
    assert not out.requires_grad and model.training
    model.eval()
    with torch.no_grad():
        assert torch.allclose(out, model(rgb, depth))


def test_normalisation_buffers_are_not_saved() -> None:
    state = MSDPN(stages=1).state_dict()
    assert "rgb_mean" not in state and "stages.0.encoder.conv1.weight" in state


def test_created_through_the_registry() -> None:
    import msdpn_models

    model = msdpn_models.create_model("msdpn", input_method="proj-d", stages=1, csfa="none")
    assert isinstance(model, MSDPN) and model.input_method == "proj-d" and len(model.stages) == 1
    assert msdpn_models.get_card("liao").paper_params == 48.7e6
    rgb, depth = inputs(1, 33, 41)
    assert tuple(model.predict(rgb, depth).shape) == (1, 1, 33, 41)
