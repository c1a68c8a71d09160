"""``msdpn-bench profile --speed``: samples/s rows in JSON and as a table, its options' errors.

The figures themselves are measurements (packages/msdpn-bench/benchmarks and docs/reproducing.md);
here only their presence and consistency are checked, on the example U-Net at 32x32.
"""

from __future__ import annotations

import json

import pytest
from click.testing import CliRunner
from msdpn_bench.cli import main
from msdpn_bench.model_cost import executed, profile
from msdpn_bench.speed import cpu_name, precision_verdict

SMALL = ["--model", "example-unet", "--size", "32x32", "--batch", "2", "--iters", "1", "--set", "data.num_workers=0"]


def test_speed_json_rows() -> None:
    res = CliRunner().invoke(main, ["profile", "--speed", *SMALL, "--json"])
    assert res.exit_code == 0, res.output
    (row,) = json.loads(res.stdout)
    assert row["model"] == "example-unet" and row["device"] == "cpu" and row["precision"] == "fp32"
    assert row["fp32_train_samples_per_s"] is None and row["vs_fp32"] is None  # an fp32 row is its own baseline
    assert row["batch"] == 2 and row["input_size"] == [32, 32] and row["loader_workers"] == 0
    assert row["macs"] == profile("example-unet", (32, 32)).macs
    assert row["executed_macs"] == executed("example-unet", (32, 32))
    for key in ("forward", "train", "loader_train", "loader"):
        assert row[f"{key}_samples_per_s"] > 0, key
    share = 3 * row["executed_macs"] * row["train_samples_per_s"] / row["matmul_macs_per_s"]
    assert abs(row["train_share"] - share) < 1e-3 and row["forward_share"] > 0


def test_speed_table_and_bf16() -> None:
    res = CliRunner().invoke(main, ["profile", "--speed", *SMALL, "--set", "amp=bf16"])
    assert res.exit_code == 0, res.output
    assert "| example-unet | proj-d | cpu | 2 | bf16 |" in res.stdout
    assert "example-unet: " in res.stderr and "training samples/s" in res.stderr
    # the same steps in fp32 too, and a plain verdict on which is the faster on this machine
    verdict = [line for line in res.stdout.splitlines() if line.startswith("example-unet: bf16 training steps are")]
    assert len(verdict) == 1 and ("slower than fp32 here" in verdict[0] or "faster than fp32 here" in verdict[0])
    assert cpu_name() in verdict[0]
    res = CliRunner().invoke(main, ["profile", "--speed", *SMALL, "--set", "amp=bf16", "--json"])
    (row,) = json.loads(res.stdout)
    assert row["fp32_train_samples_per_s"] > 0 and row["cpu"] == cpu_name()
    assert row["vs_fp32"] == pytest.approx(row["train_samples_per_s"] / row["fp32_train_samples_per_s"], rel=1e-2)


def test_speed_options_need_speed(one_line_error) -> None:
    runner = CliRunner()
    one_line_error(runner.invoke(main, ["profile", "--device", "cpu", "--batch", "2"]),
                   "--device, --batch: only with --speed")
    one_line_error(runner.invoke(main, ["profile", "--speed", "--model", "nope"]), "unknown model")
    one_line_error(runner.invoke(main, ["profile", "--speed", *SMALL, "--set", "amp=fp16"]),
                   "amp='fp16' needs a CUDA device")
    one_line_error(runner.invoke(main, ["profile", "--speed", *SMALL, "--set", "optim.nope=1"]),
                   "unknown config key 'optim.nope'")


def test_precision_verdict_says_plainly_which_is_faster() -> None:
    from msdpn_bench.speed import SpeedRow

    row = SpeedRow("msdpn", "proj-d", "cpu", 8, (72, 96), "bf16", 1, 1, 10.0, 2.0, 2.0, 5.0, 0, 1e9, 6.0, "AMD EPYC")
    text = precision_verdict(row)
    assert text is not None and text.startswith("msdpn: bf16 training steps are 3.0x slower than fp32 here (AMD EPYC")
    assert text.endswith("keep amp=off on this machine")
    faster = precision_verdict(SpeedRow(**{**row.__dict__, "train_samples_per_s": 12.0}))
    assert faster is not None and "2.0x faster than fp32 here" in faster
    assert precision_verdict(SpeedRow(**{**row.__dict__, "precision": "fp32", "fp32_train_samples_per_s": None})) is None
