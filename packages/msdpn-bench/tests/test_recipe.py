"""The recipe's options through the CLI on a tiny store: ``optim.schedule`` (the per-epoch decay,
bit for bit torch's ExponentialLR, and warmup-stable-decay), ``loss.stages="all"`` supervising
every stage, and each ``model_args.msdpn.stage_input`` training a step."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
from click.testing import CliRunner
from msdpn_bench.checkpoint import load_checkpoint
from msdpn_bench.cli import main
from msdpn_bench.config import build_config
from msdpn_bench.run_models import build_model, model_inputs
from msdpn_bench.run_views import view
from msdpn_bench.schedule import learning_rate
from msdpn_bench.train import LAST, train_subset
from msdpn_data.catalog import open_dataset
from msdpn_models.losses import residual_l1
from torch.utils.data import default_collate

pytestmark = pytest.mark.usefixtures("one_thread")

#: msdpn at 32x48, batches of 4: the tiny store's 8 training frames are 2 steps an epoch
TINY = ("data.size=[32, 48]", "optim.batch_size=4", "data.num_workers=0", "data.augment=false", "optim.lr=1e-3")


def _train(store: Path, out: Path, *sets: str) -> list[dict]:
    args = ["train", "--dataset", str(store), "--preset", "quick", "--input-method", "ref-d", "--out", str(out),
            "--no-progress", *[a for s in (*TINY, *sets) for a in ("--set", s)]]
    res = CliRunner().invoke(main, args)
    assert res.exit_code == 0, res.output
    return [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines()]


def test_the_epoch_schedule_is_exponential_lr_bit_for_bit() -> None:
    optim = build_config("paper").optim
    params = [torch.nn.Parameter(torch.zeros(1))]
    adam = torch.optim.Adam(params, lr=optim.lr)
    exponential = torch.optim.lr_scheduler.ExponentialLR(adam, gamma=optim.lr_decay)
    for epoch in range(30):
        for step in range(epoch * 7, epoch * 7 + 7):  # 7 steps an epoch
            assert learning_rate(step, optim, 7, 210) == adam.param_groups[0]["lr"]
        adam.step()
        exponential.step()


def test_wsd_warms_up_holds_and_cools_down_through_the_cli(tiny_store: Path, tmp_path: Path) -> None:
    # 5 epochs of 2 steps; warmup over 4 steps; the cooldown is the last 40%: steps 6-9
    log = _train(tiny_store, tmp_path / "wsd", "optim.schedule=wsd", "optim.warmup_steps=4", "optim.cooldown=0.4",
                 "optim.epochs=5")
    cfg = build_config("quick", overrides=[*TINY, "optim.schedule=wsd", "optim.warmup_steps=4",
                                           "optim.cooldown=0.4"]).optim
    want = [learning_rate(s, cfg, 2, 10) for s in range(10)]
    assert want[:4] == pytest.approx([2.5e-4, 5e-4, 7.5e-4, 1e-3]) and want[4:6] == [1e-3, 1e-3]
    assert want[6:] == pytest.approx([1e-3 * (1 - (k / 4) ** 0.5) for k in range(4)]) and 0 < want[-1] < 1.5e-4
    # each epoch logs the rate of its last step
    assert [r["lr"] for r in log] == pytest.approx([want[s] for s in (1, 3, 5, 7, 9)])
    # the epoch schedule (the default) is unchanged: x lr_decay after every epoch
    log = _train(tiny_store, tmp_path / "epoch", "optim.epochs=3", "optim.lr_decay=0.5")
    assert [r["lr"] for r in log] == [1e-3, 5e-4, 2.5e-4]


def test_a_wsd_run_is_not_extended_by_a_longer_budget(tiny_store: Path, tmp_path: Path) -> None:
    """Its cooldown depends on its length: a longer budget is another run (the epoch schedule's
    longer budget resumes the shorter run's folder)."""
    def folder(budgets: str, *sets: str) -> str:
        res = CliRunner().invoke(main, [
            "ablation", "--dataset", str(tiny_store), "--preset", "quick", "--table", "csfa", "--rows", "1",
            "--out", str(tmp_path), "--budgets", budgets, "--dry-run", "--json",
            *[a for s in (*TINY, "data.max_train_frames=4", "optim.epochs=1", *sets) for a in ("--set", s)]])
        assert res.exit_code == 0, res.output
        [run] = json.loads(res.stdout)["runs"]
        return run["folder"]

    assert folder("1,2") == folder("1,2,5")
    assert folder("1,2", "optim.schedule=wsd") != folder("1,2,5", "optim.schedule=wsd")


def test_loss_stages_all_supervises_every_stage(tiny_store: Path, tmp_path: Path) -> None:
    # lr 0: one step leaves the weights as they were drawn, so the logged loss (the step's, on the
    # one batch of 4 frames) can be recomputed from the checkpoint's weights
    sets = ("model_args.msdpn={stages: 3}", "loss.kind=l1", "optim.lr=0", "optim.epochs=1",
            "data.max_train_frames=4")
    [every] = _train(tiny_store, tmp_path / "all", *sets, "loss.stages=all")
    [last] = _train(tiny_store, tmp_path / "last", *sets)
    cfg = build_config("quick", overrides=[*TINY, *sets], settings={"input_method": "ref-d"}).resolved()
    model = build_model(cfg)
    model.load_state_dict(load_checkpoint(tmp_path / "all" / LAST).model_state)
    dataset = open_dataset(tiny_store)
    frames = train_subset(view(cfg, dataset, "train", train=True), 4, cfg.seed)
    (rgb, depth), _, targets = model_inputs(default_collate([frames[i] for i in range(4)]), "ref-d",
                                            torch.device("cpu"), sparse=False)
    with torch.no_grad():
        stages = model.train()(rgb, depth, return_stages=True)
    each = [float(residual_l1(s, targets["gt"], depth)) for s in stages]
    assert len(each) == 3 and min(each) > 0
    # every stage's L1, each weighted 1; "last" is the final stage's alone
    assert every["loss"] == pytest.approx(sum(each), rel=1e-4)
    assert last["loss"] == pytest.approx(each[-1], rel=1e-4)


@pytest.mark.parametrize(("stage_input", "stem"), [("map", 1), ("features", 64), ("rgbd+map", 5)])
def test_each_stage_input_builds_and_trains_a_step(tiny_store: Path, tmp_path: Path, stage_input: str,
                                                   stem: int) -> None:
    [epoch] = _train(tiny_store, tmp_path, f"model_args.msdpn={{stages: 2, stage_input: {stage_input}}}",
                     "optim.epochs=1", "data.max_train_frames=4")
    assert epoch["step"] == 1 and epoch["loss"] > 0
    ckpt = load_checkpoint(tmp_path / LAST)
    assert ckpt.meta["model_args"] == {"stages": 2, "stage_input": stage_input}
    assert ckpt.model_state["stages.1.encoder.conv1.weight"].shape[1] == stem
