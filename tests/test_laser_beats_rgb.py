"""The embedded synthetic data carries what the laser sees: the README's main job in miniature.

Generates a small synthetic store, runs ``msdpn-bench compare`` with the quick preset (smaller
size, fewer frames, and the example plugin's small U-Net so that it takes seconds, not minutes),
and checks that the same model given the laser, as ``proj-d`` or as ``ref-d``, beats it on RGB
alone. If this fails, the synthetic data no longer carry what the laser sees.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from click.testing import CliRunner
from msdpn_bench.cli import main as bench
from msdpn_data.cli import main as data


@pytest.mark.slow
def test_a_model_given_the_laser_beats_rgb_alone(tmp_path: Path) -> None:
    store = tmp_path / "synthetic.h5"
    runner = CliRunner()
    made = runner.invoke(data, ["synth", "--out", str(store), "--frames", "192",
                                "--test-frames", "48", "--size", "96x128", "--seed", "7"])
    assert made.exit_code == 0, made.output
    out = tmp_path / "compare"
    ran = runner.invoke(bench, [
        "compare", "--dataset", str(store), "--preset", "quick", "--out", str(out),
        "--models", "example-unet", "--no-progress", "--set", "data.size=[48, 64]",
        "--set", "data.max_train_frames=192", "--set", "optim.epochs=8",
    ])
    assert ran.exit_code == 0, ran.output
    rows = {r["input"]: r["metrics"] for r in json.loads((out / "comparison.json").read_text())["rows"]}
    assert set(rows) == {"rgb", "proj-d", "ref-d"}
    for method in ("proj-d", "ref-d"):
        assert rows[method]["rmse"] < 0.95 * rows["rgb"]["rmse"], rows
        assert rows[method]["delta1"] > rows["rgb"]["delta1"], rows
