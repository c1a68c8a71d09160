"""The paper's protocols: each model's own loss, per-dataset settings with no --set, clamped
inference, and --dry-run plans that train nothing."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
from click.testing import CliRunner
from msdpn_bench.checkpoint import load_checkpoint, save_checkpoint
from msdpn_bench.cli import main
from msdpn_bench.export import run_exported
from msdpn_bench.run_models import clamp_depth
from msdpn_data.testing.stores import make_store

pytestmark = pytest.mark.usefixtures("one_thread")

#: one tiny step per run
SMALL = ("data.size=[32, 48]", "optim.batch_size=4", "optim.epochs=1", "data.max_train_frames=4",
         "data.num_workers=0", "data.augment=false")


def _sets(items: tuple[str, ...] | list[str]) -> list[str]:
    return [a for s in items for a in ("--set", s)]


@pytest.fixture(scope="module")
def kitti_store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make_store(tmp_path_factory.mktemp("kitti") / "kitti.h5", frames=8, size=(48, 160),
                      dataset="kitti-odometry", depth_range=(0.1, 120.0))


@pytest.fixture(scope="module")
def nclt_store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make_store(tmp_path_factory.mktemp("nclt") / "nclt.h5", frames=8, sequences=2, size=(64, 48),
                      dataset="nclt", depth_range=(0.1, 80.0))


def _plan(args: list[str]) -> list[dict]:
    res = CliRunner().invoke(main, [*args, "--dry-run", "--json"])
    assert res.exit_code == 0, res.output
    return json.loads(res.stdout)["runs"]


def test_each_model_trains_with_its_own_loss(tiny_store: Path, tmp_path: Path) -> None:
    args = ["compare", "--dataset", str(tiny_store), "--preset", "quick", "--models", "liao,example-unet",
            "--input-methods", "ref-d", "--out", str(tmp_path / "cmp"), "--no-progress",
            *_sets(SMALL + ("model_args.liao.backbone=resnet18",))]
    plan = _plan(args)
    assert [(p["model"], p["input_method"], p["loss"]) for p in plan] == [
        ("liao", "ref-d", "liao"), ("example-unet", "ref-d", "l1")]
    assert not (tmp_path / "cmp").exists()  # a dry run writes and trains nothing
    res = CliRunner().invoke(main, args)
    assert res.exit_code == 0, res.output
    table = json.loads((tmp_path / "cmp" / "comparison.json").read_text())
    assert "loss: liao (L_r + L_c) for liao, l1 (L_r) for the others" in table["caption"]
    assert [r["info"]["loss"] for r in table["rows"]] == ["liao", "l1"]
    for row in table["rows"]:  # what the checkpoint trained with, not what the table says
        assert load_checkpoint(Path(row["info"]["folder"]) / "last.safetensors").meta["loss"] == row["info"]["loss"]
    # --set loss.kind=l1 trains Liao et al. with L_r: another run
    again = _plan(args + ["--set", "loss.kind=l1"])
    assert again[0]["loss"] == "l1" and again[0]["folder"] != plan[0]["folder"]


def test_the_dataset_decides_the_protocol(kitti_store: Path, nclt_store: Path, tiny_store: Path,
                                          tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # the paper's runs take many seconds a step here: their estimates are scaled from the
    # reference run's rather than timed (msdpn_bench.estimate)
    monkeypatch.setenv("MSDPN_ESTIMATE_BUDGET", "0")
    # Table IV on KITTI: the crop and size, the models and inputs, Cheng et al.'s KITTI network
    plan = _plan(["compare", "--dataset", str(kitti_store), "--preset", "paper", "--out", str(tmp_path / "k")])
    assert {tuple(p["size"]) for p in plan} == {(228, 912)}
    assert sorted({p["model"] for p in plan}) == ["cheng-cspn", "liao", "ma-karaman", "msdpn"]
    assert sorted({p["input_method"] for p in plan}) == ["proj-d", "rgb"]
    assert {p["model_args"].get("backbone") for p in plan if p["model"] == "cheng-cspn"} == {"resnet18"}
    assert all(p["weights"] == "imagenet" and p["epochs"] == 30 and p["estimated_s"] > 0 for p in plan)
    # indoor: Table III's rows; Cheng et al. added by hand get their NYU network
    plan = _plan(["compare", "--dataset", str(tiny_store), "--preset", "paper", "--models", "cheng-cspn,msdpn",
                  "--out", str(tmp_path / "i")])
    assert {tuple(p["size"]) for p in plan} == {(228, 304)}
    assert [p["model_args"].get("backbone") for p in plan if p["model"] == "cheng-cspn"] == ["resnet50"] * 2
    # NCLT: portrait, never a squash to landscape; MSDPN with proj-d and ref-d
    plan = _plan(["compare", "--dataset", str(nclt_store), "--preset", "paper", "--out", str(tmp_path / "n")])
    assert [(p["model"], p["input_method"], tuple(p["size"])) for p in plan] == [
        ("msdpn", "proj-d", (304, 228)), ("msdpn", "ref-d", (304, 228))]
    # a train on KITTI with the quick preset takes the crop too, and --set still wins
    out = tmp_path / "run"
    res = CliRunner().invoke(main, ["train", "--dataset", str(kitti_store), "--preset", "quick", "--model",
                                    "example-unet", "--out", str(out), "--no-progress",
                                    *_sets(("optim.batch_size=4", "optim.epochs=1", "data.size=[16, 64]"))])
    assert res.exit_code == 0, res.output
    config = json.loads((out / "config.json").read_text())["config"]
    assert config["data"]["crop"] == "kitti" and config["data"]["size"] == [16, 64]


def test_dry_runs_of_every_experiment(tiny_store: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("MSDPN_ESTIMATE_BUDGET", "0")  # what is planned, not how long it takes
    cache = tmp_path / "runs"
    common = ["--dataset", str(tiny_store), "--preset", "quick", "--cache", str(cache), "--out", str(tmp_path / "o")]
    ablation = _plan(["ablation", "--table", "csfa", *common])
    assert [p["run"] for p in ablation] == ["1", "2-none", "2-connection", "2-conv", "4-conv"]
    assert {p["loss"] for p in _plan(["ablation", "--table", "loss", *common])} == {"liao", "l1"}
    sweep = _plan(["sweep-dropout", "--retrain", "--keep-ratios", "1,0.5", *common])
    assert [(p["input_method"], p["evaluations"]) for p in sweep] == [("proj-d", 1), ("proj-d", 1), ("ref-d", 1),
                                                                      ("ref-d", 1), ("ref-d", 1)]
    sweep = _plan(["sweep-dropout", "--keep-ratios", "1,0.5", *common])
    assert [(p["input_method"], p["evaluations"]) for p in sweep] == [("proj-d", 2), ("ref-d", 3)]
    for entry in ablation + sweep:
        assert {"model", "input_method", "loss", "epochs", "frames", "estimated_s", "cached"} <= set(entry)
        assert entry["frames"] == 8 and entry["cached"] is False
    res = CliRunner().invoke(main, ["compare", *common, "--dry-run"])
    assert res.exit_code == 0 and "| run | model |" in res.stdout and "on this machine (an estimate)" in res.stdout
    assert not cache.exists()


def test_inference_clamps_to_the_training_data_depth_range(tiny: list[str], tiny_store: Path, tmp_path: Path) -> None:
    assert torch.equal(clamp_depth(torch.tensor([-3.0, 0.05, 5.0, 50.0]), (0.1, 20.0)),
                       torch.tensor([0.1, 0.1, 5.0, 20.0]))
    assert torch.equal(clamp_depth(torch.tensor([-3.0, 5.0]), None), torch.tensor([0.0, 5.0]))
    runner = CliRunner()
    out = tmp_path / "run"
    res = runner.invoke(main, ["train", "--dataset", str(tiny_store), "--preset", "quick", "--input-method", "proj-d",
                               "--out", str(out), "--no-progress", *_sets(tiny + ["optim.epochs=1"])])
    assert res.exit_code == 0, res.output
    ckpt = load_checkpoint(out / "last.safetensors")
    assert ckpt.meta["depth_range"] == [0.1, 20.0]
    # a network whose raw output is far below zero everywhere
    state = dict(ckpt.model_state, **{"head.bias": torch.full_like(ckpt.model_state["head.bias"], -1000.0)})
    broken = save_checkpoint(tmp_path / "negative.safetensors", model_state=state, meta=ckpt.meta)
    res = runner.invoke(main, ["predict", "--checkpoint", str(broken), "--store", str(tiny_store), "--frame", "1",
                               "--out", str(tmp_path / "p")])
    assert res.exit_code == 0 and "depth 48x64 (the camera's size; the model ran at 48x64), 0.100..0.100 m" in res.output, \
        res.output
    assert np.all(np.load(tmp_path / "p" / "depth_m.npy") == np.float32(0.1))
    res = runner.invoke(main, ["evaluate", "--dataset", str(tiny_store), "--checkpoint", str(broken), "--json"])
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["overall"]["delta3"] == 0.0  # 0.1 m against walls 3 m away, but positive
    onnx = tmp_path / "m.onnx"
    res = runner.invoke(main, ["export", "--checkpoint", str(broken), "--format", "onnx", "--out", str(onnx)])
    assert res.exit_code == 0, res.output
    got = run_exported(onnx, "onnx", (torch.rand(1, 3, 48, 64), torch.rand(1, 1, 48, 64) * 5))
    assert torch.all(got == 0.1)


def test_the_fig6_recipe_kitti_then_nclt_per_date(kitti_store: Path, nclt_store: Path, tmp_path: Path) -> None:
    runner = CliRunner()
    sets = _sets(("model=example-unet", "optim.batch_size=4", "optim.epochs=1"))
    kitti = tmp_path / "kitti-ref-d"
    res = runner.invoke(main, ["train", "--dataset", str(kitti_store), "--preset", "quick", "--input-method", "ref-d",
                               "--out", str(kitti), "--no-progress", *sets])
    assert res.exit_code == 0, res.output
    nclt = tmp_path / "nclt-ref-d"
    res = runner.invoke(main, ["train", "--dataset", str(nclt_store), "--preset", "quick", "--input-method", "ref-d",
                               "--init-from", str(kitti / "last.safetensors"), "--out", str(nclt), "--no-progress",
                               *sets])
    assert res.exit_code == 0, res.output
    assert json.loads((nclt / "config.json").read_text())["config"]["data"]["size"] == [96, 72]
    res = runner.invoke(main, ["evaluate", "--dataset", str(nclt_store), "--checkpoint", str(nclt / "last.safetensors")])
    assert res.exit_code == 0, res.output
    assert "seq-0" in res.stdout and "seq-1" in res.stdout
    png = nclt / "test-per-date.png"
    assert f"wrote {png}" in res.stderr
    img = cv2.imread(str(png))
    assert img is not None and img.shape[1] > 400 and img.std() > 10
