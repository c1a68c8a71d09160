"""Training: exact resume after SIGKILL, DDP on gloo equals one process, fine-tuning checks."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
from msdpn_bench.checkpoint import CheckpointError, load_checkpoint
from msdpn_bench.config import build_config
from msdpn_bench.train import LAST, train
from msdpn_data.catalog import open_dataset

ENV = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def _cli(tiny: list[str], store: Path, out: Path, *extra: str) -> list[str]:
    sets = [a for s in tiny for a in ("--set", s)]
    return [sys.executable, "-m", "msdpn_bench.cli", "train", "--dataset", str(store),
            "--preset", "quick", "--input-method", "ref-d", "--out", str(out), "--no-progress",
            *sets, *extra]


def _same_state(a: Path, b: Path, params_only: bool = False) -> None:
    ca, cb = load_checkpoint(a), load_checkpoint(b)
    names = set(ca.model_state)
    if params_only:
        names = {n for n in names if not n.endswith(("running_mean", "running_var", "num_batches_tracked"))}
    assert names and names <= set(cb.model_state)
    for name in sorted(names):
        assert torch.equal(ca.model_state[name], cb.model_state[name]), name


def test_killed_and_resumed_run_ends_with_the_same_weights(tiny: list[str], tiny_store: Path, tmp_path: Path) -> None:
    n = 12
    epochs = ["--set", f"optim.epochs={n}"]
    subprocess.run(_cli(tiny, tiny_store, tmp_path / "straight", *epochs), env=ENV, check=True,
                   capture_output=True)
    proc = subprocess.Popen(_cli(tiny, tiny_store, tmp_path / "killed", *epochs), env=ENV,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    ckpt = tmp_path / "killed" / LAST
    while not ckpt.exists() and proc.poll() is None:
        time.sleep(0.002)
    proc.send_signal(signal.SIGKILL)
    _, err = proc.communicate()
    assert proc.returncode == -signal.SIGKILL, err.decode()[-2000:]
    done = load_checkpoint(ckpt).meta["epoch"]
    assert 1 <= done < n
    subprocess.run(_cli(tiny, tiny_store, tmp_path / "killed", *epochs, "--resume"), env=ENV, check=True,
                   capture_output=True)
    _same_state(tmp_path / "straight" / LAST, ckpt)
    final = load_checkpoint(ckpt)
    assert final.meta["epoch"] == n and final.meta["complete"]
    log = [json.loads(line) for line in (tmp_path / "killed" / "metrics.jsonl").read_text().splitlines()]
    assert [r["epoch"] for r in log] == list(range(1, n + 1))
    # TensorBoard (a dev dependency) has every epoch once too, across the killed and resumed runs
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = EventAccumulator(str(tmp_path / "killed" / "tensorboard"))
    events.Reload()
    losses = events.Scalars("train/loss")
    assert [e.step for e in losses] == list(range(1, n + 1))
    assert [e.value for e in losses] == pytest.approx([r["loss"] for r in log])
    straight = load_checkpoint(tmp_path / "straight" / LAST).optimizer_state()["state"]
    for index, values in final.optimizer_state()["state"].items():
        assert torch.equal(values["exp_avg_sq"], straight[index]["exp_avg_sq"])


def _one_and_two_processes(tiny: list[str], store: Path, tmp_path: Path, *extra: str) -> None:
    """One process with the global batch in two chunks is what two processes compute: each
    process's BatchNorm sees its half (SyncBatchNorm needs CUDA), gradients are averaged."""
    epochs = ["--set", "optim.epochs=2", *extra]
    subprocess.run(_cli(tiny, store, tmp_path / "one", *epochs, "--set", "optim.micro_batches=2"),
                   env=ENV, check=True, capture_output=True)
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node=2",
           "-m", *_cli(tiny, store, tmp_path / "two", *epochs)[2:]]
    run = subprocess.run(cmd, env=ENV, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr[-2000:]
    meta = load_checkpoint(tmp_path / "two" / LAST).meta
    assert meta["world_size"] == 2 and meta["step"] == 4
    _same_state(tmp_path / "one" / LAST, tmp_path / "two" / LAST, params_only=True)


def test_ddp_on_two_gloo_processes_equals_one_process(tiny: list[str], tiny_store: Path, tmp_path: Path) -> None:
    _one_and_two_processes(tiny, tiny_store, tmp_path)


@pytest.mark.slow
def test_ddp_trains_a_model_whose_loss_leaves_a_parameter_out(tiny: list[str], tiny_store: Path,
                                                              tmp_path: Path) -> None:
    # 2-stage msdpn fed stage 1's features, the last stage supervised alone: stage 1's head gets
    # no gradient, which DDP has to be told of; it stays as it was drawn, as in one process
    # (compared with the rest by _same_state)
    _one_and_two_processes(tiny, tiny_store, tmp_path, "--set", "model=msdpn", "--set", "data.size=[32, 48]",
                           "--set", "model_args.msdpn={stages: 2, stage_input: features}", "--set", "loss.stages=last")
    assert "heads.0.weight" in load_checkpoint(tmp_path / "two" / LAST).model_state


def test_init_from_refuses_another_model_or_input_method(tiny: list[str], tiny_store: Path, tmp_path: Path) -> None:
    cfg = build_config("quick", overrides=tiny + ["optim.epochs=1", "input_method=proj-d"])
    first = train(cfg, open_dataset(tiny_store), tmp_path / "a", progress=False).checkpoint
    other = build_config("quick", overrides=tiny + ["optim.epochs=1", "input_method=ref-d"])
    with pytest.raises(CheckpointError, match="made for model 'example-unet' with input method 'proj-d'"):
        train(other, open_dataset(tiny_store), tmp_path / "b", init_from=first, progress=False)
    # same architecture: starts from those weights and trains on
    tuned = train(cfg, open_dataset(tiny_store), tmp_path / "c", init_from=first, progress=False)
    assert load_checkpoint(tuned.checkpoint).meta["epoch"] == 1


def test_progress_bars_only_on_a_terminal_and_one_line_per_epoch_always(tiny: list[str], tiny_store: Path,
                                                                        tmp_path: Path) -> None:
    from click.testing import CliRunner
    from msdpn_bench.cli import main

    def run(out: str, *flag: str) -> str:
        args = _cli(tiny, tiny_store, tmp_path / out, "--set", "optim.epochs=1")[3:]
        args.remove("--no-progress")
        res = CliRunner().invoke(main, [*args, *flag])  # stderr is not a terminal here
        assert res.exit_code == 0, res.output
        return res.stderr

    logged = run("log")
    assert "epoch 1: loss" in logged and "batch/s" not in logged and "\r" not in logged
    bars = run("bars", "--progress")
    assert "batch/s" in bars and "epoch 1: loss" in bars
