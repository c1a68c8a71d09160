"""The msdpn-bench commands through click: outputs, and one-line errors for bad input."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
from click.testing import CliRunner
from msdpn_bench.checkpoint import CheckpointError
from msdpn_bench.cli import main
from msdpn_data.testing.stores import make_store
from safetensors.torch import save_file


def _sets(items: list[str]) -> list[str]:
    return [a for s in items for a in ("--set", s)]


def test_profile_json_and_paper_table() -> None:
    runner = CliRunner()
    res = runner.invoke(main, ["profile", "--model", "example-unet", "--size", "48x64", "--json"])
    assert res.exit_code == 0, res.output
    records = json.loads(res.stdout)
    assert len(records) == 1 and set(records[0]) == {"model", "params", "macs", "input_size"}
    assert records[0]["model"] == "example-unet" and records[0]["input_size"] == [48, 64]
    assert records[0]["params"] > 0 and records[0]["macs"] > 0
    res = runner.invoke(main, ["profile", "--model", "msdpn,ma-karaman"])
    assert res.exit_code == 0, res.output
    rows = {line.split("|")[1].strip(): line for line in res.stdout.splitlines()[2:]}
    assert "47.4M" in rows["msdpn"] and "30.0G" in rows["msdpn"]
    assert "63.6M" in rows["ma-karaman"] and "42.8G" in rows["ma-karaman"]


def test_profile_bad_input(one_line_error) -> None:
    runner = CliRunner()
    one_line_error(runner.invoke(main, ["profile", "--model", "nope"]), "unknown model", "msdpn")
    res = runner.invoke(main, ["profile", "--size", "228by304"])
    assert res.exit_code == 2 and "HxW" in res.output


def test_train_evaluate_and_their_errors(tiny: list[str], tiny_store: Path, tmp_path: Path, one_line_error) -> None:
    runner = CliRunner()
    out = tmp_path / "run"
    base = ["train", "--dataset", str(tiny_store), "--preset", "quick", "--input-method", "proj-d",
            "--out", str(out), "--no-progress", *_sets(tiny + ["optim.epochs=1"])]
    res = runner.invoke(main, base)
    assert res.exit_code == 0, res.output
    ckpt = out / "last.safetensors"
    one_line_error(runner.invoke(main, base), "already holds a run", "--resume")
    one_line_error(runner.invoke(main, base[:-2] + ["--set", "optim.lrr=1"]), "optim.lrr")
    one_line_error(runner.invoke(main, ["train", "--dataset", str(tiny_store), "--model", "nope",
                                         "--out", str(tmp_path / "x")]), "unknown model 'nope'")
    other = ["train", "--dataset", str(tiny_store), "--preset", "quick", "--input-method", "ref-d",
             "--out", str(tmp_path / "ft"), "--init-from", str(ckpt), *_sets(tiny)]
    one_line_error(runner.invoke(main, other), "made for model 'example-unet' with input method 'proj-d'")
    # --debug shows the traceback instead: the exception reaches the caller
    res = runner.invoke(main, ["--debug", *other])
    assert isinstance(res.exception, CheckpointError)

    res = runner.invoke(main, ["evaluate", "--dataset", str(tiny_store), "--checkpoint", str(ckpt), "--json"])
    assert res.exit_code == 0, res.output
    data = json.loads(res.stdout)
    assert data["rmse_units"] == "m" and data["overall"]["rmse_units"] == "m"
    assert data["overall"]["pixels"] == 8 * 48 * 64 and data["overall"]["mode"] == "pixels"
    assert sorted(data["by_sequence"]) == ["seq-0", "seq-1"]
    res = runner.invoke(main, ["evaluate", "--dataset", str(tiny_store), "--checkpoint", str(ckpt), "--per-image"])
    assert res.exit_code == 0 and "images mode, RMSE in m" in res.stdout and "seq-1" in res.stdout
    res = runner.invoke(main, ["evaluate", "--dataset", str(tiny_store), "--checkpoint", str(ckpt), "--json",
                               "--metrics", "bands,edges"])
    assert res.exit_code == 0, res.output
    overall = json.loads(res.stdout)["overall"]
    assert list(overall["bands"]) == ["far_above", "near_above", "line", "near_below", "far_below"]
    assert sum(b["pixels"] for b in overall["bands"].values()) == overall["pixels"]  # every frame has a laser row
    assert set(overall["edges"]) == {"eps_acc", "eps_comp", "units", "images"}
    assert "bands" not in data["overall"] and "edges" not in data["overall"]  # opt-in only
    res = runner.invoke(main, ["evaluate", "--dataset", str(tiny_store), "--checkpoint", str(ckpt),
                               "--metrics", "bands,edges"])
    assert res.exit_code == 0 and "near_below" in res.stdout and "eps_acc" in res.stdout
    one_line_error(runner.invoke(main, ["evaluate", "--dataset", str(tiny_store), "--checkpoint", str(ckpt),
                                        "--metrics", "bands,corners"]), "unknown metrics corners", "bands, edges")

    foreign = tmp_path / "weights.safetensors"
    save_file({"w": torch.zeros(1)}, str(foreign))
    one_line_error(runner.invoke(main, ["evaluate", "--dataset", str(tiny_store), "--checkpoint", str(foreign)]),
                    "not an msdpn checkpoint")
    one_line_error(runner.invoke(main, ["evaluate", "--dataset", str(tiny_store), "--checkpoint",
                                         str(tmp_path / "none.safetensors")]), "no such checkpoint")


def test_compare_writes_four_tables_and_reuses_runs(tiny: list[str], tiny_store: Path, tmp_path: Path, one_line_error) -> None:
    runner = CliRunner()
    args = ["compare", "--dataset", str(tiny_store), "--preset", "quick", "--models", "example-unet",
            "--input-methods", "rgb,ref-d", "--out", str(tmp_path / "cmp"), "--no-progress",
            *_sets(tiny + ["optim.epochs=1"])]
    res = runner.invoke(main, args)
    assert res.exit_code == 0, res.output
    assert "| RGB | example-unet |" in res.stdout and "| RGB+ref-d | example-unet |" in res.stdout
    assert "RMSE [m]" in res.stdout and "**" in res.stdout
    for name in ("comparison.md", "comparison.csv", "comparison.tex", "comparison.json"):
        assert (tmp_path / "cmp" / name).is_file()
    rows = json.loads((tmp_path / "cmp" / "comparison.json").read_text())["rows"]
    assert [r["input"] for r in rows] == ["rgb", "ref-d"]
    again = runner.invoke(main, args)
    assert again.exit_code == 0 and again.stderr.count("reusing") == 2
    assert again.stdout == res.stdout
    turbo = (tmp_path / "cmp" / "comparison.png").read_bytes()
    # the opt-in metrics as columns, on the runs reused; the paper's jet in the picture
    extra = runner.invoke(main, [*args, "--metrics", "bands,edges", "--colour-map", "jet"])
    assert extra.exit_code == 0, extra.output
    header = extra.stdout.splitlines()[2]
    for name in ("RMSE far above [m]", "RMSE line [m]", "RMSE far below [m]", "ε_acc [px]", "ε_comp [px]"):
        assert f"| {name} |" in header, name
    assert (tmp_path / "cmp" / "comparison.png").read_bytes() != turbo
    one_line_error(runner.invoke(main, args[:-2] + ["--input-methods", "lidar"]), "lidar")


@pytest.mark.parametrize("name", ["example-unet"])
def test_compare_refuses_unknown_models(name: str, tiny_store: Path, tmp_path: Path, one_line_error) -> None:
    res = CliRunner().invoke(main, ["compare", "--dataset", str(tiny_store), "--models", f"{name},nope",
                                    "--out", str(tmp_path)])
    one_line_error(res, "unknown model 'nope'")


def test_unknown_dataset_and_missing_store_say_what_to_do(tmp_path: Path, one_line_error) -> None:
    runner = CliRunner()
    res = runner.invoke(main, ["train", "--dataset", "kity", "--out", str(tmp_path / "r")])
    one_line_error(res, "kity", "known:", "synthetic", "kitti", "msdpn-data convert kitti")
    res = runner.invoke(main, ["train", "--dataset", "nclt", "--out", str(tmp_path / "r")],
                        env={"MSDPN_DATA_ROOT": str(tmp_path / "root")})
    one_line_error(res, str(tmp_path / "root" / "nclt.h5"), "create it with: msdpn-data convert nclt")


def test_a_folder_named_like_a_dataset_does_not_shadow_it(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                         one_line_error) -> None:
    """``--dataset kitti`` beside a folder ``./kitti`` of raw data is the converted store; beside a
    store ``./kitti`` it is refused, naming both; ``./kitti`` is the path."""
    root = tmp_path / "root"
    make_store(root / "kitti.h5", frames=4, sequences=2)
    work = tmp_path / "work"
    (work / "kitti" / "2011_09_26").mkdir(parents=True)  # the raw data, say
    monkeypatch.chdir(work)
    runner = CliRunner(env={"MSDPN_DATA_ROOT": str(root)})
    plan = runner.invoke(main, ["compare", "--dataset", "kitti", "--preset", "quick", "--dry-run", "--json"])
    assert plan.exit_code == 0, plan.output
    runs = json.loads(plan.stdout)["runs"]  # planned on the converted store: its 4 training frames
    assert runs and all(r["frames"] == 4 and r["folder"].startswith("results/kitti-quick/") for r in runs)
    one_line_error(runner.invoke(main, ["compare", "--dataset", "./kitti", "--dry-run"]),
                   "kitti: cannot be read as a zarr v3 store")
    (work / "kitti" / "zarr.json").write_text("{}")  # now it looks like a store of its own
    one_line_error(runner.invoke(main, ["compare", "--dataset", "kitti", "--dry-run"]),
                   "kitti: both the store ./kitti here and the dataset kitti", str(root / "kitti.h5"),
                   "write ./kitti")
