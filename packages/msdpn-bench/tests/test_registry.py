"""The experiment registry: the built-in experiments by protocol, and a new experiment added in
one module (docs/architecture.md's worked example, run as it is written there)."""

from __future__ import annotations

import importlib.util
import json
import re
from collections.abc import Iterator
from pathlib import Path
from types import ModuleType

import pytest
from click.testing import CliRunner
from msdpn_bench.cli import main
from msdpn_bench.experiments import registry

DOC = Path(__file__).resolve().parents[3] / "docs" / "architecture.md"
TINY = ("data.size=[32, 48]", "optim.batch_size=4", "optim.epochs=1", "data.num_workers=0")


def test_the_built_in_experiments_and_their_protocols() -> None:
    assert [e.name for e in registry.experiments("indoor")] == ["compare", "loss", "csfa", "dropout", "resolution"]
    assert [e.name for e in registry.experiments("kitti")] == ["compare"]
    assert [e.name for e in registry.experiments("nclt")] == ["compare", "dates"]
    with pytest.raises(registry.ExperimentError, match="registered twice"):
        registry.register(registry.get("csfa"))
    with pytest.raises(registry.ExperimentError, match="unknown experiment 'table-v'.*csfa"):
        registry.get("table-v")


@pytest.fixture()
def worked_example(tmp_path: Path) -> Iterator[ModuleType]:
    """docs/architecture.md's example experiment, imported from a file of its own."""
    text = DOC.read_text()
    block = re.search(r"<!-- worked-example: experiment -->\n```python\n(.*?)```", text, flags=re.S)
    assert block, "docs/architecture.md lost its worked example"
    path = tmp_path / "data_size.py"
    path.write_text(block.group(1))
    spec = importlib.util.spec_from_file_location("data_size", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    yield module
    registry.unregister("data-size")


def test_an_experiment_in_one_module_is_planned_by_reproduce(worked_example: ModuleType, tiny_store: Path,
                                                             tmp_path: Path) -> None:
    assert registry.get("data-size").label == "Training frames"
    res = CliRunner().invoke(main, ["reproduce", "--dataset", str(tiny_store), "--preset", "quick", "--out",
                                    str(tmp_path / "rep"), "--dry-run", "--json",
                                    *[a for s in TINY for a in ("--set", s)]])
    assert res.exit_code == 0, res.output
    runs = json.loads(res.stdout)["runs"]
    mine = [r for r in runs if r["experiment"] == "Training frames"]
    # "as configured" is Table III's msdpn ref-d run, listed there; "a quarter" is a run of its own
    assert [r["run"] for r in mine] == ["a quarter"] and mine[0]["frames"] == 4
    assert [r["experiment"] for r in runs][-1] == "Training frames"
