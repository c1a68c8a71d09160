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
from msdpn_bench.experiments.sweep import SweepError, parse_keep_ratios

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


def test_sweep_dropout_end_to_end(tiny: list[str], tiny_store: Path, tmp_path: Path, one_line_error) -> None:
    runner = CliRunner()
    sets = [a for s in tiny + ["optim.epochs=1"] for a in ("--set", s)]
    out = tmp_path / "sweep"
    base = ["sweep-dropout", "--dataset", str(tiny_store), "--preset", "quick", "--no-progress", *sets]
    args = [*base, "--keep-ratios", "1.0,0.5,0.1", "--out", str(out)]
    res = runner.invoke(main, args)
    assert res.exit_code == 0, res.output
    assert res.stdout.splitlines()[0] == "input_method,keep_ratio,rmse [m],delta1 [%]"
    rows = list(csv.DictReader(io.StringIO((out / "dropout.csv").read_text())))
    assert [(r["input_method"], float(r["keep_ratio"])) for r in rows] == [
        (m, k) for m in ("proj-d", "ref-d") for k in (1.0, 0.5, 0.1)]
    assert all(r["rmse_units"] == "m" and math.isfinite(float(r["rmse"])) and r["decimate_deg"] == "" for r in rows)
    # at keep ratio 1 the sweep is exactly what evaluate reports for the same checkpoint
    for r in rows[::3]:
        m = evaluate(r["checkpoint"], tiny_store, progress=False).overall
        assert float(r["rmse"]) == m.rmse and float(r["delta1"]) == m.delta1
    # dropping beams changes what the ref-d model sees, so its error changes
    ref = [float(r["rmse"]) for r in rows if r["input_method"] == "ref-d"]
    assert len(set(ref)) == 3
    data = json.loads((out / "dropout.json").read_text())
    assert data["rmse_units"] == "m" and data["delta_units"] == "%" and len(data["points"]) == 6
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
