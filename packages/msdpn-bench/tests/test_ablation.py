"""msdpn-bench ablation: the rows of Tables I and II, and both tables end to end with real msdpn
runs (N = 1 and 2 at 32x64) sharing one cache."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

import pytest
from click.testing import CliRunner
from msdpn_bench.cli import main
from msdpn_bench.config import build_config
from msdpn_bench.experiments.ablation import AblationError, variants
from msdpn_bench.experiments.csfa import csfa_variants
from msdpn_bench.experiments.loss import loss_variants

pytestmark = pytest.mark.usefixtures("one_thread")

#: msdpn at 32x64, one step of 4 frames per run.
SETS = ("data.size=[32, 64]", "optim.batch_size=4", "optim.epochs=1", "data.max_train_frames=4",
        "data.num_workers=0", "data.augment=false")


def test_the_rows_are_the_papers() -> None:
    loss = loss_variants()
    assert [(v.loss, v.input_method) for v in loss] == [
        ("liao", "proj-d"), ("liao", "ref-d"), ("l1", "proj-d"), ("l1", "ref-d")]
    assert all(v.stages == 2 for v in loss)
    assert [v.model_args["head"] for v in loss] == ["bins", "bins", "regression", "regression"]
    csfa = csfa_variants()
    assert [(v.name, v.stages, v.csfa) for v in csfa] == [
        ("1", 1, "none"), ("2-none", 2, "none"), ("2-connection", 2, "connection"),
        ("2-conv", 2, "conv"), ("4-conv", 4, "conv")]
    assert {v.input_method for v in csfa} == {"ref-d"}
    # Table I's "L_r, ref-d" and Table II's "2xRes-18, connection + conv" are one training run
    base = build_config("quick")
    ident = {"dataset": "x"}
    assert loss[3].config(base).key(ident) == csfa[3].config(base).key(ident)
    assert loss[2].config(base).key(ident) != loss[3].config(base).key(ident)
    # ... and Table II's "1" is the quick preset's msdpn run of compare
    assert csfa[0].config(base).key(ident) == base.for_run("msdpn", "ref-d").key(ident)
    cfg = loss[0].config(base)
    assert cfg.loss.kind == "liao" and cfg.model == "msdpn" and cfg.builder_args == {"head": "bins"}
    assert [v.name for v in variants("csfa", rows=["4-conv", "1"])] == ["1", "4-conv"]
    with pytest.raises(AblationError, match="unknown row"):
        variants("loss", rows=["2-conv"])
    with pytest.raises(AblationError, match="one input method"):
        variants("csfa", ["proj-d", "ref-d"])


def test_tables_one_and_two_end_to_end(tiny_store: Path, tmp_path: Path, one_line_error) -> None:
    runner = CliRunner()
    cache = tmp_path / "runs"
    sets = [a for s in SETS for a in ("--set", s)]
    common = ["--dataset", str(tiny_store), "--preset", "quick", "--cache", str(cache), "--no-progress", *sets]

    res = runner.invoke(main, ["ablation", "--table", "loss", "--input-methods", "ref-d",
                               "--out", str(tmp_path / "t1"), *common])
    assert res.exit_code == 0, res.output
    assert "| Loss | Input | Backbone | Params | FLOPs | RMSE [m] |" in res.stdout
    # each loss by its one name, the config's, with the paper's symbol beside it
    assert "| liao (L_r + L_c) | RGB+ref-d | 2xRes-18 |" in res.stdout and "| l1 (L_r) | RGB+ref-d | 2xRes-18 |" in res.stdout
    assert "**" in res.stdout
    t1 = json.loads((tmp_path / "t1" / "ablation-loss.json").read_text())
    assert t1["rmse_units"] == "m" and [r["info"]["loss"] for r in t1["rows"]] == ["liao", "l1"]
    # the bin head adds parameters and MACs to the same 2-stage network
    assert t1["rows"][0]["params"] > t1["rows"][1]["params"]
    rows = list(csv.DictReader(io.StringIO((tmp_path / "t1" / "ablation-loss.csv").read_text())))
    assert len(rows) == 2 and all(float(r["rmse"]) > 0 and r["rmse_units"] == "m" for r in rows)
    tex = (tmp_path / "t1" / "ablation-loss.tex").read_text()
    assert r"\toprule" in tex and r"\bottomrule" in tex and r"\textbf{" in tex and "RMSE [m]" in tex

    res = runner.invoke(main, ["ablation", "--table", "csfa", "--rows", "1,2-conv",
                               "--out", str(tmp_path / "t2"), *common])
    assert res.exit_code == 0, res.output
    assert "[2/2] 2-conv: reusing" in res.stderr and "[1/2] 1: training" in res.stderr
    assert "| Stages | Connection | Conv. |" in res.stdout
    assert "| 1xRes-18 |  |  |" in res.stdout and "| 2xRes-18 | ✓ | ✓ |" in res.stdout
    t2 = json.loads((tmp_path / "t2" / "ablation-csfa.json").read_text())
    assert [r["info"]["stages"] for r in t2["rows"]] == [1, 2]
    assert t2["rows"][1]["metrics"] == t1["rows"][1]["metrics"]  # the shared run, evaluated again
    assert t2["rows"][0]["params"] < t2["rows"][1]["params"]
    for name in ("ablation-csfa.md", "ablation-csfa.csv", "ablation-csfa.tex", "ablation-csfa.json"):
        assert (tmp_path / "t2" / name).stat().st_size > 0
    assert r"\checkmark" in (tmp_path / "t2" / "ablation-csfa.tex").read_text()

    bad = ["ablation", "--out", str(tmp_path / "bad"), *common]
    one_line_error(runner.invoke(main, bad + ["--table", "csfa", "--rows", "3-conv"]), "unknown row", "2-conv")
    one_line_error(runner.invoke(main, bad + ["--table", "loss", "--input-methods", "rgb"]), "proj-d and ref-d")
    res = runner.invoke(main, bad + ["--table", "stages"])
    assert res.exit_code == 2 and "stages" in res.output
