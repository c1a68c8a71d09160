"""The dry-run estimate: figures measured once on this machine, cached by what changes them, and
read back by every later plan. How close the estimate comes to a real run is a benchmark
(packages/msdpn-bench/benchmarks/test_estimate_accuracy.py), not a timed test."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import pytest
import torch
from click.testing import CliRunner
from msdpn_bench.cli import main
from msdpn_bench.config import build_config
from msdpn_bench.estimate import run_estimate, run_seconds, timing_file, timing_key, timings_dir

pytestmark = pytest.mark.usefixtures("one_thread")


@pytest.fixture
def cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """An empty msdpn cache folder for one test, and no limit on the time spent measuring (the
    budget is this process's, and the suite's other plans spend from it)."""
    monkeypatch.setenv("MSDPN_CACHE", str(tmp_path / "cache"))
    monkeypatch.setenv("MSDPN_ESTIMATE_BUDGET", "1e9")
    return tmp_path / "cache"


def _files() -> dict[Path, tuple[int, str]]:
    return {p: (p.stat().st_mtime_ns, p.read_text()) for p in timings_dir().glob("*.json")}


def test_a_second_estimate_measures_nothing_and_reads_the_same_figures(tiny: list[str], cache: Path,
                                                                       capfd: pytest.CaptureFixture) -> None:
    cfg = build_config("quick", overrides=[*tiny, "optim.epochs=2"])
    first, sources = run_estimate(cfg, 12, 10, evaluations=2)
    assert sources == ("timed",) and capfd.readouterr().err == ""  # said in the plan's table, not on stderr
    files = _files()
    # its training and evaluation figures, and the reference run's (msdpn, 1 stage, proj-d at
    # 72x96, batch 8), which a figure past the budget would be scaled from
    assert timings_dir() == cache / "timings" and len(files) == 4
    from msdpn_bench.estimate import reference_config

    reference = reference_config(cfg)
    assert all(timing_file(timing_key(reference, k)) in files for k in ("train", "eval"))
    train, evaluation = (json.loads(timing_file(timing_key(cfg, k)).read_text()) for k in ("train", "eval"))
    assert train["key"]["cpu"] and train["key"]["torch"] == torch.__version__ and train["key"]["batch"] == 4
    # 2 epochs of 12 // 4 steps and a checkpoint each, 2 evaluations of ceil(10 / 8) batches
    t, e = train["seconds"], evaluation["seconds"]
    assert t["step_s"] > 0 and t["save_s"] > 0 and e["batch_s"] > 0
    assert first == pytest.approx(2 * (3 * t["step_s"] + t["save_s"]) + 2 * 2 * e["batch_s"])

    assert run_estimate(cfg, 12, 10, evaluations=2) == (first, ("kept",))
    assert capfd.readouterr().err == "" and _files() == files  # nothing measured, nothing written
    # a cached run is only evaluated: no training figure is needed
    assert run_seconds(cfg, 0, 10) == pytest.approx(2 * e["batch_s"])
    # another evaluation batch is another evaluation figure, and the training one is kept
    assert run_estimate(cfg.replace(eval=dataclasses.replace(cfg.eval, batch_size=2)), 12, 10)[1] == ("timed", "kept")
    assert len(_files()) == 5
    assert run_seconds(cfg, 0, 0) == 0.0


@pytest.mark.parametrize(("change", "kinds"), [
    ("optim.batch_size=8", {"train"}),
    ("eval.batch_size=2", {"eval"}),
    ("data.size=[32, 64]", {"train", "eval"}),
    ("input_method=proj-d", {"train", "eval"}),
    ("model_args.example-unet.width=8", {"train", "eval"}),
    ("amp=bf16", {"train", "eval"}),
    ("loss.kind=l1", set()),  # the quick preset's loss for this model already
    ("data.num_workers=2", {"train"}),
    ("optim.epochs=9", set()),  # how many steps, not what one costs
    ("data.max_train_frames=16", set()),
])
def test_the_figures_are_keyed_by_what_changes_them(tiny: list[str], change: str, kinds: set[str]) -> None:
    base = build_config("quick", overrides=tiny)
    other = build_config("quick", overrides=[*tiny, change])
    assert {k for k in ("train", "eval") if timing_key(base, k) != timing_key(other, k)} == kinds
    for k in kinds:
        assert timing_file(timing_key(base, k)) != timing_file(timing_key(other, k))


def test_threads_and_the_machine_are_in_the_key(tiny: list[str]) -> None:
    cfg = build_config("quick", overrides=tiny)
    key = timing_key(cfg, "train")
    assert {"cpu", "gpu", "torch", "threads", "device", "precision"} <= set(key)
    threads = torch.get_num_threads()
    torch.set_num_threads(threads + 1)
    try:
        assert timing_key(cfg, "train")["threads"] == threads + 1 and timing_file(timing_key(cfg, "train")) != \
            timing_file(key)
    finally:
        torch.set_num_threads(threads)


def test_a_second_dry_run_measures_nothing(tiny: list[str], tiny_store: Path, tmp_path: Path, cache: Path) -> None:
    args = ["compare", "--dataset", str(tiny_store), "--preset", "quick", "--models", "example-unet",
            "--input-methods", "proj-d,ref-d", "--out", str(tmp_path / "plan"), "--dry-run", "--json",
            *[a for s in tiny for a in ("--set", s)]]
    first = CliRunner().invoke(main, args)
    assert first.exit_code == 0, first.output
    # two runs and the reference: training and evaluation each, said in the plan, not on stderr
    assert len(_files()) == 6 and "estimate" not in first.stderr, first.stderr
    assert [r["estimate_from"] for r in json.loads(first.stdout)["runs"]] == [["timed"]] * 2
    second = CliRunner().invoke(main, args)
    assert second.exit_code == 0 and "estimate" not in second.stderr, second.output
    runs = json.loads(second.stdout)["runs"]
    assert [r["estimate_from"] for r in runs] == [["kept"]] * 2
    table = CliRunner().invoke(main, [a for a in args if a != "--json"])  # the table says it, and the loss's one name
    assert table.exit_code == 0 and "estimate" not in table.stderr, table.output
    rows = [line for line in table.stdout.splitlines() if line.startswith("| example-unet ")]
    assert len(rows) == 2 and all(" | l1 (L_r) | " in r and r.endswith(" (kept) |") for r in rows), table.stdout
    assert "- kept: kept from an earlier plan or a run here" in table.stdout
    assert [r["estimated_s"] for r in runs] == [r["estimated_s"] for r in json.loads(first.stdout)["runs"]]
    assert all(math.isfinite(r["estimated_s"]) and r["estimated_s"] > 0 for r in runs)


def test_past_the_budget_a_figure_is_scaled_from_the_reference_and_not_kept(
        tiny: list[str], cache: Path, monkeypatch: pytest.MonkeyPatch, capfd: pytest.CaptureFixture) -> None:
    from msdpn_bench.estimate import figure, reference_config, timing
    from msdpn_bench.model_cost import executed, profile

    cfg = build_config("quick", overrides=[*tiny, "input_method=proj-d"])
    monkeypatch.setenv("MSDPN_ESTIMATE_BUDGET", "0")
    guess, source = figure(cfg, "train")
    assert source == "scaled" and capfd.readouterr().err == ""
    ref_cfg = reference_config(cfg)
    assert timing_file(timing_key(ref_cfg, "train")).exists()  # the reference, always timed
    ref = json.loads(timing_file(timing_key(ref_cfg, "train")).read_text())["seconds"]
    work = (executed("example-unet", (48, 64), "proj-d") * 4) / (executed("msdpn", (72, 96), "proj-d", {"stages": 1}) * 8)
    params = profile("example-unet", (48, 64), "proj-d").params / profile("msdpn", (72, 96), "proj-d", {"stages": 1}).params
    assert guess == pytest.approx({"step_s": ref["step_s"] * work, "save_s": ref["save_s"] * params})
    assert not timing_file(timing_key(cfg, "train")).exists()  # a guess is not a measurement
    assert figure(cfg, "train") == (guess, "scaled")  # still a guess, again
    monkeypatch.setenv("MSDPN_ESTIMATE_BUDGET", "1e9")
    measured, source = figure(cfg, "train")
    assert source == "timed" and timing(cfg, "train") == measured
    assert timing_file(timing_key(cfg, "train")).exists() and measured != guess
    monkeypatch.setenv("MSDPN_ESTIMATE_BUDGET", "soon")
    from msdpn_core.errors import MsdpnError

    with pytest.raises(MsdpnError, match="MSDPN_ESTIMATE_BUDGET='soon': expected seconds"):
        timing(build_config("quick", overrides=tiny), "eval")


def test_a_run_replaces_a_figure_timed_on_a_busy_machine(tiny: list[str], tiny_store: Path, tmp_path: Path,
                                                          cache: Path) -> None:
    """Three timed steps can catch the machine busy (seen: a figure 15x a run's), and would stand
    for good: the run that trains replaces its seconds per step by its own average."""
    args = ["compare", "--dataset", str(tiny_store), "--preset", "quick", "--models", "example-unet",
            "--input-methods", "proj-d", "--out", str(tmp_path / "out"), "--json",
            *[a for s in [*tiny, "optim.steps=20"] for a in ("--set", s)]]
    planned = CliRunner().invoke(main, [*args, "--dry-run"])
    assert planned.exit_code == 0, planned.output
    cfg = build_config("quick", overrides=[*tiny, "input_method=proj-d", "optim.steps=20"])
    path = timing_file(timing_key(cfg, "train"))
    saved = json.loads(path.read_text())
    assert saved["from"] == "timed steps"
    saved["seconds"]["step_s"] = 1000.0  # what a probe beside a busy job would have measured
    path.write_text(json.dumps(saved))

    trained = CliRunner().invoke(main, args)
    assert trained.exit_code == 0, trained.output
    learnt = json.loads(path.read_text())
    assert learnt["from"] == "a run of 20 steps" and 0 < learnt["seconds"]["step_s"] < 10
    assert learnt["seconds"]["save_s"] == saved["seconds"]["save_s"]  # a run's checkpoints are not timed apart
    again = CliRunner().invoke(main, [*args, "--dry-run", "--out", str(tmp_path / "fresh")])
    assert again.exit_code == 0 and "estimate" not in again.stderr, again.output
    assert json.loads(again.stdout)["runs"][0]["estimated_s"] < 1000


def test_a_short_run_or_an_unmeasured_figure_is_left_as_it_is(tiny: list[str], cache: Path) -> None:
    from msdpn_bench.estimate import RUN_STEPS, learn_from_run, timing

    cfg = build_config("quick", overrides=tiny)
    learn_from_run(cfg, 100, 5.0)
    assert not timing_file(timing_key(cfg, "train")).exists()  # nothing to correct: the next plan times it
    timing(cfg, "train")
    before = timing_file(timing_key(cfg, "train")).read_text()
    learn_from_run(cfg, RUN_STEPS - 1, 1e6)
    assert timing_file(timing_key(cfg, "train")).read_text() == before
