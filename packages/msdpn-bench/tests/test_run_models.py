"""The bench's model glue: ImageNet weights into encoders, sparse= only where accepted."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
from msdpn_bench.run_models import BenchModelError, accepts_sparse, create, load_backbone_weights
from msdpn_models.blocks.resnet import ResNetEncoder


def test_imagenet_weights_fill_every_encoder_by_arch(tmp_path: Path) -> None:
    torch.manual_seed(1)
    imagenet = ResNetEncoder("resnet18", in_channels=3).state_dict()
    imagenet["fc.weight"] = torch.zeros(1000, 512)  # torchvision checkpoints carry the classifier
    path = tmp_path / "resnet18.pth"
    torch.save(imagenet, path)
    model = create("msdpn", "ref-d", {"stages": 1})
    load_backbone_weights(model, {"resnet18": str(path)})
    (encoder,) = [m for m in model.modules() if isinstance(m, ResNetEncoder)]
    assert torch.equal(encoder.state_dict()["conv1.weight"][:, :3], imagenet["conv1.weight"])
    assert torch.equal(encoder.state_dict()["layer4.1.conv2.weight"], imagenet["layer4.1.conv2.weight"])
    with pytest.raises(BenchModelError, match="no checkpoint for resnet18"):
        load_backbone_weights(model, {"resnet50": str(path)})
    with pytest.raises(BenchModelError, match="no ResNet encoder"):
        load_backbone_weights(create("example-unet", "rgb"), str(path))
    with pytest.raises(BenchModelError, match="no such ImageNet checkpoint"):
        load_backbone_weights(model, str(tmp_path / "missing.pth"))


def test_sparse_goes_only_to_models_that_take_it() -> None:
    assert accepts_sparse(create("cheng-cspn", "proj-d"))
    assert not accepts_sparse(create("example-unet", "proj-d"))


def test_registry_errors_are_user_errors() -> None:
    with pytest.raises(BenchModelError, match="unknown model 'nope': .*known models: .*msdpn"):
        create("nope", "rgb")
    with pytest.raises(BenchModelError, match="msdpn"):
        create("msdpn", "rgb", {"stagez": 2})


def test_liao_loss_uses_the_bin_head_and_l1_the_reference() -> None:
    from msdpn_bench.config import build_config
    from msdpn_bench.run_models import make_loss, model_inputs

    torch.manual_seed(0)
    batch = {"rgb": torch.rand(2, 3, 32, 32), "depth": torch.full((2, 1, 32, 32), 2.0),
             "proj_d": torch.zeros(2, 1, 32, 32), "gt": torch.full((2, 1, 32, 32), 2.5),
             "mask": torch.ones(2, 1, 32, 32, dtype=torch.bool)}
    cfg = build_config("quick", overrides=["loss=liao", "model_args.msdpn.head=bins"])
    model = create("msdpn", "ref-d", cfg.builder_args)
    args, kwargs, targets = model_inputs(batch, "ref-d", torch.device("cpu"), sparse=accepts_sparse(model))
    liao = make_loss(cfg)(model, args, kwargs, targets)
    l1 = make_loss(build_config("quick", overrides=["model_args.msdpn.head=bins"]))(model, args, kwargs, targets)
    assert liao.item() > l1.item() > 0  # L_r + L_c > L_r
    liao.backward()
    assert all(p.grad is not None for p in model.parameters() if p.requires_grad)


@pytest.mark.parametrize("kind", ["l1", "liao"])
def test_every_stage_supervised_adds_each_stages_l1(kind: str) -> None:
    from msdpn_bench.config import build_config
    from msdpn_bench.run_models import make_loss, model_inputs
    from msdpn_models.losses import residual_l1

    torch.manual_seed(0)
    batch = {"rgb": torch.rand(2, 3, 32, 32), "depth": torch.full((2, 1, 32, 32), 2.0),
             "proj_d": torch.zeros(2, 1, 32, 32), "gt": torch.full((2, 1, 32, 32), 2.5),
             "mask": torch.ones(2, 1, 32, 32, dtype=torch.bool)}
    head = ["model_args.msdpn.head=bins"] if kind == "liao" else []
    sets = [f"loss.kind={kind}", "model_args.msdpn.stages=3", *head]
    model = create("msdpn", "ref-d", build_config("quick", overrides=sets).builder_args)
    args, kwargs, targets = model_inputs(batch, "ref-d", torch.device("cpu"), sparse=accepts_sparse(model))
    last = make_loss(build_config("quick", overrides=sets))(model, args, kwargs, targets)
    every = make_loss(build_config("quick", overrides=[*sets, "loss.stages=all"]))(model, args, kwargs, targets)
    stages = model(*args, return_stages=True)
    extra = sum(residual_l1(s, targets["gt"], args[1]) for s in stages[:-1])
    assert torch.allclose(every, last + extra, rtol=1e-5) and extra.item() > 0
    every.backward()
    # a one-stage model has only its output: "all" is "last"
    one = create("example-unet", "ref-d")
    cfg = build_config("quick", overrides=["loss.stages=all", "model=example-unet"])
    assert torch.equal(make_loss(cfg)(one, args, {}, targets),
                       make_loss(cfg.replace(loss=build_config("quick").loss))(one, args, {}, targets))
