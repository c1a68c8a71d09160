"""The KITTI depth completion benchmark's protocol on its official layouts, written from the shared
real frames: ``compare --dataset kitti-dc`` on val_selection_cropped with the benchmark's metrics
(checked against the devkit's formulas written out here), N lines of the Velodyne through the run
configuration (``data.lines``) and ``sweep-dropout --mode lines``."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from msdpn_bench.cli import main
from msdpn_bench.evaluate import evaluate
from msdpn_bench.predict import load_predictor
from msdpn_bench.protocols import KITTI_DC, protocol_for
from msdpn_bench.run_views import view
from msdpn_data.catalog import open_dataset
from msdpn_data.cli import main as data_main
from msdpn_test_helpers import kitti_dc, sweeps

_, SAMPLE = sweeps.real_samples(Path(__file__).parents[2] / "msdpn-data" / "tests" / "x.py")
pytestmark = [pytest.mark.skipif(SAMPLE is None or not SAMPLE.is_dir(),
                                 reason="shared real KITTI sample not found: set MSDPN_SHARED_DATA"),
              pytest.mark.usefixtures("one_thread")]
#: One small step per run, at the benchmark crop's aspect (352x1216 / 11).
SMALL = ("model=example-unet", "data.size=[32, 112]", "optim.batch_size=3", "optim.epochs=1",
         "data.num_workers=0", "optim.lr=1e-3")


def _sets(items: tuple[str, ...] | list[str]) -> list[str]:
    return [a for s in items for a in ("--set", s)]


@pytest.fixture(scope="module")
def store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Both layouts converted with the raw drives: train (3 frames), val (3), val_selection_cropped (3)."""
    src = kitti_dc.write_kitti_dc(tmp_path_factory.mktemp("layout"), SAMPLE)  # type: ignore[arg-type]
    out = tmp_path_factory.mktemp("store") / "kitti-dc.h5"
    res = CliRunner().invoke(data_main, ["convert", "kitti-dc", str(src), "--out", str(out), "--raw", str(src / "raw")])
    assert res.exit_code == 0, res.output
    return out


def devkit(preds: list[np.ndarray], gts: list[np.ndarray]) -> dict[str, float]:
    """evaluate_depth.cpp's mae, rmse, inverse mae and inverse rmse: per image over the pixels with
    ground truth, then the mean over images; in mm and 1/km as the leaderboard shows them."""
    per = []
    for pred, gt in zip(preds, gts, strict=True):
        d_gt, d_ipol = gt[gt > 0].astype(np.float64), pred[gt > 0].astype(np.float64)
        d_err, d_err_inv = np.abs(d_gt - d_ipol), np.abs(1.0 / d_gt - 1.0 / d_ipol)
        per.append((np.mean(d_err), np.sqrt(np.mean(d_err**2)), np.mean(d_err_inv), np.sqrt(np.mean(d_err_inv**2))))
    mae, rmse, imae, irmse = (1000.0 * v for v in np.mean(per, axis=0))
    return {"mae": mae, "rmse": rmse, "imae": imae, "irmse": irmse}


def test_compare_on_kitti_dc_evaluates_val_selection_cropped_with_the_benchmarks_metrics(
        store: Path, tmp_path: Path) -> None:
    assert protocol_for("kitti-dc") is KITTI_DC and protocol_for("kitti-raw").name == "kitti"
    out = tmp_path / "cmp"
    res = CliRunner().invoke(main, ["compare", "--dataset", str(store), "--preset", "quick", "--input-methods",
                                    "rgb,proj-d", "--out", str(out), "--no-progress", *_sets(SMALL)])
    assert res.exit_code == 0, res.output
    assert "kitti-dc (val_selection_cropped split)" in res.stdout
    for header in ("KITTI RMSE [mm]", "KITTI MAE [mm]", "KITTI iRMSE [1/km]", "KITTI iMAE [1/km]", "RMSE [m]"):
        assert header in res.stdout
    table = json.loads((out / "comparison.json").read_text())
    dataset = open_dataset(store)
    for row in table["rows"]:
        mine = row["metrics"]["kitti_dc"]
        assert mine["images"] == 3 and mine["units"] == {"rmse": "mm", "mae": "mm", "irmse": "1/km", "imae": "1/km"}
        checkpoint = Path(row["info"]["folder"]) / "last.safetensors"
        predictor = load_predictor(checkpoint=checkpoint)
        test = view(predictor.config, dataset, "val_selection_cropped", train=False)
        samples = [test[i] for i in range(len(test))]
        want = devkit([predictor.predict_sample(s) for s in samples], [s["gt"][0].numpy() for s in samples])
        for key, value in want.items():
            assert mine[key] == pytest.approx(value, rel=1e-5), key
    csv_rows = list(csv.DictReader(io.StringIO((out / "comparison.csv").read_text())))
    assert float(csv_rows[0]["kitti_dc_rmse"]) == table["rows"][0]["metrics"]["kitti_dc"]["rmse"]
    assert r"KITTI iRMSE [1/km]" in (out / "comparison.tex").read_text()


def test_lines_through_the_run_configuration(store: Path, tmp_path: Path, one_line_error) -> None:
    runner = CliRunner()
    base = ["train", "--dataset", str(store), "--preset", "quick", "--input-method", "proj-d", "--no-progress",
            *_sets(SMALL)]
    res = runner.invoke(main, [*base, "--out", str(tmp_path / "lines"), *_sets(["data.lines=4",
                                                                              "data.line_protocol=ognidc"])])
    assert res.exit_code == 0, res.output
    config = json.loads((tmp_path / "lines" / "config.json").read_text())["config"]
    assert (config["data"]["lines"], config["data"]["line_protocol"]) == (4, "ognidc")
    result = evaluate(tmp_path / "lines" / "last.safetensors", open_dataset(store), progress=False)
    assert (result.info["lines"], result.info["line_protocol"], result.split) == (4, "ognidc", "val_selection_cropped")
    assert result.overall.kitti_dc is None  # evaluate() adds the benchmark's metrics when asked
    # the command adds them on this protocol; the 2D scan is the default input
    res = runner.invoke(main, ["evaluate", "--dataset", str(store), "--checkpoint",
                               str(tmp_path / "lines" / "last.safetensors"), "--json"])
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["overall"]["kitti_dc"]["images"] == 3
    one_line_error(runner.invoke(main, [*base, "--input-method", "ref-d", "--out", str(tmp_path / "r"),
                                        *_sets(["data.lines=4"])]), "ref-d", "use proj-d")
    one_line_error(runner.invoke(main, [*base, "--out", str(tmp_path / "p"), *_sets(["data.line_protocol=rings"])]),
                   "data.line_protocol", "set data.lines too")


def test_sweep_lines(store: Path, tmp_path: Path, one_line_error) -> None:
    runner = CliRunner()
    out = tmp_path / "sweep"
    args = ["sweep-dropout", "--dataset", str(store), "--preset", "quick", "--mode", "lines", "--lines", "1,4,64",
            "--out", str(out), "--no-progress", *_sets(SMALL)]
    res = runner.invoke(main, args)
    assert res.exit_code == 0, res.output
    assert res.stdout.splitlines()[0] == "curve,lines,rmse [m],delta1 [%]"
    rows = list(csv.DictReader(io.StringIO((out / "lines.csv").read_text())))
    assert [(r["input_method"], int(r["lines"])) for r in rows] == [("proj-d", 1), ("proj-d", 4), ("proj-d", 64)]
    assert len({r["checkpoint"] for r in rows}) == 1  # trained on the 2D scan, evaluated on each N
    assert len({r["rmse"] for r in rows}) == 3
    data = json.loads((out / "lines.json").read_text())
    assert data["line_protocol"] == "rings" and data["protocol"] == "evaluate-only"
    for name in ("lines_rmse.png", "lines_delta1.png"):
        assert (out / name).stat().st_size > 10_000
    # one model per N, trained on its lines
    res = runner.invoke(main, [*args[:8], "1,64", "--retrain", "--line-protocol", "pitch-bins",
                               "--out", str(tmp_path / "re"), "--no-progress", *_sets(SMALL)])
    assert res.exit_code == 0, res.output
    rows = list(csv.DictReader(io.StringIO((tmp_path / "re" / "lines.csv").read_text())))
    assert len({r["checkpoint"] for r in rows}) == 2
    assert json.loads((tmp_path / "re" / "lines.json").read_text())["line_protocol"] == "pitch-bins"
    one_line_error(runner.invoke(main, [*args, "--input-methods", "proj-d,ref-d"]), "ref-d", "--mode lines")
    one_line_error(runner.invoke(main, [*args, "--lines", "3", "--line-protocol", "ognidc"]), "must divide 64")
    one_line_error(runner.invoke(main, [*args[:5], "--line-protocol", "ognidc", "--out", str(out)]),
                   "--line-protocol", "--mode lines")
