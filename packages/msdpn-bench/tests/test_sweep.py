"""msdpn-bench sweep-dropout: one run per input method, evaluated at every keep ratio; the CSV
and JSON agree with ``evaluate``, and the two plots are real PNGs."""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path

import cv2
import pytest
from click.testing import CliRunner
from msdpn_bench.cli import main
from msdpn_bench.evaluate import evaluate
from msdpn_bench.experiments.sweep import SweepError, parse_keep_ratios, parse_lines
from msdpn_bench.metrics import DepthMetrics
from msdpn_bench.report.plots import plot_sweep, sweep_curves
from msdpn_bench.report.points import SweepPoint
from msdpn_data.catalog import open_dataset

pytestmark = pytest.mark.usefixtures("one_thread")


def _png(path: Path) -> None:
    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    assert img is not None and img.shape[0] > 100 and img.shape[1] > 100
    assert img.std() > 10  # drawn on, not a blank canvas


def test_parse_keep_ratios() -> None:
    assert parse_keep_ratios("1.0, 0.5,0.1") == [1.0, 0.5, 0.1]
    for bad, needle in (("1.0,x", "not a number"), ("1.5", "outside"), ("0.5,0.5", "twice")):
        with pytest.raises(SweepError, match=needle):
            parse_keep_ratios(bad)


def test_parse_lines() -> None:
    assert parse_lines("1, 4,16,64") == [1, 4, 16, 64]
    for bad, needle in (("1,x", "not a number"), ("0", "outside"), ("2.5", "not a whole number"), ("4,4", "twice")):
        with pytest.raises(SweepError, match=needle):
            parse_lines(bad)


def test_each_curve_is_listed_once_and_both_ref_d_lines_start_at_100(tmp_path: Path) -> None:
    def point(method: str, ratio: float, bridge: bool | None) -> SweepPoint:
        m = DepthMetrics(1.0 + ratio, 0.1, 90.0, 95.0, 99.0, 10, 1, "m", "pixels")
        return SweepPoint(method, ratio, None, bridge, m, "x")

    points = [point("proj-d", 1.0, None), point("proj-d", 0.5, None), point("ref-d", 1.0, None),
              point("ref-d", 0.5, True), point("ref-d", 0.5, False), point("ref-d", 0.1, True), point("ref-d", 0.1, False)]
    curves = sweep_curves(points)
    assert list(curves) == ["proj-d", "ref-d (bridged)", "ref-d (not bridged)"]  # no lone "ref-d"
    assert [p.keep_ratio for p in curves["ref-d (bridged)"]] == [1.0, 0.5, 0.1]
    assert [p.keep_ratio for p in curves["ref-d (not bridged)"]] == [1.0, 0.5, 0.1]
    assert curves["ref-d (bridged)"][0] is curves["ref-d (not bridged)"][0] is points[2]
    # without dropout (the resolution study) ref-d is one line
    assert list(sweep_curves([point("ref-d", 1.0, None), point("proj-d", 1.0, None)])) == ["ref-d", "proj-d"]
    plot_sweep(points, tmp_path / "r.png", tmp_path / "d.png", title="t")
    _png(tmp_path / "r.png")


def test_sweep_dropout_end_to_end(tiny: list[str], tiny_store: Path, tmp_path: Path, one_line_error) -> None:
    runner = CliRunner()
    sets = [a for s in tiny + ["optim.epochs=1"] for a in ("--set", s)]
    out = tmp_path / "sweep"
    base = ["sweep-dropout", "--dataset", str(tiny_store), "--preset", "quick", "--no-progress", *sets]
    args = [*base, "--keep-ratios", "1.0,0.5,0.1", "--out", str(out)]
    res = runner.invoke(main, args)
    assert res.exit_code == 0, res.output
    assert res.stdout.splitlines()[0] == "curve,keep_ratio,rmse [m],delta1 [%]"
    rows = list(csv.DictReader(io.StringIO((out / "dropout.csv").read_text())))
    # ref-d has both readings wherever beams are dropped: bridged and not bridged
    assert [(r["input_method"], float(r["keep_ratio"]), r["bridge"]) for r in rows] == [
        ("proj-d", 1.0, ""), ("proj-d", 0.5, ""), ("proj-d", 0.1, ""),
        ("ref-d", 1.0, ""), ("ref-d", 0.5, "True"), ("ref-d", 0.5, "False"), ("ref-d", 0.1, "True"),
        ("ref-d", 0.1, "False")]
    assert all(r["rmse_units"] == "m" and math.isfinite(float(r["rmse"])) and r["decimate_deg"] == "" for r in rows)
    # at keep ratio 1 the sweep is exactly what evaluate reports for the same checkpoint
    for r in (rows[0], rows[3]):
        m = evaluate(r["checkpoint"], open_dataset(tiny_store), progress=False).overall
        assert float(r["rmse"]) == m.rmse and float(r["delta1"]) == m.delta1
    # dropping beams changes what the ref-d model sees, so its error changes; so does bridging
    ref = [float(r["rmse"]) for r in rows if r["input_method"] == "ref-d"]
    assert len(set(ref)) == 5
    assert len({r["checkpoint"] for r in rows}) == 2  # evaluate-only: one run per input method
    data = json.loads((out / "dropout.json").read_text())
    assert data["rmse_units"] == "m" and data["delta_units"] == "%" and len(data["points"]) == 8
    assert data["protocol"] == "evaluate-only"
    _png(out / "dropout_rmse.png")
    _png(out / "dropout_delta1.png")

    # decimation mode: the store's 181 beams over 120 deg are 2/3 deg apart; emulate 2 deg
    res = runner.invoke(main, [*base, "--keep-ratios", "1.0", "--decimate-deg", "2.0",
                               "--out", str(tmp_path / "dec"), "--cache", str(out / "runs")])
    assert res.exit_code == 0, res.output
    assert res.stderr.count("reusing") == 2
    dec = list(csv.DictReader(io.StringIO((tmp_path / "dec" / "dropout.csv").read_text())))
    assert [float(r["decimate_deg"]) for r in dec] == [2.0, 2.0]
    assert float(dec[1]["rmse"]) != float(rows[3]["rmse"])

    one_line_error(runner.invoke(main, [*args, "--keep-ratios", "1.0,2"]), "--keep-ratios", "outside [0, 1]")
    one_line_error(runner.invoke(main, [*args, "--decimate-deg", "0.1"]), "finer than")
    one_line_error(runner.invoke(main, [*args, "--input-methods", "lidar"]), "lidar")


@pytest.mark.slow
def test_retrain_and_resolution_protocols(tiny: list[str], tiny_store: Path, tmp_path: Path,
                                          one_line_error) -> None:
    runner = CliRunner()
    sets = [a for s in tiny + ["optim.epochs=1", "model=msdpn", "model_args.msdpn.stages=1",
                               "data.size=[32, 48]"] for a in ("--set", s)]
    cache = tmp_path / "runs"
    base = ["sweep-dropout", "--dataset", str(tiny_store), "--preset", "quick", "--no-progress",
            "--cache", str(cache), *sets]
    # one model per keep ratio and reading, trained and evaluated on the same scans
    res = runner.invoke(main, [*base, "--retrain", "--keep-ratios", "1.0,0.5", "--out", str(tmp_path / "re")])
    assert res.exit_code == 0, res.output
    rows = list(csv.DictReader(io.StringIO((tmp_path / "re" / "dropout.csv").read_text())))
    assert [(r["input_method"], float(r["keep_ratio"]), r["bridge"]) for r in rows] == [
        ("proj-d", 1.0, ""), ("proj-d", 0.5, ""), ("ref-d", 1.0, ""), ("ref-d", 0.5, "True"), ("ref-d", 0.5, "False")]
    assert len({r["checkpoint"] for r in rows}) == 5
    assert json.loads((tmp_path / "re" / "dropout.json").read_text())["protocol"] == "retrain"
    # the run trained on full scans is the one compare and the evaluate-only sweep use
    res = runner.invoke(main, [*base, "--keep-ratios", "1.0", "--out", str(tmp_path / "eval")])
    assert res.exit_code == 0 and res.stderr.count("reusing") == 2, res.output
    # resolution mode: the 2/3-deg scan decimated to 2 and 4 degrees between beams
    out = tmp_path / "res"
    res = runner.invoke(main, [*base, "--mode", "resolution", "--resolutions", "2,4", "--retrain", "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert res.stdout.splitlines()[0] == "curve,resolution_deg,rmse [m],delta1 [%]"
    rows = list(csv.DictReader(io.StringIO((out / "resolution.csv").read_text())))
    assert [(r["input_method"], float(r["decimate_deg"])) for r in rows] == [
        ("proj-d", 2.0), ("proj-d", 4.0), ("ref-d", 2.0), ("ref-d", 4.0)]
    assert len({r["checkpoint"] for r in rows}) == 4
    _png(out / "resolution_rmse.png")
    one_line_error(runner.invoke(main, [*base, "--mode", "resolution", "--resolutions", "0.1", "--out", str(out)]),
                   "--resolutions", "finer than")
