"""The recipe's options through the CLI on a tiny store: ``optim.schedule`` (the per-epoch decay,
bit for bit torch's ExponentialLR, and warmup-stable-decay), ``loss.stages="all"`` supervising
every stage, and each ``model_args.msdpn.stage_input`` training a step."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

import pytest
import torch
from click.testing import CliRunner, Result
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
    # the example plugin's small U-Net: the schedule is the trainer's, whatever the model
    log = _train(tiny_store, tmp_path / "wsd", "model=example-unet", "optim.schedule=wsd", "optim.warmup_steps=4",
                 "optim.cooldown=0.4", "optim.epochs=5")
    cfg = build_config("quick", overrides=[*TINY, "optim.schedule=wsd", "optim.warmup_steps=4",
                                           "optim.cooldown=0.4"]).optim
    want = [learning_rate(s, cfg, 2, 10) for s in range(10)]
    assert want[:4] == pytest.approx([2.5e-4, 5e-4, 7.5e-4, 1e-3]) and want[4:6] == [1e-3, 1e-3]
    assert want[6:] == pytest.approx([1e-3 * (1 - (k / 4) ** 0.5) for k in range(4)]) and 0 < want[-1] < 1.5e-4
    # each epoch logs the rate of its last step
    assert [r["lr"] for r in log] == pytest.approx([want[s] for s in (1, 3, 5, 7, 9)])
    # the epoch schedule (the default) is unchanged: x lr_decay after every epoch
    log = _train(tiny_store, tmp_path / "epoch", "model=example-unet", "optim.epochs=3", "optim.lr_decay=0.5")
    assert [r["lr"] for r in log] == [1e-3, 5e-4, 2.5e-4]


def _weights(path: Path) -> dict[str, torch.Tensor]:
    return load_checkpoint(path).model_state


def test_wsd_budgets_are_cooldowns_branched_from_the_stable_phase(tiny_store: Path, tmp_path: Path) -> None:
    """Each budget's point is a cooldown from the stable phase, bit for bit the wsd run trained
    straight to it; a longer budget resumes the stable phase, not a cooled copy."""
    # the example plugin's small U-Net (the budgets are the runner's, whatever the model);
    # budget 1 = optim.steps = 5 steps; the cooldown is the last 40%: budget 1 branches at step 3,
    # budget 2 (10 steps) at 6, budget 3 (15 steps) at 9; 2 steps an epoch, so 3 and 9 are mid-epoch
    wsd = (*TINY, "model=example-unet", "optim.schedule=wsd", "optim.warmup_steps=2", "optim.cooldown=0.4",
           "optim.steps=5")
    out = tmp_path / "curves"

    def compare(budgets: str, *extra: str) -> Result:
        res = CliRunner().invoke(main, [
            "compare", "--dataset", str(tiny_store), "--preset", "quick", "--models", "example-unet",
            "--input-methods", "ref-d", "--out",
            str(out), "--no-progress", "--budgets", budgets, *extra, *[a for s in wsd for a in ("--set", s)]])
        assert res.exit_code == 0, res.output
        return res

    [plan] = json.loads(compare("1,2", "--dry-run", "--json").stdout)["runs"]
    assert plan["steps"] == 6 + 2 + 4  # the stable phase to step 6, then cooldowns of 2 and 4 steps
    res = compare("1,2")
    assert "training the stable phase" in res.stderr and res.stderr.count("cooling down") == 2
    rows = list(csv.DictReader(io.StringIO((out / "curves.csv").read_text())))
    assert [(float(r["budget"]), int(r["steps"])) for r in rows] == [(1.0, 5), (2.0, 10)]
    [stable] = [f for f in (out / "runs").iterdir() if (f / "steps").is_dir()]
    assert sorted(p.name for p in (stable / "steps").iterdir()) == ["step-000003.safetensors",
                                                                     "step-000006.safetensors"]
    # the stable phase keeps its whole state where each cooldown starts, and never cools down
    kept = load_checkpoint(stable / "steps" / "step-000003.safetensors")
    assert kept.meta["step"] == 3 and kept.optimizer_state()["state"] and kept.rng_tensors
    log = [json.loads(line) for line in (stable / "metrics.jsonl").read_text().splitlines()]
    assert [r["lr"] for r in log] == [1e-3] * 3

    def cooldown(steps: int) -> Path:
        [path] = [f / LAST for f in (out / "runs").iterdir()
                  if (f / LAST).is_file() and load_checkpoint(f / LAST).meta["step"] == steps and f != stable]
        return path

    def straight(steps: int) -> Path:  # the same wsd run trained in one go, on every training frame
        folder = tmp_path / f"straight-{steps}"
        _train(tiny_store, folder, *wsd[len(TINY):-1], f"optim.steps={steps}", "data.max_train_frames=null",
               "optim.epochs=1")
        return folder / LAST

    for steps in (5, 10):
        a, b = _weights(cooldown(steps)), _weights(straight(steps))
        assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a), steps
    before = {s: cooldown(s).stat().st_mtime_ns for s in (5, 10)}

    # a longer budget extends the stable phase from step 6 and cools down from step 9 only
    res = compare("1,2,3")
    assert "extending the stable phase" in res.stderr and "from step 6 to step 9" in res.stderr
    assert res.stderr.count("cooling down") == 1 and "training the stable phase" not in res.stderr
    assert {s: cooldown(s).stat().st_mtime_ns for s in (5, 10)} == before
    a, b = _weights(cooldown(15)), _weights(straight(15))
    assert all(torch.equal(a[k], b[k]) for k in a)
    curve = list(csv.DictReader(io.StringIO((out / "curves.csv").read_text())))
    assert [int(r["steps"]) for r in curve] == [5, 10, 15]
    # a point is annealed weights, not the stable phase's at its branch step
    cooled, branched = _weights(cooldown(10)), _weights(stable / "steps" / "step-000006.safetensors")
    assert not all(torch.equal(cooled[k], branched[k]) for k in cooled)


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
