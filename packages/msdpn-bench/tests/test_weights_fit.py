"""Weights that do not fit the model built for them: every command that loads a state dict
(train --init-from, evaluate, export, predict --weights) says in one line how many keys are
missing, unexpected or of another shape, the first of each, and what the file says it is against
what was built."""

from __future__ import annotations

from pathlib import Path

import pytest
from click.testing import CliRunner
from msdpn_bench.checkpoint import CheckpointError, load_checkpoint, save_checkpoint, state_mismatch
from msdpn_bench.cli import main
from safetensors.torch import save_file

pytestmark = pytest.mark.usefixtures("one_thread")


def _sets(items: list[str]) -> list[str]:
    return [a for s in items for a in ("--set", s)]


@pytest.fixture(scope="module")
def reshaped(proj_d_checkpoint: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The checkpoint with its head's weight gone, one key it never had, and metadata that
    says width 8 (so the model rebuilt from it is narrower than its tensors)."""
    ckpt = load_checkpoint(proj_d_checkpoint)
    state = dict(ckpt.model_state)
    state.pop("head.weight")
    state["extra.weight"] = state["head.bias"].clone()
    meta = {k: v for k, v in ckpt.meta.items() if k not in ("format", "version")}
    meta["model_args"] = {"width": 8}
    meta["config"]["model_args"] = {"example-unet": {"width": 8}}
    return save_checkpoint(tmp_path_factory.mktemp("fit-bad") / "reshaped.safetensors", model_state=state, meta=meta)


def test_init_from_names_the_keys_and_both_descriptions(proj_d_checkpoint: Path, tiny: list[str], tiny_store: Path,
                                                        tmp_path: Path, one_line_error) -> None:
    args = ["train", "--dataset", str(tiny_store), "--preset", "quick", "--input-method", "proj-d",
            "--out", str(tmp_path / "ft"), "--init-from", str(proj_d_checkpoint), "--no-progress",
            *_sets(tiny + ["optim.epochs=1", "model_args.example-unet.width=8"])]
    res = CliRunner().invoke(main, args)
    one_line_error(res, f"{proj_d_checkpoint}: weights do not fit", "26 of another shape",
                   "enc0.0.weight: 16x4x3x3 given, 8x4x3x3 expected", ", ...",
                   "the file says model 'example-unet' (its defaults), input method 'proj-d'",
                   "built here: model 'example-unet' (width=8), input method 'proj-d'")
    assert "missing" not in res.stderr and "unexpected" not in res.stderr
    # --debug: the same message, and torch's full list of keys as its cause
    res = CliRunner().invoke(main, ["--debug", *args])
    assert isinstance(res.exception, CheckpointError) and "26 of another shape" in str(res.exception)
    assert "size mismatch for head.weight" in str(res.exception.__cause__)


def test_evaluate_and_export_count_missing_and_unexpected_keys(reshaped: Path, tiny_store: Path, tmp_path: Path,
                                                               one_line_error) -> None:
    runner = CliRunner()
    needles = (f"{reshaped}: weights do not fit", "1 missing (head.weight)", "1 unexpected (extra.weight)",
               "25 of another shape (enc0.0.weight: 16x4x3x3 given, 8x4x3x3 expected",
               "the file says model 'example-unet' (width=8), input method 'proj-d'",
               "built here: model 'example-unet' (width=8)")
    one_line_error(runner.invoke(main, ["evaluate", "--dataset", str(tiny_store), "--checkpoint", str(reshaped)]),
                   *needles)
    out = tmp_path / "model.pt"
    one_line_error(runner.invoke(main, ["export", "--checkpoint", str(reshaped), "--format", "torchscript",
                                        "--out", str(out)]), *needles)
    assert not out.exists()


def test_predict_weights_says_a_plain_state_dict_has_no_card(proj_d_checkpoint: Path, tiny_store: Path, tmp_path: Path,
                                                             one_line_error) -> None:
    plain = tmp_path / "plain.safetensors"
    save_file(load_checkpoint(proj_d_checkpoint).model_state, str(plain))
    res = CliRunner().invoke(main, ["predict", "--model", "example-unet", "--weights", str(plain), "--arg", "width=8",
                                    "--store", str(tiny_store), "--frame", "1", "--out", str(tmp_path / "o")])
    one_line_error(res, f"{plain}: weights do not fit", "26 of another shape",
                   "a plain state dict, with no metadata saying what it was made for",
                   "built here: model 'example-unet' (width=8), input method 'proj-d'")
    assert not (tmp_path / "o").exists()


def test_state_mismatch_counts_and_cuts_the_lists() -> None:
    import torch

    expected = {f"k{i}": torch.zeros(2) for i in range(6)}
    given = {"k0": torch.zeros(3), **{f"x{i}": torch.zeros(1) for i in range(5)}}
    assert state_mismatch(expected, given) == [
        "5 missing (k1, k2, k3, ...)", "5 unexpected (x0, x1, x2, ...)", "1 of another shape (k0: 3 given, 2 expected)"]
    assert state_mismatch(expected, dict(expected)) == []
