"""msdpn-bench profile --frontier: every variant of a checkpoint at its sizes, measured on this
machine, in frontier.csv, frontier.json and frontier.png, the Pareto front marked."""

from __future__ import annotations

import csv
import json
from datetime import date
from pathlib import Path

import pytest
import torch
from click.testing import CliRunner
from msdpn_bench.cli import main
from msdpn_bench.frontier import FrontierPoint, fastest_within, mark_pareto
from msdpn_bench.predict.precision import bf16_missing
from msdpn_bench.speed import cpu_name

pytestmark = pytest.mark.usefixtures("one_thread")


def test_frontier_writes_its_three_files(checkpoint: Path, tiny_store: Path, tmp_path: Path) -> None:
    out = tmp_path / "frontier"
    res = CliRunner().invoke(main, ["profile", "--frontier", "--checkpoint", str(checkpoint), "--store", str(tiny_store),
                                    "--frames", "4", "--runs", "3", "--out", str(out)])
    assert res.exit_code == 0, res.output
    data = json.loads((out / "frontier.json").read_text())
    # the machine the latencies hold for: the CPU with its flags, the threads, the date, the load
    assert cpu_name() in data["cpu"] and data["machine"].startswith(data["cpu"])
    assert data["threads"] == torch.get_num_threads() and data["date"] == date.today().isoformat()
    assert data["load_average"] >= 0 and f"load average {data['load_average']:.1f}" in data["machine"]
    points = data["points"]
    variants = ["eager-fp32", "onnx-fp32", "onnx-int8"]
    if bf16_missing(torch.device("cpu")) is None:
        variants.insert(1, "eager-bf16")
    # example-unet at its training size 48x64 and at half, 24x32
    assert [(tuple(p["size"]), p["variant"]) for p in points] == [(s, v) for s in ((48, 64), (24, 32)) for v in variants]
    for p in points:
        assert p["latency_p95_ms"] >= p["latency_p50_ms"] > 0 and p["frames_per_s"] > 0
        assert p["rmse"] > 0 and 0 <= p["delta1"] <= 100 and p["frames"] == 4 and p["units"] == "m"
    assert any(p["pareto"] for p in points)
    with (out / "frontier.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == len(points) and rows[0]["size"] == "48x64"
    assert (out / "frontier.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "| example-unet | ref-d | 48x64 | eager-fp32 |" in res.stdout


def _point(latency: float, rmse: float) -> FrontierPoint:
    return FrontierPoint("c", "m", "ref-d", (8, 8), "eager-fp32", latency, latency, 1.0, rmse, 0.1, 90.0, "m", 1)


def test_the_pareto_front_and_the_fastest_point_within_a_margin() -> None:
    points = mark_pareto([_point(10, 0.50), _point(5, 0.52), _point(6, 0.60), _point(20, 0.49)])
    assert [p.pareto for p in points] == [True, True, False, True]
    assert fastest_within(points, 0.02).latency_p50_ms == 10
    assert fastest_within(points, 0.05).latency_p50_ms == 5
    # the same network in two runtimes: fp32's rounding apart in RMSE, the slower one is off the front
    assert [p.pareto for p in mark_pareto([_point(63, 0.727587772), _point(535, 0.727587769)])] == [True, False]
