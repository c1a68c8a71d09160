"""msdpn-bench reproduce: every experiment on a tiny store, one report whose claims are computed
from the numbers the experiments wrote; and the claim checks on rows with known orderings."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest
from click.testing import CliRunner
from msdpn_bench.cli import main
from msdpn_bench.experiments.compare import compare_claims
from msdpn_bench.experiments.csfa import csfa_claims
from msdpn_bench.metrics import DepthMetrics
from msdpn_bench.report import claims as c
from msdpn_bench.report.tables import ComparisonTable, ResultRow

pytestmark = pytest.mark.usefixtures("one_thread")

#: msdpn at 32x48, one step of 4 frames per run
TINY = ("data.size=[32, 48]", "optim.batch_size=4", "optim.epochs=1", "data.max_train_frames=4",
        "data.num_workers=0", "data.augment=false",
        # Table III's ResNet-50 baselines with ResNet-18 encoders: the same code, a quarter the time
        "model_args.ma-karaman.backbone=resnet18", "model_args.liao.backbone=resnet18")


def _metrics(rmse: float, delta1: float = 50.0) -> DepthMetrics:
    return DepthMetrics(rmse, 0.1, delta1, 80.0, 90.0, 100, 1, "mm", "pixels")


def _row(method: str, rmse: float, **info: object) -> ResultRow:
    return ResultRow(method, str(info.get("model", "msdpn")), "", None, None, (8, 8), _metrics(rmse), dict(info))


def test_claims_follow_the_numbers() -> None:
    csfa = ComparisonTable([_row("ref-d", rmse, row=name) for name, rmse in
                            (("1", 512), ("2-none", 516), ("2-connection", 506), ("2-conv", 491), ("4-conv", 495))])
    verdicts = {x.text: x.verdict for x in csfa_claims(csfa)}
    assert verdicts == {"2 stages (with CSFA) beat 1": c.AGREES,
                        "stacking 2 stages without CSFA is worse than 1": c.AGREES,
                        "CSFA's connection helps": c.AGREES, "CSFA's 1x1 convolutions help further": c.AGREES,
                        "4 stages beat 2": c.DISAGREES,
                        "4 stages: smaller errors, yet its performance gain is decreased": c.DISAGREES}
    # the quick preset's reversal: one stage ahead of two
    reversed_ = ComparisonTable([_row("ref-d", 917, row="1"), _row("ref-d", 1042, row="2-conv")])
    (two_beat_one, *rest) = csfa_claims(reversed_)
    assert two_beat_one.verdict == c.DISAGREES and "1042" in two_beat_one.evidence and "917" in two_beat_one.evidence
    assert {x.verdict for x in rest} == {c.NOT_RUN}
    table = ComparisonTable([_row(m, rmse, model=name) for m, name, rmse in
                             (("rgb", "msdpn", 1500), ("proj-d", "msdpn", 750), ("ref-d", "msdpn", 917),
                              ("proj-d", "liao", 800))])
    verdicts = {x.text: x.verdict for x in compare_claims(table)}
    assert verdicts["MSDPN beats liao with proj-d"] == c.AGREES
    assert verdicts["the laser (ref-d) beats RGB alone"] == c.AGREES
    assert verdicts["ref-d beats proj-d (MSDPN)"] == c.DISAGREES


@pytest.mark.slow
def test_reproduce_quick_on_a_tiny_store(tiny_store: Path, tmp_path: Path) -> None:
    runner = CliRunner()
    out = tmp_path / "rep"
    args = ["reproduce", "--dataset", str(tiny_store), "--preset", "quick", "--out", str(out), "--no-progress",
            *[a for s in TINY for a in ("--set", s)]]
    plan = runner.invoke(main, [*args, "--dry-run", "--json"])
    assert plan.exit_code == 0, plan.output
    runs = json.loads(plan.stdout)["runs"]
    # Table III's 3 runs of the preset and the paper's 4 baseline rows, Table I's 4, Table II's 3
    # more (its "1" is Table III's msdpn ref-d, its 2-conv Table I's L_r ref-d); the scan study
    # reuses Table III's proj-d and ref-d runs
    assert [r["experiment"] for r in runs] == ["Table III"] * 7 + ["Table I"] * 4 + ["Table II"] * 3
    assert {"model", "input_method", "loss"} <= set(runs[0]) and not out.exists()

    res = runner.invoke(main, [*args, "--json"])
    assert res.exit_code == 0, res.output
    done = json.loads(res.stdout)
    report = (out / "report.md").read_text()
    assert done["report"] == str(out / "report.md")
    for name in ("comparison.md", "comparison.png", "ablation-loss.md", "ablation-csfa.md", "dropout.csv",
                 "dropout_rmse.png", "resolution.csv", "resolution_delta1.png"):
        assert (out / name).is_file(), name
        assert f"`{name}`" in report
    for heading in ("## Table III", "## Table I", "## Table II", "## Fig. 5", "## The paper's claims, checked"):
        assert heading in report
    assert "| 491 |" in report  # the paper's Table II 2-conv RMSE beside ours
    # every claim's verdict is what the tables written beside the report say
    csfa = {r["info"]["row"]: r["metrics"]["rmse"] for r in json.loads((out / "ablation-csfa.json").read_text())["rows"]}
    claims = {x["text"]: x for x in done["claims"]}
    two_beat_one = claims["2 stages (with CSFA) beat 1"]
    assert two_beat_one["verdict"] == (c.AGREES if csfa["2-conv"] < csfa["1"] else c.DISAGREES)
    table = {(r["info"]["model"], r["input"]): r["metrics"]["rmse"]
             for r in json.loads((out / "comparison.json").read_text())["rows"]}
    laser = claims["the laser (proj-d) beats RGB alone"]
    assert laser["verdict"] == (c.AGREES if table[("msdpn", "proj-d")] < table[("msdpn", "rgb")] else c.DISAGREES)
    assert claims["ref-d beats pro-d at 0.25 deg between beams".replace("pro-d", "proj-d")]["verdict"] == c.NOT_RUN
    n_checked = sum(x["verdict"] != c.NOT_RUN for x in done["claims"])
    n_agree = sum(x["verdict"] == c.AGREES for x in done["claims"])
    assert f"{n_agree} of {n_checked} claims checked agree with the paper." in report
    # every evaluation is kept in its run's folder, once per run and scan dropout
    kept = {p: p.stat().st_mtime_ns for p in (out / "runs").glob("*/evaluations/*.json")}
    assert {p.parent.parent for p in kept} == set((out / "runs").iterdir())
    # a second reproduce reuses every run and every evaluation
    again = runner.invoke(main, args)
    assert again.exit_code == 0 and "training into" not in again.stderr
    assert {p: p.stat().st_mtime_ns for p in (out / "runs").glob("*/evaluations/*.json")} == kept


def test_an_experiment_evaluates_a_checkpoint_once(tiny_store: Path, tmp_path: Path) -> None:
    from msdpn_bench.config import build_config
    from msdpn_bench.experiments.runner import Runner
    from msdpn_data.catalog import open_dataset
    from msdpn_data.views import DropoutConfig

    exp = Runner(open_dataset(tiny_store), tmp_path, progress=False, echo=lambda _: None, device="cpu")
    run = exp.plan_run(build_config("quick", overrides=list(TINY)))
    exp.train(run, "tiny")
    first = exp.evaluate(run)
    [kept] = (run.folder / "evaluations").iterdir()
    assert json.loads(kept.read_text()) == json.loads(first.to_json())
    record = json.loads(kept.read_text())
    record["overall"]["rmse"] = -1.0  # what a second evaluation could not give
    kept.write_text(json.dumps(record))
    assert exp.evaluate(run).overall.rmse == -1.0  # read back, not evaluated again
    assert exp.evaluate(run, dropout=DropoutConfig(keep_ratio=0.5)).overall.rmse > 0  # another key
    kept.write_text("{half a record")
    assert exp.evaluate(run).overall == first.overall  # unreadable: evaluated again
    stamp = run.checkpoint.stat().st_mtime_ns
    os.utime(run.checkpoint, ns=(stamp + 10**9, stamp + 10**9))  # e.g. the run resumed and saved
    assert exp.evaluate(run).overall == first.overall
    assert len(list((run.folder / "evaluations").iterdir())) == 3
