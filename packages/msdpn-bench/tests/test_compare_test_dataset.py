"""``compare --dataset TRAIN --test-dataset TEST``: training and test frames recorded apart, in two
stores (as docs/your-robot.md converts a robot's bags), compared without a merge."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from click.testing import CliRunner
from msdpn_bench.cli import main
from msdpn_data.testing.stores import make_store

pytestmark = pytest.mark.usefixtures("one_thread")


def _sets(items: list[str]) -> list[str]:
    return [a for s in items for a in ("--set", s)]


def test_compare_trains_on_one_store_and_evaluates_on_the_other(tiny: list[str], tmp_path: Path,
                                                                one_line_error) -> None:
    train = make_store(tmp_path / "robot-train.h5", frames=8, sequences=2, splits=("train",))
    test = make_store(tmp_path / "robot-test.h5", frames=4, sequences=1, splits=("test",), wall=4.0)
    base = ["compare", "--dataset", str(train), "--preset", "quick", "--models", "example-unet",
            "--input-methods", "rgb,ref-d", "--out", str(tmp_path / "cmp"), "--no-progress",
            *_sets([*tiny, "optim.epochs=1"])]
    runner = CliRunner()
    # the training store alone has no test frame: said, and the flag that gives them
    one_line_error(runner.invoke(main, base), "robot-train.h5", "split 'test', which serves no frame")
    res = runner.invoke(main, [*base, "--test-dataset", str(test)])
    assert res.exit_code == 0, res.output
    assert "synthetic (test split of robot-test), preset quick" in res.stdout
    table = json.loads((tmp_path / "cmp" / "comparison.json").read_text())
    log = json.loads((tmp_path / "cmp" / "runs.json").read_text())
    assert log["store"] == str(train) and log["test_store"] == str(test)
    # each row is its run evaluated on the test store: what evaluate says of that checkpoint there
    for row in table["rows"]:
        checkpoint = Path(row["info"]["folder"]) / "last.safetensors"
        alone = runner.invoke(main, ["evaluate", "--dataset", str(test), "--checkpoint", str(checkpoint), "--json",
                                     "--device", "cpu"])
        assert alone.exit_code == 0, alone.output
        overall = json.loads(alone.stdout)["overall"]
        assert row["metrics"]["rmse"] == pytest.approx(overall["rmse"])
        assert row["metrics"]["images"] == overall["images"] == 4
    # the dry run plans the same: trained on the 16 training frames, evaluated on the test store's 4
    plan = runner.invoke(main, [*base, "--test-dataset", str(test), "--dry-run", "--json"])
    assert plan.exit_code == 0, plan.output
    runs = json.loads(plan.stdout)["runs"]
    assert [(r["frames"], r["eval_frames"], r["cached"]) for r in runs] == [(16, 4, True)] * 2
    # stores of other units are refused
    other = make_store(tmp_path / "mm.h5", frames=2, splits=("test",), depth_units="mm")
    one_line_error(runner.invoke(main, [*base, "--test-dataset", str(other)]), "mm.h5", "in mm", "in m")
