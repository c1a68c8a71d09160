"""Checkpoints round-trip every state exactly and refuse what is not theirs."""

from __future__ import annotations

import random
from pathlib import Path

import numpy as np
import pytest
import torch
from msdpn_bench.checkpoint import (
    CheckpointError,
    checkpoint_meta,
    load_checkpoint,
    restore_rng,
    rng_state,
    save_checkpoint,
)
from safetensors.torch import save_file


def _trained() -> tuple[torch.nn.Module, torch.optim.Optimizer]:
    torch.manual_seed(0)
    net = torch.nn.Sequential(torch.nn.Conv2d(4, 3, 3), torch.nn.BatchNorm2d(3))
    opt = torch.optim.Adam(net.parameters(), lr=1e-3, betas=(0.9, 0.999), weight_decay=1e-4)
    for _ in range(2):
        opt.zero_grad()
        net(torch.randn(2, 4, 5, 5)).square().mean().backward()
        opt.step()
    return net, opt


def test_round_trip_is_bit_exact(tmp_path: Path) -> None:
    net, opt = _trained()
    gen = torch.Generator().manual_seed(5)
    np.random.seed(3)
    random.seed(4)
    tensors, extra = rng_state(gen)
    path = save_checkpoint(tmp_path / "last.safetensors", model_state=net.state_dict(),
                           meta={"model": "m", "input_method": "ref-d", "epoch": 2, "rng": extra},
                           optimizer_state=opt.state_dict(), rng_tensors=tensors)
    expected = (torch.rand(3), np.random.rand(3), random.random(), torch.rand(3, generator=gen))
    ckpt = load_checkpoint(path)
    assert ckpt.model == "m" and ckpt.meta["epoch"] == 2
    assert checkpoint_meta(path) == ckpt.meta  # from the header alone
    for k, v in net.state_dict().items():
        assert torch.equal(ckpt.model_state[k], v)
    net2, opt2 = _trained()
    opt2.load_state_dict(ckpt.optimizer_state())
    for a, b in zip(opt.state_dict()["state"].values(), opt2.state_dict()["state"].values(), strict=True):
        for name in a:
            assert torch.equal(a[name], b[name])
    gen2 = torch.Generator()
    restore_rng(ckpt, gen2)
    got = (torch.rand(3), np.random.rand(3), random.random(), torch.rand(3, generator=gen2))
    assert torch.equal(got[0], expected[0]) and np.array_equal(got[1], expected[1])
    assert got[2] == expected[2] and torch.equal(got[3], expected[3])
    assert not list(tmp_path.glob(".*tmp"))


def test_refuses_foreign_files_and_other_models(tmp_path: Path) -> None:
    net, _ = _trained()
    path = save_checkpoint(tmp_path / "c.safetensors", model_state=net.state_dict(),
                           meta={"model": "liao", "input_method": "proj-d"})
    with pytest.raises(CheckpointError, match="made for model 'liao' with input method 'proj-d'"):
        load_checkpoint(path).check_matches(path, "msdpn", "proj-d")
    plain = tmp_path / "plain.safetensors"
    save_file({"w": torch.zeros(1)}, str(plain))
    for read in (load_checkpoint, checkpoint_meta):
        with pytest.raises(CheckpointError, match="not an msdpn checkpoint"):
            read(plain)
    pickle = tmp_path / "model.pth"
    torch.save({"w": torch.zeros(1)}, pickle)
    with pytest.raises(CheckpointError, match="not a safetensors checkpoint"):
        load_checkpoint(pickle)
    with pytest.raises(CheckpointError, match="no such checkpoint"):
        load_checkpoint(tmp_path / "missing.safetensors")


def test_restore_builds_without_drawing_and_fills_every_tensor(tmp_path: Path) -> None:
    from msdpn_bench.checkpoint import restore
    from msdpn_bench.testing import untrained_checkpoint

    path = untrained_checkpoint(tmp_path / "two.safetensors", model_args={"stages": 2}, seed=3)
    fills = {name: getattr(torch.nn.init, name) for name in ("kaiming_normal_", "uniform_")}
    torch.manual_seed(11)
    drawn_after = torch.rand(3)
    torch.manual_seed(11)
    restored = restore(path)
    assert torch.equal(torch.rand(3), drawn_after)  # nothing drawn: torch's generator is where it was
    assert {name: getattr(torch.nn.init, name) for name in fills} == fills  # the fills are torch's again
    saved = load_checkpoint(path).model_state
    state = restored.model.state_dict()
    assert state.keys() == saved.keys() and all(torch.equal(state[k], saved[k]) for k in saved)
    # the constants a model does not save are built as ever (ImageNet's mean and spread)
    assert torch.allclose(restored.model.rgb_mean.flatten(), torch.tensor([0.485, 0.456, 0.406]))
