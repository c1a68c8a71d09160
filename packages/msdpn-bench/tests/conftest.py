"""Shared fixtures: tiny real stores written with msdpn_data.testing.stores.make_store."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
import torch
from click.testing import CliRunner, Result
from msdpn_data.testing.stores import make_store

#: A run small enough for a test: the example plugin's U-Net at 48x64, 2 steps per epoch.
TINY = ("model=example-unet", "data.size=[48, 64]", "optim.batch_size=4", "data.num_workers=0",
        "data.augment=true", "optim.lr=1e-3")


@pytest.fixture(scope="session")
def tiny() -> list[str]:
    """``--set`` overrides of a tiny run (the quick preset with the example U-Net at 48x64)."""
    return list(TINY)


@pytest.fixture(scope="session")
def tiny_store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """16 frames (8 train, 8 test) of 48x64 in two sequences."""
    return make_store(tmp_path_factory.mktemp("store") / "tiny.h5", frames=8, sequences=2,
                      size=(48, 64))


def _train_tiny(method: str, tiny: list[str], store: Path, factory: pytest.TempPathFactory) -> Path:
    """``last.safetensors`` of the tiny run with ``method``, one epoch on ``store``."""
    from msdpn_bench.cli import main

    out = factory.mktemp(f"{method}-run")
    sets = [a for s in [*tiny, "optim.epochs=1"] for a in ("--set", s)]
    res = CliRunner().invoke(main, ["train", "--dataset", str(store), "--preset", "quick", "--input-method",
                                    method, "--out", str(out), "--no-progress", *sets])
    assert res.exit_code == 0, res.output
    return out / "last.safetensors"


@pytest.fixture(scope="session")
def proj_d_checkpoint(tiny: list[str], tiny_store: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The tiny run (the example U-Net at its default width) with proj-d."""
    return _train_tiny("proj-d", tiny, tiny_store, tmp_path_factory)


@pytest.fixture(scope="session")
def checkpoint(tiny: list[str], tiny_store: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The tiny run with ref-d (BatchNorm statistics and weights that are not the initial ones):
    what predict and export are tested with."""
    return _train_tiny("ref-d", tiny, tiny_store, tmp_path_factory)


@pytest.fixture(scope="session")
def int8_export(checkpoint: Path, tiny_store: Path, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    """``(file, stdout)`` of ``export --quantize int8`` of :func:`checkpoint`, calibrated on 4
    training frames of the tiny store."""
    from msdpn_bench.cli import main

    out = tmp_path_factory.mktemp("int8") / "model.int8.onnx"
    res = CliRunner().invoke(main, ["export", "--checkpoint", str(checkpoint), "--format", "onnx", "--quantize", "int8",
                                    "--calibrate", str(tiny_store), "--calibrate-frames", "4", "--out", str(out)])
    assert res.exit_code == 0, res.output
    return out, res.stdout


@pytest.fixture(scope="module")
def one_thread() -> Iterator[None]:
    """torch on one thread for a module: two cores shared with other jobs, and OpenMP spinning
    against them costs more than the second thread gains."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def _one_line_error(result: Result, *needles: str) -> None:
    assert result.exit_code == 1, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr
    assert "Traceback" not in result.output
    for needle in needles:
        assert needle in lines[0], lines[0]


@pytest.fixture(scope="session")
def one_line_error() -> Callable[..., None]:
    """``one_line_error(result, *needles)``: the command failed with exit code 1 and one line
    ``error: ...`` on stderr holding every needle, and no traceback."""
    return _one_line_error


from msdpn_test_helpers.disk import small_disk  # noqa: E402, F401 - the fixture, for every test here
