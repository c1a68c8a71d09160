"""ImageNet weights through torch's hub cache, served from a loopback HTTP server (no internet)."""

from __future__ import annotations

import hashlib
import http.server
import io
import re
import socket
import threading
from collections.abc import Iterator
from pathlib import Path

import msdpn_models
import pytest
import torch
from msdpn_models.blocks.resnet import ResNetEncoder
from msdpn_models.pretrained import (
    IMAGENET_URLS,
    PretrainedWeightsError,
    imagenet_cache_path,
    imagenet_checkpoint,
    imagenet_state_dict,
    load_imagenet_encoders,
)
from torch import nn


def _saved(state: dict[str, torch.Tensor], arch: str = "resnet18") -> tuple[str, bytes]:
    """(torchvision-style file name ``<arch>-<sha256[:8]>.pth``, the bytes of ``state``)."""
    buffer = io.BytesIO()
    torch.save(state, buffer)
    data = buffer.getvalue()
    return f"{arch}-{hashlib.sha256(data).hexdigest()[:8]}.pth", data


@pytest.fixture(scope="module")
def imagenet() -> dict[str, torch.Tensor]:
    """A random ResNet-18 state dict named as torchvision's, classifier included."""
    torch.manual_seed(3)
    state = ResNetEncoder("resnet18", in_channels=3).state_dict()
    state["fc.weight"], state["fc.bias"] = torch.randn(1000, 512), torch.zeros(1000)
    return state


@pytest.fixture(scope="module")
def served(imagenet: dict[str, torch.Tensor]) -> tuple[str, bytes]:
    return _saved(imagenet)


class _Files(http.server.BaseHTTPRequestHandler):
    files: dict[str, bytes] = {}

    def do_GET(self) -> None:  # noqa: N802 (http.server's name)
        data = self.files.get(self.path.lstrip("/"))
        if data is None:
            self.send_error(404)
            return
        self.send_response(200)
        self.send_header("Content-Length", str(len(data)))
        self.end_headers()
        self.wfile.write(data)

    def log_message(self, *args: object) -> None:
        """Quiet: no request lines in the test output."""


@pytest.fixture(scope="module")
def server() -> Iterator[tuple[str, dict[str, bytes]]]:
    """(base URL, {file name: bytes} it serves, 404 for any other) on 127.0.0.1."""
    httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), _Files)
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    yield f"http://127.0.0.1:{httpd.server_address[1]}", _Files.files
    httpd.shutdown()
    httpd.server_close()


@pytest.fixture
def hub(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """An empty ``$TORCH_HOME``; returns its checkpoint folder."""
    monkeypatch.setenv("TORCH_HOME", str(tmp_path / "torch"))
    return tmp_path / "torch" / "hub" / "checkpoints"


def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _point(monkeypatch: pytest.MonkeyPatch, url: str) -> None:
    monkeypatch.setitem(IMAGENET_URLS, "resnet18", url)


def test_urls_are_torchvisions_and_the_cache_follows_torch_home(hub: Path) -> None:
    assert IMAGENET_URLS == {
        "resnet18": "https://download.pytorch.org/models/resnet18-f37072fd.pth",
        "resnet34": "https://download.pytorch.org/models/resnet34-b627a593.pth",
        "resnet50": "https://download.pytorch.org/models/resnet50-0676ba61.pth",
    }
    assert imagenet_cache_path("resnet50") == hub / "resnet50-0676ba61.pth"
    with pytest.raises(PretrainedWeightsError, match="no ImageNet weights for 'resnet101'"):
        imagenet_cache_path("resnet101")


def test_download_lands_in_the_cache_then_works_offline(
    hub: Path, server, served, imagenet, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    base, files = server
    name, data = served
    monkeypatch.setitem(files, name, data)
    _point(monkeypatch, f"{base}/{name}")
    state = imagenet_state_dict("resnet18", progress=False)
    assert state.keys() == imagenet.keys()
    assert all(torch.equal(state[k], imagenet[k]) for k in imagenet)
    assert (hub / name).read_bytes() == data
    assert [p.name for p in hub.iterdir()] == [name]  # no partial download left behind
    assert "Downloading" not in "".join(capsys.readouterr())  # stdout carries a command's result

    del files[name]  # the server now answers 404: the cache alone serves it
    assert torch.equal(imagenet_state_dict("resnet18")["layer4.1.conv2.weight"], imagenet["layer4.1.conv2.weight"])
    _point(monkeypatch, f"http://127.0.0.1:{_closed_port()}/{name}")
    assert imagenet_checkpoint("resnet18") == hub / name


def test_a_prefilled_cache_fills_every_encoder_with_no_server(
    hub: Path, served, imagenet, monkeypatch: pytest.MonkeyPatch
) -> None:
    name, data = served
    hub.mkdir(parents=True)
    (hub / name).write_bytes(data)
    _point(monkeypatch, f"http://127.0.0.1:{_closed_port()}/{name}")
    model = msdpn_models.create_model("msdpn", input_method="ref-d", stages=2)
    encoders = load_imagenet_encoders(model)
    assert len(encoders) == 2 and [e.in_channels for e in encoders] == [4, 1]
    for encoder in encoders:
        loaded = encoder.state_dict()
        assert all(torch.equal(loaded[k], imagenet[k]) for k in loaded if not k.startswith(("conv1.", "bn1.")))
    assert torch.equal(encoders[0].conv1.weight[:, :3], imagenet["conv1.weight"])  # RGB filters kept


@pytest.mark.parametrize("where", ["closed port", "404"])
def test_offline_without_the_file_says_where_to_put_it(hub: Path, server, where: str, monkeypatch: pytest.MonkeyPatch) -> None:
    base = f"http://127.0.0.1:{_closed_port()}" if where == "closed port" else server[0]
    url = f"{base}/resnet18-0123abcd.pth"
    _point(monkeypatch, url)
    with pytest.raises(PretrainedWeightsError) as err:
        load_imagenet_encoders(msdpn_models.create_model("msdpn", input_method="ref-d", stages=1))
    message = str(err.value)
    assert "\n" not in message
    assert message.startswith("resnet18-0123abcd.pth: ")
    assert url in message and f"copy the file to {hub / 'resnet18-0123abcd.pth'}" in message
    assert ("404" in message) == (where == "404")


@pytest.mark.parametrize("damage", ["truncated", "altered"])
def test_a_corrupted_download_is_refused_and_not_cached(
    hub: Path, server, served, damage: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    base, files = server
    name, data = served
    bad = data[: len(data) // 2] if damage == "truncated" else data[:-1] + bytes([data[-1] ^ 1])
    monkeypatch.setitem(files, name, bad)
    _point(monkeypatch, f"{base}/{name}")
    with pytest.raises(PretrainedWeightsError, match=f"^{re.escape(name)}: the download from {re.escape(base)}/{re.escape(name)} was refused") as err:
        imagenet_state_dict("resnet18", progress=False)
    assert "invalid hash value" in str(err.value)
    assert list(hub.iterdir()) == []


def test_a_cached_file_that_fails_its_hash_is_refused(hub: Path, served, monkeypatch: pytest.MonkeyPatch) -> None:
    name, data = served
    hub.mkdir(parents=True)
    (hub / name).write_bytes(data[:1000])  # an interrupted copy
    _point(monkeypatch, f"http://127.0.0.1:{_closed_port()}/{name}")
    with pytest.raises(PretrainedWeightsError, match=f"^{re.escape(str(hub / name))}: SHA-256 starts .*truncated"):
        load_imagenet_encoders(msdpn_models.create_model("msdpn", input_method="ref-d", stages=1))


def test_files_that_are_no_resnet_checkpoint_are_named(hub: Path, server, monkeypatch: pytest.MonkeyPatch) -> None:
    base, files = server
    model = msdpn_models.create_model("ma-karaman", input_method="rgb", backbone="resnet18")
    name, data = _saved({"w": torch.zeros(3)})  # hash right, content wrong
    monkeypatch.setitem(files, name, data)
    _point(monkeypatch, f"{base}/{name}")
    with pytest.raises(PretrainedWeightsError, match=f"^{re.escape(str(hub / name))}: not a torchvision resnet18 checkpoint"):
        load_imagenet_encoders(model, progress=False)

    garbage = b"not a checkpoint"
    name = f"resnet18-{hashlib.sha256(garbage).hexdigest()[:8]}.pth"
    (hub / name).write_bytes(garbage)
    _point(monkeypatch, f"{base}/{name}")
    with pytest.raises(PretrainedWeightsError, match=f"^{re.escape(str(hub / name))}: not a readable checkpoint"):
        imagenet_state_dict("resnet18")


def test_local_files_mappings_and_models_without_an_encoder(
    hub: Path, tmp_path: Path, served, imagenet, monkeypatch: pytest.MonkeyPatch
) -> None:
    name, data = served
    local = tmp_path / "mine.pth"
    local.write_bytes(data)
    model = msdpn_models.create_model("ma-karaman", input_method="rgb", backbone="resnet18")
    (encoder,) = load_imagenet_encoders(model, local)
    assert torch.equal(encoder.layer4[1].conv2.weight, imagenet["layer4.1.conv2.weight"])
    load_imagenet_encoders(model, {"resnet18": str(local), "resnet50": "imagenet"})  # resnet50 unused
    with pytest.raises(PretrainedWeightsError, match="no checkpoint for resnet18 \\(given: resnet50\\)"):
        load_imagenet_encoders(model, {"resnet50": "imagenet"})
    with pytest.raises(PretrainedWeightsError, match="nope.pth: no such ImageNet checkpoint file"):
        load_imagenet_encoders(model, tmp_path / "nope.pth")
    with pytest.raises(PretrainedWeightsError, match="no ResNet encoder"):
        load_imagenet_encoders(nn.Conv2d(3, 1, 1))
    (tmp_path / "text.pth").write_text("hello")
    with pytest.raises(PretrainedWeightsError, match="text.pth: cannot be loaded into a resnet18 encoder"):
        load_imagenet_encoders(model, tmp_path / "text.pth")
