"""Presets, TOML/YAML files and --set overrides."""

from __future__ import annotations

from pathlib import Path

import pytest
from msdpn_bench.config import ConfigError, RunConfig, build_config


def test_paper_preset_is_the_papers_training() -> None:
    cfg = build_config("paper")
    o = cfg["optim"]
    assert (o["lr"], o["betas"], o["weight_decay"], o["lr_decay"]) == (1e-4, [0.9, 0.999], 1e-4, 0.98)
    assert (o["batch_size"], o["epochs"]) == (20, 30)
    assert cfg.size == (228, 304) and cfg["model"] == "msdpn" and cfg.model_args == {}


def test_file_then_overrides(tmp_path: Path) -> None:
    toml = tmp_path / "run.toml"
    toml.write_text('input_method = "proj-d"\n[optim]\nlr = 3e-4\n[model_args.msdpn]\nstages = 4\n')
    cfg = build_config("quick", toml, ["optim.epochs=2", "data.size=[48, 64]"])
    assert cfg["input_method"] == "proj-d" and cfg["optim"]["lr"] == 3e-4
    assert cfg["optim"]["epochs"] == 2 and cfg.size == (48, 64)
    assert cfg.model_args == {"stages": 4}
    yml = tmp_path / "run.yaml"
    yml.write_text("optim:\n  batch_size: 4\n")
    assert build_config("paper", yml)["optim"]["batch_size"] == 4


def test_bad_keys_and_values_are_named(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="optim.lrr"):
        build_config("paper", overrides=["optim.lrr=1"])
    with pytest.raises(ConfigError, match="unknown preset"):
        build_config("huge")
    with pytest.raises(ConfigError, match="optim.batch_size"):
        build_config("paper", overrides=["optim.batch_size=0"])
    bad = tmp_path / "bad.toml"
    bad.write_text("[optim\n")
    with pytest.raises(ConfigError, match="bad.toml"):
        build_config("paper", bad)
    with pytest.raises(ConfigError, match="key=value"):
        build_config("paper", overrides=["optim.lr"])
    with pytest.raises(ConfigError, match="data.dropout_bridge"):
        build_config("paper", overrides=["data.dropout_bridge=maybe"])


def test_dropout_settings_reach_the_views() -> None:
    from msdpn_bench.data import dropout_config

    assert dropout_config(build_config("paper")).bridge is True
    cfg = build_config("paper", overrides=["data.dropout_bridge=false", "data.keep_ratio=0.5"])
    d = dropout_config(cfg)
    assert (d.bridge, d.keep_ratio, d.mode) == (False, 0.5, "random")


def test_key_changes_with_training_settings_only() -> None:
    cfg = build_config("quick")
    ident = {"name": "synthetic", "frames": 8}
    run = cfg.for_run("msdpn", "rgb")
    assert run.model_args == {"stages": 1}
    same = build_config("quick", overrides=["eval.batch_size=2", "compare.models=[liao]"])
    assert same.for_run("msdpn", "rgb").key(ident) == run.key(ident)
    assert cfg.for_run("msdpn", "ref-d").key(ident) != run.key(ident)
    assert run.key({"name": "synthetic", "frames": 9}) != run.key(ident)
    assert RunConfig.from_json(run.to_json(), "quick").key(ident) == run.key(ident)
