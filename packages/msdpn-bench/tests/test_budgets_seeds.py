"""Learning curves (--budgets) and seed spread (--seeds) through the CLI on a tiny store: curves
written, a cached run extended rather than retrained (to the same weights as a straight run),
claims judged per budget and on paired seeds."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

import pytest
import torch
from click.testing import CliRunner
from msdpn_bench.checkpoint import load_checkpoint
from msdpn_bench.cli import main
from msdpn_bench.metrics import DepthMetrics
from msdpn_bench.report import claims as c

pytestmark = pytest.mark.usefixtures("one_thread")

#: 32x48; budget 1 = 4 frames x 1 epoch = 1 step of 4 (the store has 8 training frames:
#: 2 steps an epoch, so budget 3 stops mid-epoch)
TINY = ("data.size=[32, 48]", "optim.batch_size=4", "optim.epochs=1", "data.max_train_frames=4",
        "data.num_workers=0", "data.augment=false",
        # Table III's ResNet-50 baselines with ResNet-18 encoders: the same code, a quarter the time
        "model_args.ma-karaman.backbone=resnet18", "model_args.liao.backbone=resnet18")


def _args(store: Path, out: Path, *extra: str) -> list[str]:
    # the example plugin's small U-Net: budgets and seeds are the runner's, whatever the model
    return ["compare", "--dataset", str(store), "--preset", "quick", "--out", str(out), "--no-progress",
            "--models", "example-unet", "--input-methods", "proj-d,ref-d", *[a for s in TINY for a in ("--set", s)], *extra]


def _kept(out: Path, method: str) -> dict[str, int]:
    [folder] = [f for f in (out / "runs").iterdir() if f.name.startswith(f"example-unet-{method}-")]
    return {p.name: p.stat().st_mtime_ns for p in (folder / "steps").iterdir()}


def test_curves_and_a_longer_budget_extends_the_cached_run(tiny_store: Path, tmp_path: Path,
                                                           one_line_error) -> None:
    runner, out = CliRunner(), tmp_path / "out"
    res = runner.invoke(main, _args(tiny_store, out, "--budgets", "1,2"))
    assert res.exit_code == 0, res.output
    rows = list(csv.DictReader(io.StringIO((out / "curves.csv").read_text())))
    assert [(r["row"], float(r["budget"]), int(r["steps"]), int(r["samples"])) for r in rows] == [
        ("example-unet proj-d", 1.0, 1, 4), ("example-unet proj-d", 2.0, 2, 8),
        ("example-unet ref-d", 1.0, 1, 4), ("example-unet ref-d", 2.0, 2, 8)]
    assert all(float(r["train_s"]) > 0 and float(r["rmse"]) > 0 for r in rows)
    assert len(json.loads((out / "curves.json").read_text())["points"]) == 4
    assert (out / "curves.png").stat().st_size > 1000
    before = _kept(out, "ref-d")
    assert sorted(before) == ["step-000001.safetensors", "step-000002.safetensors"]

    # a longer budget resumes the cached run from its step 2, keeping what it kept; step 5 is
    # mid-epoch, so the run also stops and resumes inside an epoch
    res = runner.invoke(main, _args(tiny_store, out, "--budgets", "1,2,5"))
    assert res.exit_code == 0, res.output
    assert "training into" not in res.stderr and res.stderr.count("from step 2 to 5") == 2
    after = _kept(out, "ref-d")
    assert {k: after[k] for k in before} == before and "step-000005.safetensors" in after
    # ... to the weights a run trained straight to budget 5 has, bit for bit
    res = runner.invoke(main, _args(tiny_store, tmp_path / "straight", "--budgets", "5"))
    assert res.exit_code == 0, res.output
    [extended, straight] = [next((o / "runs").glob("example-unet-ref-d-*/steps/step-000005.safetensors"))
                            for o in (out, tmp_path / "straight")]
    a, b = load_checkpoint(extended).model_state, load_checkpoint(straight).model_state
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    # a budget whose weights were not kept cannot be had from the longer run
    one_line_error(runner.invoke(main, _args(tiny_store, out, "--budgets", "3")), "were not kept", "--cache")


def test_seeds_give_mean_and_spread(tiny_store: Path, tmp_path: Path) -> None:
    out = tmp_path / "seeds"
    res = CliRunner().invoke(main, _args(tiny_store, out, "--seeds", "2", "--json"))
    assert res.exit_code == 0, res.output
    rows = json.loads(res.stdout)["rows"]
    for row in rows:
        m = row["metrics"]
        seeds = [s["rmse"] for s in m["seeds"]]
        assert len(seeds) == 2 and m["rmse"] == pytest.approx(sum(seeds) / 2)
        assert m["std"]["rmse"] == pytest.approx(abs(seeds[0] - seeds[1]) / 2 ** 0.5)
    assert " ± " in (out / "comparison.md").read_text() and "mean ± std of 2 seeds" in json.loads(res.stdout)["caption"]
    assert len({p.name for p in (out / "runs").iterdir()}) == 4  # 2 rows x 2 seeds


def _m(rmse: float, *seeds: float) -> DepthMetrics:
    one = [DepthMetrics(s, 0.1, 50.0, 80.0, 90.0, 100, 1, "mm", "pixels") for s in seeds]
    return DepthMetrics.mean_of(one) if one else DepthMetrics(rmse, 0.1, 50.0, 80.0, 90.0, 100, 1, "mm", "pixels")


def test_paired_seeds_decide_a_claim_or_leave_it_within_spread() -> None:
    # the rows move by 67 mm from seed to seed, their difference by 1.5 mm: a verdict with three
    # seeds (14 SE, past Student's 4.30); two such seeds are 8.3 SE, short of t(1) = 12.71
    three = (("a", _m(0, 537, 471.5, 500)), ("b", _m(0, 544, 477, 506.5)))
    assert c.beats("x", "a beats b", *three).verdict == c.AGREES
    assert c.beats("x", "b beats a", *reversed(three)).verdict == c.DISAGREES
    assert c.beats("x", "a beats b", ("a", _m(0, 537, 471.5)), ("b", _m(0, 544, 477))).verdict == c.WITHIN_SPREAD
    # differences of both signs: not a verdict, whatever the means say
    within = c.beats("x", "a beats b", ("a", _m(0, 500, 480, 470)), ("b", _m(0, 510, 470, 475)))
    assert within.verdict == c.WITHIN_SPREAD and "paired difference" in within.evidence
    # one seed: the sign decides
    assert c.beats("x", "a beats b", ("a", _m(500)), ("b", _m(501))).verdict == c.AGREES


def test_a_claim_over_budgets_holds_from_the_first_budget_it_keeps_holding() -> None:
    def claims(*verdicts: str) -> list[c.Claim]:
        return [c.Claim("Table II", f"claim {i}", v, "numbers") for i, v in enumerate(verdicts)]

    judged = c.over_budgets({1.0: claims(c.DISAGREES, c.AGREES, c.AGREES, c.NOT_RUN),
                             4.0: claims(c.AGREES, c.DISAGREES, c.AGREES, c.NOT_RUN),
                             10.0: claims(c.AGREES, c.AGREES, c.WITHIN_SPREAD, c.NOT_RUN)})
    assert [(x.verdict, x.holds_from) for x in judged] == [(c.AGREES, 4.0), (c.AGREES, 10.0),
                                                            (c.WITHIN_SPREAD, None), (c.NOT_RUN, None)]
    table = c.format_claims(judged)
    assert "✓ agrees from budget 4x" in table and "1x ✗ 4x ✓ 10x ✓" in table and "within seed spread" in table


@pytest.mark.slow
def test_reproduce_judges_every_claim_at_every_budget(tiny_store: Path, tmp_path: Path) -> None:
    out = tmp_path / "rep"
    res = CliRunner().invoke(main, ["reproduce", "--dataset", str(tiny_store), "--preset", "quick", "--out", str(out),
                                    "--no-progress", "--budgets", "1,2", "--json",
                                    *[a for s in TINY for a in ("--set", s)]])
    assert res.exit_code == 0, res.output
    claims = json.loads(res.stdout)["claims"]
    judged = [x for x in claims if x["verdict"] != c.NOT_RUN]
    assert judged and all([b for b, _ in x["by_budget"]] == [1.0, 2.0] for x in judged)
    for x in judged:  # the verdict follows the budgets: agrees exactly when it holds from one
        assert (x["verdict"] == c.AGREES) == (x["holds_from"] is not None)
    report = (out / "report.md").read_text()
    assert "| per budget |" in report and "curves.png" in report
    for name in ("comparison-curves.csv", "ablation-loss-curves.csv", "ablation-csfa-curves.json",
                 "dropout-curves.png", "resolution-curves.csv"):
        assert (out / name).is_file(), name
    # every claim of the paper is in the report, run here or not
    texts = {x["text"] for x in claims}
    assert {"MSDPN beats cheng-cspn with proj-d on KITTI", "ref-d beats proj-d on every test date",
            "MSDPN has the fewest params and FLOPs"} <= texts



def test_a_budget_of_a_run_set_in_steps_multiplies_its_steps(tiny_store: Path, tmp_path: Path) -> None:
    res = CliRunner().invoke(main, ["ablation", "--dataset", str(tiny_store), "--preset", "quick", "--table", "csfa",
                                    "--rows", "1", "--out", str(tmp_path), "--set", "optim.steps=5",
                                    "--budgets", "1,2", "--dry-run", "--json"])
    assert res.exit_code == 0, res.output
    [run] = json.loads(res.stdout)["runs"]
    assert run["steps"] == 10 and run["budgets"] == [1.0, 2.0]
