"""``weights = "imagenet"`` and ``--weights imagenet``: torch's hub cache, pre-filled, no network."""

from __future__ import annotations

import hashlib
import io
import socket
from pathlib import Path

import pytest
import torch
from click.testing import CliRunner
from msdpn_bench import train as bench_train
from msdpn_bench.cli import main
from msdpn_bench.run_models import BenchModelError, create, load_backbone_weights
from msdpn_models.blocks.resnet import ResNetEncoder
from msdpn_models.pretrained import IMAGENET_URLS

#: msdpn with one stage on the tiny store, one step
RUN = ("model_args.msdpn.stages=1", "data.size=[48, 64]", "optim.epochs=1", "optim.batch_size=4",
       "data.max_train_frames=4", "data.num_workers=0")


@pytest.fixture(scope="module")
def imagenet() -> tuple[dict[str, torch.Tensor], str, bytes]:
    """A random ResNet-18 state dict named as torchvision's, its file name with the hash prefix
    of its bytes, and the bytes."""
    torch.manual_seed(5)
    state = ResNetEncoder("resnet18", in_channels=3).state_dict()
    state["fc.weight"], state["fc.bias"] = torch.randn(1000, 512), torch.zeros(1000)
    buffer = io.BytesIO()
    torch.save(state, buffer)
    data = buffer.getvalue()
    return state, f"resnet18-{hashlib.sha256(data).hexdigest()[:8]}.pth", data


@pytest.fixture
def offline(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, imagenet) -> Path:
    """An empty ``$TORCH_HOME`` and resnet18's URL on a closed loopback port; returns the path
    the checkpoint has in the cache (not written)."""
    _, name, _ = imagenet
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    monkeypatch.setenv("TORCH_HOME", str(tmp_path / "torch"))
    monkeypatch.setitem(IMAGENET_URLS, "resnet18", f"http://127.0.0.1:{port}/{name}")
    return tmp_path / "torch" / "hub" / "checkpoints" / name


@pytest.fixture
def cached(offline: Path, imagenet) -> Path:
    """``offline``, with the checkpoint already in the cache."""
    offline.parent.mkdir(parents=True)
    offline.write_bytes(imagenet[2])
    return offline


def _encoders(model: torch.nn.Module) -> list[ResNetEncoder]:
    return [m for m in model.modules() if isinstance(m, ResNetEncoder)]


def test_imagenet_fills_the_encoders_from_the_cache(cached: Path, imagenet) -> None:
    state = imagenet[0]
    model = create("msdpn", "ref-d", {"stages": 2})
    load_backbone_weights(model, "imagenet")
    first, second = (e.state_dict() for e in _encoders(model))
    assert torch.equal(first["conv1.weight"][:, :3], state["conv1.weight"])
    assert all(torch.equal(second[k], state[k]) for k in second if not k.startswith(("conv1.", "bn1.")))
    load_backbone_weights(model, {"resnet18": "imagenet", "resnet50": "/not/needed.pth"})
    # the paper preset's default on a plugin network without a ResNet encoder: left as it is
    unet = create("example-unet", "rgb")
    before = {k: v.clone() for k, v in unet.state_dict().items()}
    assert load_backbone_weights(unet, "imagenet") is False
    assert all(torch.equal(v, unet.state_dict()[k]) for k, v in before.items())
    with pytest.raises(BenchModelError, match="^weights: this model has no ResNet encoder"):
        load_backbone_weights(unet, {"resnet18": "imagenet"})


def test_imagenet_offline_without_the_file_names_it(offline: Path) -> None:
    with pytest.raises(BenchModelError) as err:
        load_backbone_weights(create("msdpn", "ref-d", {"stages": 1}), "imagenet")
    message = str(err.value)
    assert message.startswith(f"weights: {offline.name}: ")
    assert IMAGENET_URLS["resnet18"] in message and str(offline) in message


def test_train_weights_imagenet_end_to_end(cached: Path, imagenet, tiny_store: Path, tmp_path: Path,
                                           monkeypatch: pytest.MonkeyPatch, one_line_error) -> None:
    seen: list[dict[str, torch.Tensor]] = []

    def spy(model: torch.nn.Module, weights: str) -> None:  # the encoder right after loading
        load_backbone_weights(model, weights)
        seen.extend({k: v.clone() for k, v in e.state_dict().items()} for e in _encoders(model))

    monkeypatch.setattr(bench_train, "load_backbone_weights", spy)
    args = ["train", "--dataset", str(tiny_store), "--preset", "quick", "--model", "msdpn",
            "--input-method", "ref-d", "--weights", "imagenet", "--no-progress"]
    args += [f"--set={item}" for item in RUN]
    res = CliRunner().invoke(main, [*args, "--out", str(tmp_path / "run")])
    assert res.exit_code == 0, res.output
    assert "1 epochs done" in res.stdout
    (loaded,) = seen
    state = imagenet[0]
    assert all(torch.equal(loaded[k], state[k]) for k in loaded if not k.startswith("conv1."))
    assert torch.equal(loaded["conv1.weight"][:, :3], state["conv1.weight"])

    cached.unlink()  # offline and not cached: one line naming the file, its URL and where it goes
    one_line_error(CliRunner().invoke(main, [*args, "--out", str(tmp_path / "again")]),
                   cached.name, IMAGENET_URLS["resnet18"], str(cached))
