"""Building blocks: ResNet layout and checkpoint loading, un-pooling, UpProj, CSFA, CSPN, fusion."""

from __future__ import annotations

import math

import pytest
import torch
import torch.nn.functional as F
from msdpn_models.blocks import (
    CSFA,
    CSPN,
    BinHead,
    ResNetEncoder,
    UpProj,
    UpProjCat,
    bin_centres,
    conv_bn,
    fused,
    load_imagenet_weights,
    normalize_affinity,
    reference_unpool,
    unfused,
    unpool,
    unpool_conv,
    unpool_conv_bn,
)
from msdpn_models.blocks.fused import frozen
from safetensors.torch import save_file
from torch import nn


def torchvision_keys(arch: str) -> set[str]:
    """state_dict keys of torchvision's resnet, written out from its documented layout."""
    basic = arch in ("resnet18", "resnet34")
    counts = {"resnet18": (2, 2, 2, 2), "resnet34": (3, 4, 6, 3), "resnet50": (3, 4, 6, 3)}[arch]
    bn = ("weight", "bias", "running_mean", "running_var", "num_batches_tracked")
    keys = {"conv1.weight", "fc.weight", "fc.bias"} | {f"bn1.{s}" for s in bn}
    for i, count in enumerate(counts, start=1):
        for j in range(count):
            p = f"layer{i}.{j}"
            for n in (1, 2) if basic else (1, 2, 3):
                keys |= {f"{p}.conv{n}.weight"} | {f"{p}.bn{n}.{s}" for s in bn}
            if j == 0 and (i > 1 or not basic):
                keys |= {f"{p}.downsample.0.weight"} | {f"{p}.downsample.1.{s}" for s in bn}
    return keys


@pytest.mark.parametrize(
    ("arch", "params", "tensors"),
    # torchvision's published totals minus the 1000-class fc (512*1000+1000, 2048*1000+1000)
    [("resnet18", 11_689_512 - 513_000, 60), ("resnet34", 21_797_672 - 513_000, 108),
     ("resnet50", 25_557_032 - 2_049_000, 159)],
)  # fmt: skip
def test_encoder_matches_torchvision_layout(arch: str, params: int, tensors: int) -> None:
    with torch.device("meta"):
        enc = ResNetEncoder(arch, in_channels=3)
    assert set(enc.state_dict()) | {"fc.weight", "fc.bias"} == torchvision_keys(arch)
    assert sum(p.numel() for p in enc.parameters()) == params
    assert len(list(enc.parameters())) == tensors


def fake_checkpoint(arch: str) -> dict[str, torch.Tensor]:
    """A torchvision-layout state_dict with random values, fc included, as torchvision saves it."""
    gen = torch.Generator().manual_seed(0)
    ref = ResNetEncoder(arch, in_channels=3).state_dict()
    state = {
        k: torch.randn(v.shape, generator=gen) if v.is_floating_point() else v
        for k, v in ref.items()
    }
    width = 512 if arch == "resnet18" else 2048
    state["fc.weight"] = torch.randn(1000, width, generator=gen)
    state["fc.bias"] = torch.randn(1000, generator=gen)
    return state


def test_load_rgb_checkpoint_exactly(tmp_path) -> None:
    state = fake_checkpoint("resnet18")
    torch.save(state, tmp_path / "resnet18.pth")
    enc = ResNetEncoder("resnet18", 3)
    load_imagenet_weights(enc, tmp_path / "resnet18.pth")
    for key, value in enc.state_dict().items():
        assert torch.equal(value, state[key]), key


def test_load_four_channel_stem_copies_rgb_and_draws_depth(tmp_path) -> None:
    state = fake_checkpoint("resnet18")
    save_file(state, str(tmp_path / "resnet18.safetensors"))
    enc = ResNetEncoder("resnet18", 4)
    load_imagenet_weights(
        enc, tmp_path / "resnet18.safetensors", generator=torch.Generator().manual_seed(1)
    )
    w = enc.conv1.weight.detach()
    assert torch.equal(w[:, :3], state["conv1.weight"])
    assert torch.equal(enc.bn1.weight.detach(), state["bn1.weight"])
    assert torch.equal(enc.layer4[1].conv2.weight.detach(), state["layer4.1.conv2.weight"])
    # sparse-to-dense's init: normal(0, sqrt(2 / (7 * 7 * 64))), 3136 samples
    std = math.sqrt(2 / (7 * 7 * 64))
    assert abs(w[:, 3].std().item() - std) < 0.1 * std
    assert abs(w[:, 3].mean().item()) < 0.1 * std


def test_reinit_stem_ignores_checkpoint_stem(tmp_path) -> None:
    state = fake_checkpoint("resnet50")
    del state["bn1.num_batches_tracked"]  # checkpoints older than torch 0.4.1 lack these
    torch.save(state, tmp_path / "r50.pth")
    enc = ResNetEncoder("resnet50", 4)
    load_imagenet_weights(enc, tmp_path / "r50.pth", stem="reinit")
    assert not torch.equal(enc.conv1.weight.detach()[:, :3], state["conv1.weight"])
    assert torch.equal(enc.bn1.weight.detach(), torch.ones(64))
    assert torch.equal(enc.bn1.running_mean, torch.zeros(64))
    assert torch.equal(enc.layer3[5].bn3.running_var, state["layer3.5.bn3.running_var"])


def test_checkpoint_of_other_depth_is_refused(tmp_path) -> None:
    torch.save(fake_checkpoint("resnet18"), tmp_path / "r18.pth")
    with pytest.raises(ValueError, match="not a torchvision resnet34"):
        load_imagenet_weights(ResNetEncoder("resnet34", 3), tmp_path / "r18.pth")


def test_encoder_feature_sizes_round_up() -> None:
    feats = ResNetEncoder("resnet18", 4).eval()(torch.rand(1, 4, 65, 81))
    assert [tuple(f.shape[1:]) for f in feats] == [
        (64, 33, 41), (64, 17, 21), (128, 9, 11), (256, 5, 6), (512, 3, 3),
    ]  # fmt: skip


def test_unpool_places_values_top_left() -> None:
    x = torch.arange(1.0, 7.0).view(1, 1, 2, 3)
    out = unpool(x)
    expected = torch.tensor(
        [[1, 0, 2, 0, 3, 0], [0, 0, 0, 0, 0, 0], [4, 0, 5, 0, 6, 0], [0, 0, 0, 0, 0, 0]],
        dtype=torch.float32,
    )
    assert torch.equal(out[0, 0], expected)
    assert torch.equal(unpool(x, (3, 5))[0, 0], expected[:3, :5])


def test_upproj_and_upproj_cat_shapes_and_no_bias() -> None:
    up, cat = UpProj(8, 4), UpProjCat(8, 4)
    assert tuple(up(torch.rand(2, 8, 5, 6)).shape) == (2, 4, 10, 12)
    assert tuple(up(torch.rand(2, 8, 5, 6), (9, 11)).shape) == (2, 4, 9, 11)
    assert tuple(cat(torch.rand(2, 8, 5, 6), torch.rand(2, 4, 9, 11)).shape) == (2, 4, 9, 11)
    convs = [m for m in (*up.modules(), *cat.modules()) if isinstance(m, torch.nn.Conv2d)]
    assert len(convs) == 7 and all(c.bias is None for c in convs)
    assert [c.kernel_size for c in cat.modules() if isinstance(c, torch.nn.Conv2d)] == [
        (5, 5), (3, 3), (3, 3), (5, 5),
    ]  # fmt: skip


def test_upproj_equals_its_definition() -> None:
    torch.manual_seed(0)
    up = UpProj(3, 2).eval()
    x = torch.rand(1, 3, 4, 5)
    u = torch.zeros(1, 3, 8, 10)
    u[:, :, ::2, ::2] = x
    a = up.conv2(F.relu(up.conv1(u)))
    assert torch.allclose(up(x), F.relu(a + up.shortcut(u)), atol=1e-5)
    cat, skip = UpProjCat(3, 2).eval(), torch.rand(1, 2, 7, 9)
    b = torch.cat((F.relu(cat.conv1(u[:, :, :7, :9])), skip), 1)
    b = cat.conv2(F.relu(cat.fuse(b)))
    assert torch.allclose(cat(x, skip), F.relu(b + cat.shortcut(u[:, :, :7, :9])), atol=1e-5)


def test_csfa_modes() -> None:
    enc = [torch.rand(1, c, s, s) for c, s in ((4, 8), (4, 4), (8, 2), (16, 1))]
    dec = [torch.rand_like(e) for e in enc]
    assert CSFA((4, 4, 8, 16), "none")(enc, dec) is None
    for got, e, d in zip(CSFA((4, 4, 8, 16), "connection")(enc, dec), enc, dec, strict=True):
        assert torch.equal(got, e + d)
    conv = CSFA((4, 4, 8, 16), "conv")
    assert sum(p.numel() for p in conv.parameters()) == 2 * (16 + 16 + 64 + 256)
    assert all(
        m.bias is None and m.kernel_size == (1, 1)
        for m in conv.modules()
        if isinstance(m, torch.nn.Conv2d)
    )
    out = conv(enc, dec)
    assert torch.allclose(
        out[2], F.conv2d(enc[2], conv.phi[2].weight) + F.conv2d(dec[2], conv.psi[2].weight)
    )
    with pytest.raises(ValueError, match="csfa must be one of"):
        CSFA((4,), "both")


def test_affinity_normalisation() -> None:
    a = torch.tensor([1.0, -2.0, 0.5, 0.0, 0.5, 0.0, 0.0, 0.0]).view(1, 8, 1, 1)
    signed = normalize_affinity(a, "signed")[0, :, 0, 0]
    assert torch.allclose(signed[[0, 1, 2, 3, 5, 6, 7, 8]], a.flatten() / 4.0)
    assert torch.isclose(signed[4], torch.tensor(1.0 - (1 - 2 + 0.5 + 0.5) / 4.0))
    absolute = normalize_affinity(a)[0, :, 0, 0]  # default "abs": |a| / sum |a|, centre 0
    assert torch.allclose(absolute[[0, 1, 2, 3, 5, 6, 7, 8]], a.flatten().abs() / 4.0)
    assert torch.isclose(absolute[4], torch.tensor(0.0))
    for norm in ("abs", "signed"):
        rand = normalize_affinity(torch.randn(2, 8, 5, 6), norm)
        assert torch.allclose(rand.sum(1), torch.ones(2, 5, 6))
        assert (torch.cat((rand[:, :4], rand[:, 5:]), 1).abs().sum(1) <= 1 + 1e-6).all()
        assert torch.equal(
            normalize_affinity(torch.zeros(1, 8, 2, 2), norm)[:, 4], torch.ones(1, 2, 2)
        )
    with pytest.raises(ValueError, match="affinity norm must be one of"):
        normalize_affinity(a, "softmax")


OFFSETS = [(dy, dx) for dy in (-1, 0, 1) for dx in (-1, 0, 1)]


def off_image_zeroed(aff: torch.Tensor) -> torch.Tensor:
    """Affinities with the neighbours outside the image set to 0, offset by offset."""
    aff = aff.clone()
    for i, (dy, dx) in enumerate(o for o in OFFSETS if o != (0, 0)):
        if dy == -1:
            aff[:, i, 0] = 0
        if dy == 1:
            aff[:, i, -1] = 0
        if dx == -1:
            aff[:, i, :, 0] = 0
        if dx == 1:
            aff[:, i, :, -1] = 0
    return aff


def naive_cspn_step(depth: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
    """One propagation step written offset by offset."""
    padded = F.pad(depth, (1, 1, 1, 1))
    h, w = depth.shape[2:]
    out = torch.zeros_like(depth)
    for i, (dy, dx) in enumerate(OFFSETS):
        out += weights[:, i : i + 1] * padded[:, :, 1 + dy : 1 + dy + h, 1 + dx : 1 + dx + w]
    return out


@pytest.mark.parametrize("norm", ["abs", "signed"])
def test_cspn_matches_naive_propagation_and_reimposes(norm: str) -> None:
    torch.manual_seed(0)
    depth, aff = torch.rand(2, 1, 6, 7) * 5, torch.randn(2, 8, 6, 7)
    sparse = torch.zeros(2, 1, 6, 7)
    sparse[:, :, 3, ::2] = torch.rand(2, 1, 4) * 5 + 1
    weights = normalize_affinity(off_image_zeroed(aff), norm)
    expected = depth
    for _ in range(3):
        expected = naive_cspn_step(expected, weights)
        expected = torch.where(sparse > 0, sparse, expected)
    got = CSPN(3, norm)(depth, aff, sparse)
    assert torch.allclose(got, expected, atol=1e-5)
    assert torch.equal(got[sparse > 0], sparse[sparse > 0])
    twice = naive_cspn_step(naive_cspn_step(depth, weights), weights)
    assert torch.allclose(CSPN(2, norm)(depth, aff), twice, atol=1e-5)
    assert torch.equal(CSPN(0, norm)(depth, aff, sparse), depth)
    assert CSPN().steps == 24 and CSPN().norm == "abs"


@pytest.mark.parametrize("norm", ["abs", "signed"])
def test_cspn_keeps_a_constant_map_constant_up_to_the_border(norm: str) -> None:
    depth = torch.full((1, 1, 9, 9), 3.0)
    assert torch.allclose(CSPN(5, norm)(depth, torch.randn(1, 8, 9, 9)), depth, atol=1e-4)


def test_abs_propagation_stays_within_the_input_range() -> None:
    torch.manual_seed(0)
    depth = torch.rand(1, 1, 16, 16) * 10
    out = CSPN(24)(depth, torch.randn(1, 8, 16, 16))
    assert out.min() >= depth.min() - 1e-5 and out.max() <= depth.max() + 1e-5


def test_bin_head_is_a_soft_expectation() -> None:
    centres = bin_centres(5, -2.0, 2.0, "linear")
    head = BinHead(3, centres)
    x = torch.rand(1, 3, 4, 5)
    value, logits = head(x, (7, 9))
    assert tuple(logits.shape) == (1, 5, 7, 9) and tuple(value.shape) == (1, 1, 7, 9)
    assert torch.allclose(
        value, (logits.softmax(1) * centres.view(1, 5, 1, 1)).sum(1, keepdim=True)
    )
    log = bin_centres(4, 0.1, 100.0, "log")
    assert torch.allclose(log, torch.tensor([0.1, 1.0, 10.0, 100.0]))
    with pytest.raises(ValueError, match="log-spaced bins need low > 0"):
        bin_centres(4, -1.0, 1.0, "log")


@pytest.mark.parametrize("k", [3, 5])
@pytest.mark.parametrize(
    ("hw", "size"), [((4, 5), None), ((4, 5), (7, 9)), ((3, 3), (5, 6)), ((1, 2), (2, 3))]
)
def test_unpool_conv_equals_conv_of_the_unpooled_map(k, hw, size) -> None:
    torch.manual_seed(k)
    x, weight = torch.randn(2, 3, *hw), torch.randn(4, 3, k, k)
    want = F.conv2d(unpool(x, size), weight, padding=k // 2)
    assert torch.allclose(unpool_conv(x, weight, size), want, atol=1e-5)
    with reference_unpool():
        assert torch.equal(unpool_conv(x, weight, size), want)


@pytest.mark.parametrize("fmt", [torch.contiguous_format, torch.channels_last])
def test_unpool_conv_of_an_odd_size_is_dense_in_memory(fmt) -> None:
    # a cropped view's strides sent BatchNorm and ReLU down torch's slow strided paths
    x = torch.randn(2, 8, 4, 5).contiguous(memory_format=fmt)
    out = unpool_conv(x, torch.randn(6, 8, 5, 5), (7, 9))
    assert tuple(out.shape) == (2, 6, 7, 9)
    assert out.is_contiguous() or out.is_contiguous(memory_format=torch.channels_last)


def test_unpool_conv_refuses_crops_that_drop_values() -> None:
    with pytest.raises(ValueError, match="cannot crop"):
        unpool_conv(torch.rand(1, 1, 4, 4), torch.rand(1, 1, 5, 5), (6, 8))


def test_upproj_cached_kernels_follow_weight_updates() -> None:
    torch.manual_seed(0)
    up, x = UpProj(4, 2).eval(), torch.rand(1, 4, 3, 5)
    with torch.no_grad():
        first = up(x)
        up.conv1[0].weight.mul_(2.0)  # in-place update: the cache must notice
        with reference_unpool():
            want = up(x)
        assert torch.allclose(up(x), want, atol=1e-5) and not torch.allclose(first, want)
    grad = UpProj(4, 2)
    grad(x).sum().backward()
    assert grad.conv1[0].weight.grad is not None and grad.shortcut[0].weight.grad.abs().sum() > 0


def eval_bn(c: int, seed: int = 0) -> nn.BatchNorm2d:
    """An eval-mode BN with statistics and affine parameters away from the identity."""
    gen = torch.Generator().manual_seed(seed)
    bn = nn.BatchNorm2d(c).eval()
    with torch.no_grad():
        bn.running_mean.copy_(torch.randn(c, generator=gen) * 0.3)
        bn.running_var.copy_(torch.rand(c, generator=gen) + 0.5)
        bn.weight.copy_(torch.rand(c, generator=gen) + 0.5)
        bn.bias.copy_(torch.randn(c, generator=gen) * 0.3)
    return bn


def onednn_ops(fn) -> set[str]:
    """Names of the fused oneDNN operators ``fn()`` runs."""
    with torch.profiler.profile() as prof:
        fn()
    return {e.key for e in prof.key_averages() if e.key.startswith("mkldnn::")}


@pytest.mark.parametrize("relu", [False, True])
@pytest.mark.parametrize("residual", [False, True])
@pytest.mark.parametrize("channels_last", [False, True])
def test_frozen_conv_bn_equals_the_layers(relu: bool, residual: bool, channels_last: bool) -> None:
    torch.manual_seed(0)
    conv, bn = nn.Conv2d(6, 8, 3, 2, 1, bias=False), eval_bn(8)
    x = torch.randn(2, 6, 9, 11)
    x = x.contiguous(memory_format=torch.channels_last) if channels_last else x
    r = torch.randn(2, 8, 5, 6) if residual else None
    want = bn(conv(x)) + (0 if r is None else r)
    want = F.relu(want) if relu else want
    with torch.no_grad():
        assert frozen(x, bn)
        got = conv_bn(x, conv, bn, relu=relu, residual=r)
        assert onednn_ops(lambda: conv_bn(x, conv, bn, relu=relu, residual=r))
        with unfused():
            assert not onednn_ops(lambda: conv_bn(x, conv, bn, relu=relu, residual=r))
    assert torch.allclose(got, want, rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("k", [3, 5])
@pytest.mark.parametrize(("hw", "size"), [((4, 5), None), ((4, 5), (7, 9)), ((3, 3), (5, 6))])
def test_frozen_unpool_conv_bn_equals_the_layers(k: int, hw, size) -> None:
    torch.manual_seed(k)
    conv, bn = nn.Conv2d(3, 4, k, 1, k // 2, bias=False), eval_bn(4)
    x = torch.randn(2, 3, *hw)
    want = F.relu(bn(conv(unpool(x, size))))
    with torch.no_grad():
        got = unpool_conv_bn(x, conv, bn, size, relu=True)
        assert "mkldnn::_convolution_transpose_pointwise" in onednn_ops(
            lambda: unpool_conv_bn(x, conv, bn, size, relu=True)
        )
    assert torch.allclose(got, want, rtol=1e-5, atol=1e-5)


def test_fusion_only_where_nothing_else_notices() -> None:
    bn, x = eval_bn(4), torch.rand(1, 4, 5, 5)
    assert not frozen(x, bn)  # autograd on
    with torch.no_grad():
        assert frozen(x, bn) and frozen(x) and not frozen(x, nn.BatchNorm2d(4).train())
        assert not frozen(x.double(), bn) and not frozen(x.to("meta"), bn)
        with reference_unpool():
            assert not frozen(x, bn)
        with torch.autocast("cpu", dtype=torch.bfloat16):  # fp32 primitives would drop the bf16
            assert not frozen(x, bn)
            conv = nn.Conv2d(4, 4, 3, 1, 1, bias=False)
            assert conv_bn(x, conv, bn).dtype == torch.bfloat16


def test_frozen_weights_follow_weight_and_statistics_updates() -> None:
    torch.manual_seed(0)
    conv, bn, x = nn.Conv2d(4, 4, 3, 1, 1, bias=False), eval_bn(4), torch.randn(1, 4, 6, 6)
    with torch.no_grad():
        first = conv_bn(x, conv, bn)
        conv.weight.mul_(2.0)
        bn.running_mean.add_(1.0)  # e.g. a training step or load_state_dict in between
        got = conv_bn(x, conv, bn)
        with unfused():
            want = conv_bn(x, conv, bn)
        assert torch.allclose(got, want, atol=1e-5) and not torch.allclose(first, want)
        assert torch.allclose(conv_bn(x[:, :, :5], conv, bn), bn(conv(x[:, :, :5])), atol=1e-5)


@pytest.fixture
def without_an_op(monkeypatch):
    """A torch without one of the private oneDNN operators the frozen path calls."""
    monkeypatch.setattr(fused, "FUSED_OPS", (*fused.FUSED_OPS, "_convolution_pointwise.no_such_overload"))
    fused.fused_ops_available.cache_clear()
    yield
    monkeypatch.undo()
    fused.fused_ops_available.cache_clear()


def test_a_torch_without_the_onednn_ops_runs_the_layers(without_an_op, caplog) -> None:
    torch.manual_seed(0)
    conv, bn, up = nn.Conv2d(6, 8, 3, 1, 1, bias=False), eval_bn(8), nn.Conv2d(8, 4, 3, 1, 1, bias=False)
    x = torch.randn(1, 6, 5, 7)
    with torch.no_grad():
        with unfused():
            want = unpool_conv_bn(conv_bn(x, conv, bn, relu=True), up, eval_bn(4), (9, 13), relu=True)
        with caplog.at_level("WARNING", logger="msdpn_models.blocks.fused"):
            assert not frozen(x, bn)
            run = lambda: unpool_conv_bn(conv_bn(x, conv, bn, relu=True), up, eval_bn(4), (9, 13), relu=True)  # noqa: E731
            assert not onednn_ops(run)
            got = run()
    assert torch.equal(got, want)
    [record] = caplog.records
    assert "has no torch.ops.mkldnn._convolution_pointwise.no_such_overload" in record.getMessage()
    assert "run as plain PyTorch layers" in record.getMessage()
