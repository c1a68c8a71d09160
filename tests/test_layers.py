"""The layers: msdpn_core <- msdpn_data, msdpn_models <- msdpn_bench <- msdpn_ros. No module
imports a higher layer (nor msdpn_models msdpn_data), and no runtime module imports a test
helper: a ``testing`` package or module, or the repository's own ``msdpn_test_helpers``.

Every import counts, lazy ones and those under ``TYPE_CHECKING`` too (read with ``ast``).
"""

from __future__ import annotations

from pathlib import Path

from msdpn_test_helpers.modules import edges, modules

ROOT = Path(__file__).resolve().parents[1]
SOURCES = sorted(ROOT.glob("packages/*/src"))
HELPERS = ROOT / "tests" / "helpers" / "src"

#: What each package may import of ours, besides itself (docs/architecture.md).
MAY_IMPORT = {
    "msdpn_core": set(),
    "msdpn_data": {"msdpn_core"},
    "msdpn_models": {"msdpn_core"},
    "msdpn_bench": {"msdpn_core", "msdpn_data", "msdpn_models"},
    "msdpn_ros": {"msdpn_core", "msdpn_data", "msdpn_models", "msdpn_bench"},
}


def is_test_helper(name: str) -> bool:
    """A test helper: inside a ``testing`` package (or the module ``testing``), or the repository's
    own helpers."""
    parts = name.split(".")
    return "testing" in parts or parts[0] == "msdpn_test_helpers"


def layer_breaks(sources: list[Path]) -> list[str]:
    """``a -> b`` for each module ``a`` that imports a module ``b`` of a package it may not."""
    graph = edges(modules(sources))
    return sorted(f"{a} -> {b}" for a, targets in graph.items() for b in targets
                  if b.split(".")[0] != a.split(".")[0] and b.split(".")[0] not in MAY_IMPORT[a.split(".")[0]])


def helper_imports(sources: list[Path]) -> list[str]:
    """``a -> b`` for each runtime module ``a`` (not a test helper) that imports a test helper."""
    graph = edges(modules(sources))
    return sorted(f"{a} -> {b}" for a, targets in graph.items() if not is_test_helper(a)
                  for b in targets if is_test_helper(b))


def test_the_packages_are_the_layers() -> None:
    assert {p.parent.name for src in SOURCES for p in src.glob("*/__init__.py")} == set(MAY_IMPORT)


def test_no_module_imports_a_higher_layer() -> None:
    assert layer_breaks(SOURCES) == []


def test_no_runtime_module_imports_a_test_helper() -> None:
    assert helper_imports([*SOURCES, HELPERS]) == []


def test_the_checks_see_every_kind_of_import(tmp_path: Path) -> None:
    # the checks themselves, on a tree that breaks each rule once, lazily or for type checkers
    def write(path: str, text: str) -> None:
        (tmp_path / path).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / path).write_text(text)

    write("core/msdpn_core/__init__.py", "")
    write("core/msdpn_core/geometry.py", "def f():\n    from msdpn_data import store\n")
    write("data/msdpn_data/__init__.py", "")
    write("data/msdpn_data/store.py", "from msdpn_core import geometry\n")
    write("data/msdpn_data/testing/__init__.py", "from msdpn_data.store import *\n")
    write("models/msdpn_models/__init__.py",
          "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from msdpn_data.store import x\n")
    write("bench/msdpn_bench/__init__.py", "from msdpn_data import testing\n")
    write("bench/msdpn_bench/run.py", "import msdpn_ros.node\n")
    write("ros/msdpn_ros/__init__.py", "")
    write("ros/msdpn_ros/node.py", "from msdpn_bench import run\nfrom msdpn_test_helpers import real\n")
    write("helpers/msdpn_test_helpers/__init__.py", "")
    write("helpers/msdpn_test_helpers/real.py", "from msdpn_ros import node\n")
    packages = [tmp_path / p for p in ("core", "data", "models", "bench", "ros")]
    assert layer_breaks(packages) == ["msdpn_bench.run -> msdpn_ros.node", "msdpn_core.geometry -> msdpn_data",
                                      "msdpn_core.geometry -> msdpn_data.store", "msdpn_models -> msdpn_data.store"]
    assert helper_imports([*packages, tmp_path / "helpers"]) == [
        "msdpn_bench -> msdpn_data.testing", "msdpn_ros.node -> msdpn_test_helpers",
        "msdpn_ros.node -> msdpn_test_helpers.real"]
