"""Sizes on the command line: HxW everywhere, a size the model's card refuses is refused before
any work, and predict --size refuses to stretch a frame unless --stretch says so."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import msdpn_models
import pytest
from click.testing import CliRunner
from msdpn_bench.cli import main
from msdpn_example_plugin.model import ExampleUNet
from msdpn_models import InputSizes, ModelCard, hookimpl
from msdpn_models.registry import PluginSource, default_registry

pytestmark = pytest.mark.usefixtures("one_thread")

SIZED = ModelCard(name="sized-unet", paper="test", summary="the example U-Net behind a card that wants multiples of 8",
                  defaults={"input_method": "proj-d", "width": 4, "depth_scale": 10.0},
                  input_sizes=InputSizes(multiple=8, minimum=(16, 16)))


class _Plugin:
    @hookimpl
    def msdpn_register_models(self, registry) -> None:  # noqa: ANN001
        registry.add("sized-unet", ExampleUNet, SIZED)


@pytest.fixture
def sized_model() -> Iterator[str]:
    """``sized-unet`` in the shared registry for one test; the registry is reloaded after."""
    default_registry().register_plugin(_Plugin(), PluginSource("sized = tests", "msdpn-bench-tests", "0"))
    yield "sized-unet"
    msdpn_models.reload_plugins()


def _sets(items: list[str]) -> list[str]:
    return [a for s in items for a in ("--set", s)]


def test_a_size_the_card_refuses_is_refused_before_any_work(sized_model: str, tiny: list[str], tiny_store: Path,
                                                             tmp_path: Path, one_line_error) -> None:
    runner = CliRunner()
    one_line_error(runner.invoke(main, ["profile", "--model", sized_model, "--size", "45x64"]),
                   "input size 45x64: model 'sized-unet' does not take it (height 45 is not a multiple of 8)",
                   "it takes multiples of 8, at least 16x16 (HxW), e.g. 48x64")
    res = runner.invoke(main, ["profile", "--model", sized_model, "--size", "48x64", "--json"])
    assert res.exit_code == 0, res.output
    out = tmp_path / "run"
    res = runner.invoke(main, ["train", "--dataset", str(tiny_store), "--preset", "quick", "--out", str(out),
                               "--no-progress", *_sets([*tiny, f"model={sized_model}", "data.size=[8, 64]"])])
    one_line_error(res, "data.size 8x64: model 'sized-unet' does not take it (height 8 is below the minimum 16)",
                   "e.g. 16x64")
    assert not out.exists()


def test_predict_size_keeps_the_frames_aspect_unless_stretch(proj_d_checkpoint: Path, tiny_store: Path, tmp_path: Path,
                                                              one_line_error) -> None:
    runner = CliRunner()
    args = ["predict", "--checkpoint", str(proj_d_checkpoint), "--store", str(tiny_store), "--frame", "1"]
    res = runner.invoke(main, [*args, "--size", "32x32", "--out", str(tmp_path / "a")])
    one_line_error(res, "--size 32x32 (HxW) stretches the frame's 48x64 image", "x scaled by 0.5, y by 0.667",
                   "such as 24x32, or --stretch")
    assert not (tmp_path / "a").exists()
    res = runner.invoke(main, [*args, "--size", "32x32", "--stretch", "--out", str(tmp_path / "b")])
    assert res.exit_code == 0 and "depth 48x64 (the camera's size; the model ran at 32x32)" in res.output, res.output
    res = runner.invoke(main, [*args, "--size", "24x32", "--out", str(tmp_path / "c")])
    assert res.exit_code == 0 and "depth 48x64 (the camera's size; the model ran at 24x32)" in res.output, res.output
