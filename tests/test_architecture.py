"""docs/architecture.md names every module of packages/*/src (``__init__`` and ``__main__`` aside).

A module is named where the page writes a path that ends its path below ``src`` (component by
component) and no other module's: ``predict/loading.py`` names
``msdpn_bench/predict/loading.py``, ``msdpn_bench/run_views.py`` or ``run_views.py`` names
``msdpn_bench/run_views.py``, but ``schema.py`` names neither ``msdpn_data/store/schema.py``
nor ``msdpn_bench/config/schema.py``. A bare file name is read in the folder of the path
written before it on its line, as a table cell lists a folder's files:
``msdpn_data/store/``: ``schema.py``, ``codec.py``.
"""

from __future__ import annotations

import re
from pathlib import Path

from msdpn_test_helpers.modules import modules

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "architecture.md"
PATH = re.compile(r"[\w./-]*\w\.py\b|[\w.-]+(?:/[\w.-]+)*/(?=[`\s:,)]|$)")


def written_paths(text: str) -> set[tuple[str, ...]]:
    """Every module path the page writes, as path components, a bare file name joined to the
    folder written before it on its line."""
    out = set()
    for line in text.splitlines():
        folder: tuple[str, ...] = ()
        for token in PATH.findall(line):
            parts = tuple(p for p in token.split("/") if p)
            if not token.endswith(".py"):
                folder = parts
            elif len(parts) == 1:
                out.add((*folder, *parts))
            else:
                out.add(parts)
                folder = parts[:-1]
    return out


def unnamed(paths: list[tuple[str, ...]], written: set[tuple[str, ...]]) -> list[str]:
    """The ``paths`` (components below ``src``) that no written path ends alone."""
    def ends(path: tuple[str, ...], tail: tuple[str, ...]) -> bool:
        return path[-len(tail):] == tail

    named = set()
    for tail in written:
        matches = [p for p in paths if ends(p, tail)]
        if len(matches) == 1:
            named.add(matches[0])
    return ["/".join(p) for p in paths if p not in named]


def module_paths() -> list[tuple[str, ...]]:
    """Every module's path below ``src``, as components (``("msdpn_bench", "predict", "loading.py")``)."""
    found = modules(sorted(ROOT.glob("packages/*/src")))
    return sorted((*name.split(".")[:-1], path.name) for name, path in found.items()
                  if path.stem not in ("__init__", "__main__"))


def test_the_page_names_every_module() -> None:
    assert unnamed(module_paths(), written_paths(PAGE.read_text())) == []


def test_a_name_counts_only_where_it_is_one_modules() -> None:
    paths = [("a", "store", "schema.py"), ("b", "config", "schema.py"), ("b", "run_views.py"), ("b", "cli", "train.py"),
             ("b", "train.py")]
    written = written_paths("| the store | `a/store/`: `codec.py`, `schema.py` |\n"
                            "see `schema.py`, `train.py` and run_views.py\n"
                            "`b/cli/` holds train.py")
    assert unnamed(paths, written) == ["b/config/schema.py", "b/train.py"]
