"""No two modules of ours import each other: directly, lazily (inside a function) or under
``TYPE_CHECKING``. A package importing its own submodules (its ``__init__`` re-exporting them)
does not count: that is how a package shows its public names.

Read from the source with ``ast``, so an import that runs only on some path counts as well.
"""

from __future__ import annotations

from pathlib import Path

from msdpn_test_helpers.modules import edges, imports, modules

ROOT = Path(__file__).resolve().parents[1]
SOURCES = sorted(ROOT.glob("packages/*/src"))


def _edges() -> dict[str, set[str]]:
    known = modules(SOURCES)
    graph = edges(known)
    for name, path in known.items():
        if path.name == "__init__.py":  # a package importing its own submodules does not count
            graph[name] = {t for t in graph[name] if not t.startswith(name + ".")}
    return graph


def mutual_imports() -> list[tuple[str, str]]:
    """Every pair of modules that import each other, each pair once."""
    graph = _edges()
    pairs = set()
    for a, targets in graph.items():
        for b in targets:
            if a in graph.get(b, ()):
                pairs.add(tuple(sorted((a, b))))
    return sorted(pairs)


def test_no_two_modules_import_each_other() -> None:
    assert mutual_imports() == []


def test_the_checker_sees_lazy_and_type_checking_imports(tmp_path: Path) -> None:
    # the checker itself: a lazy import and one under TYPE_CHECKING are edges too
    src = tmp_path / "src" / "pkg"
    src.mkdir(parents=True)
    (src / "__init__.py").write_text("from pkg import a\n")
    (src / "a.py").write_text("def f():\n    from pkg import b\n")
    (src / "b.py").write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from pkg.a import f\n")
    known = {"pkg": src / "__init__.py", "pkg.a": src / "a.py", "pkg.b": src / "b.py"}
    assert modules([tmp_path / "src"]) == known
    assert imports("pkg.a", src / "a.py", known) == {"pkg", "pkg.b"}
    assert imports("pkg.b", src / "b.py", known) == {"pkg.a"}


if __name__ == "__main__":
    for a, b in mutual_imports():
        print(f"{a} <-> {b}")
