"""Presets, TOML/YAML files and --set overrides."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from msdpn_bench.config import ConfigError, RunConfig, build_config


def test_paper_preset_is_the_papers_training() -> None:
    cfg = build_config("paper")
    o = cfg.optim
    assert (o.lr, o.betas, o.weight_decay, o.lr_decay) == (1e-4, (0.9, 0.999), 1e-4, 0.98)
    assert (o.batch_size, o.epochs) == (20, 30)
    assert cfg.size == (228, 304) and cfg.model == "msdpn" and cfg.builder_args == {}


def test_file_then_overrides(tmp_path: Path) -> None:
    toml = tmp_path / "run.toml"
    toml.write_text('input_method = "proj-d"\n[optim]\nlr = 3e-4\n[model_args.msdpn]\nstages = 4\n')
    cfg = build_config("quick", toml, ["optim.epochs=2", "data.size=[48, 64]"])
    assert cfg.input_method == "proj-d" and cfg.optim.lr == 3e-4
    assert cfg.optim.epochs == 2 and cfg.size == (48, 64)
    assert cfg.builder_args == {"stages": 4}
    yml = tmp_path / "run.yaml"
    yml.write_text("optim:\n  batch_size: 4\n")
    assert build_config("paper", yml).optim.batch_size == 4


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
    from msdpn_bench.run_views import dropout_config

    assert dropout_config(build_config("paper")).bridge is True
    cfg = build_config("paper", overrides=["data.dropout_bridge=false", "data.keep_ratio=0.5"])
    d = dropout_config(cfg)
    assert (d.bridge, d.keep_ratio, d.mode) == (False, 0.5, "random")


def test_the_run_renders_with_one_spec(tmp_path: Path) -> None:
    import dataclasses
    from types import SimpleNamespace

    import torch
    from msdpn_bench.predict.predictor import Predictor
    from msdpn_bench.run_views import dropout_config, render_spec, view
    from msdpn_data.handle import DatasetHandle
    from msdpn_data.render import DropoutConfig
    from msdpn_data.testing.stores import make_store, rig
    from msdpn_data.views import AugmentConfig

    cfg = build_config("paper", overrides=["input_method=proj-d", "data.size=[24, 32]", "data.crop=centre",
                                           "data.keep_ratio=0.5", "seed=4"])
    train, test = render_spec(cfg, train=True), render_spec(cfg, train=False)
    assert (train.input_method, train.size, train.crop, train.seed) == ("proj-d", (24, 32), "centre", 4)
    assert train.dropout == test.dropout == dropout_config(cfg) and train.dropout.keep_ratio == 0.5
    assert train.augment == AugmentConfig() and test.augment is None
    assert render_spec(build_config("quick"), train=True).augment is None  # quick does not augment
    assert render_spec(cfg, train=False, dropout=DropoutConfig(keep_ratio=0.2)).dropout.keep_ratio == 0.2
    handle = DatasetHandle(make_store(tmp_path / "s.h5", frames=4))
    assert view(cfg, handle, "train", train=True).spec == train
    assert view(cfg, handle, "test", train=False).spec == test
    handle.close()
    # predicting renders as the run evaluates, with every beam of the robot's scan kept
    camera, laser_to_camera = rig((48, 64))
    renderer = Predictor(torch.nn.Identity(), cfg, "x").renderer(
        SimpleNamespace(camera=camera, laser_to_camera=laser_to_camera, gravity=(0.0, 0.0, -1.0)), "rig.yaml")
    assert renderer.spec == dataclasses.replace(test, dropout=DropoutConfig(seed=4))


def test_key_changes_with_training_settings_only() -> None:
    cfg = build_config("quick")
    ident = {"name": "synthetic", "frames": 8}
    run = cfg.for_run("msdpn", "rgb")
    assert run.builder_args == {"stages": 1}
    same = build_config("quick", overrides=["eval.batch_size=2", "compare.models=[liao]"])
    assert same.for_run("msdpn", "rgb").key(ident) == run.key(ident)
    assert cfg.for_run("msdpn", "ref-d").key(ident) != run.key(ident)
    assert run.key({"name": "synthetic", "frames": 9}) != run.key(ident)
    assert RunConfig.from_json(run.to_json(), "quick").key(ident) == run.key(ident)


def test_set_replaces_a_whole_value_and_files_merge(tmp_path: Path) -> None:
    # a table given with --set replaces the key's value, it is not merged into the preset's
    assert build_config("quick").builder_args == {"stages": 1}
    assert build_config("quick", overrides=["model_args={}"]).builder_args == {}
    assert build_config("quick", overrides=["model_args.msdpn={}"]).builder_args == {}
    assert build_config("quick", overrides=["model_args.msdpn.csfa=none"]).builder_args == {"stages": 1, "csfa": "none"}
    # a section given as a table: the keys left out take the paper's values, not the preset's
    optim = build_config("quick", overrides=["optim={lr: 0.5}"]).optim
    assert (optim.lr, optim.epochs, optim.batch_size) == (0.5, 30, 20)
    with pytest.raises(ConfigError, match="optim is a section"):
        build_config("quick", overrides=["optim=3"])
    # a config file's tables merge key by key
    toml = tmp_path / "run.toml"
    toml.write_text("[model_args.msdpn]\ncsfa = 'none'\n[optim]\nlr = 0.5\n")
    cfg = build_config("quick", toml)
    assert cfg.builder_args == {"stages": 1, "csfa": "none"} and (cfg.optim.lr, cfg.optim.epochs) == (0.5, 3)
    # the loss as a string, as earlier releases wrote it, is the loss section's kind
    assert build_config("quick", overrides=["loss=liao"]).loss.kind == "liao"


def test_the_loss_is_resolved_for_each_run_and_hashed() -> None:
    # "auto" is each model's own loss, resolved when a run's configuration is built
    base = build_config("quick")
    assert base.loss.kind == "auto"
    assert build_config("quick").for_run("liao", "ref-d").loss_kind == "liao"
    assert base.for_run("msdpn", "ref-d").loss_kind == "l1"
    ident = {"dataset": "synthetic", "frames": 10}
    # the key hashes the resolved loss: an explicit L_r and "auto" are one run of msdpn
    explicit = build_config("quick", overrides=["loss.kind=l1"]).for_run("msdpn", "ref-d")
    assert explicit.key(ident) == base.for_run("msdpn", "ref-d").key(ident)
    assert base.for_run("liao", "ref-d").key(ident) != build_config(
        "quick", overrides=["loss.kind=l1"]).for_run("liao", "ref-d").key(ident)
    # an unresolved configuration has no key
    with pytest.raises(ConfigError, match="not resolved"):
        base.key(ident)
    # a checkpoint's configuration carries the resolved loss: no registry needed to read it back
    assert json.loads(base.for_run("liao", "ref-d").to_json())["loss"]["kind"] == "liao"


def test_the_schedule_is_checked_and_keys_from_before_it_stay() -> None:
    # the probe of issue 35 (Table II's 2-conv, seed 1) as the release before optim.schedule keyed
    # it, on the synthetic set: its cached run is found again
    synthetic = {"dataset": "synthetic", "frames": 2200, "splits": ["test", "train"], "content": "1e585c74de2893fb",
                 "min_valid_beams": 0, "flags": "2b63efc11f049529"}
    probe = build_config("quick", overrides=["seed=1", "data.max_train_frames=2000", "optim.epochs=4",
                                             "model_args.msdpn={}"]).for_run("msdpn", "ref-d")
    assert probe.key(synthetic) == "e63475bb925c8247"
    assert "schedule" not in probe.training_identity()["optim"]
    wsd = build_config("quick", overrides=["optim.schedule=wsd", "optim.steps=96"]).for_run("msdpn", "ref-d")
    ident = wsd.training_identity()["optim"]
    assert (ident["schedule"], ident["warmup_steps"], ident["cooldown"], ident["steps"]) == ("wsd", 50, 0.2, 96)
    assert "lr_decay" not in ident and "epochs" not in ident
    longer = build_config("quick", overrides=["optim.schedule=wsd", "optim.steps=192"]).for_run("msdpn", "ref-d")
    assert longer.key(synthetic) != wsd.key(synthetic)  # its cooldown comes later: another run
    # the stable phase alone (no cooldown) does not depend on its length: a longer one resumes it
    stable = [build_config("quick", overrides=["optim.schedule=wsd", "optim.cooldown=0", f"optim.steps={n}"]).for_run(
        "msdpn", "ref-d") for n in (96, 192)]
    assert stable[0].key(synthetic) == stable[1].key(synthetic) != wsd.key(synthetic)
    assert "steps" not in stable[0].training_identity()["optim"]
    for bad, key in (("optim.schedule=cosine", "optim.schedule"), ("optim.cooldown=1", "optim.cooldown"),
                     ("optim.warmup_steps=-1", "optim.warmup_steps")):
        with pytest.raises(ConfigError, match=key):
            build_config("quick", overrides=[bad])


def test_lines_reach_the_views_and_the_key() -> None:
    from msdpn_bench.run_views import render_spec

    ident = {"dataset": "kitti-dc", "frames": 9}
    plain = build_config("quick").for_run("msdpn", "proj-d")
    assert "lines" not in plain.training_identity()["data"]  # the 2D scan: keys as before lines existed
    assert render_spec(plain, train=False).lines is None
    four = build_config("quick", overrides=["data.lines=4"]).for_run("msdpn", "proj-d")
    assert (four.training_identity()["data"]["lines"], four.training_identity()["data"]["line_protocol"]) == (4, None)
    ognidc = build_config("quick", overrides=["data.lines=4", "data.line_protocol=ognidc"]).for_run("msdpn", "proj-d")
    assert len({plain.key(ident), four.key(ident), ognidc.key(ident)}) == 3
    spec = render_spec(ognidc, train=True)
    assert (spec.lines, spec.line_protocol) == (4, "ognidc")
    spec = render_spec(plain, train=False, lines=16, line_protocol="rings")  # the lines sweep's evaluation
    assert (spec.lines, spec.line_protocol) == (16, "rings")
    assert RunConfig.from_json(ognidc.to_json(), "quick").key(ident) == ognidc.key(ident)
    for bad, needle in (("data.line_protocol=rings", "set data.lines too"), ("data.lines=0", "data.lines"),
                        ("data.line_protocol=every", "data.line_protocol")):
        with pytest.raises(ConfigError, match=needle):
            build_config("quick", overrides=[*(["data.lines=4"] if "every" in bad else []), bad])
