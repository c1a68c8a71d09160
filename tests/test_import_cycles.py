"""No two modules of ours import each other: directly, lazily (inside a function) or under
``TYPE_CHECKING``. A package importing its own submodules (its ``__init__`` re-exporting them)
does not count: that is how a package shows its public names.

Read from the source with ``ast``, so an import that runs only on some path counts as well.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SOURCES = sorted(ROOT.glob("packages/*/src"))


def _modules() -> dict[str, Path]:
    found = {}
    for src in SOURCES:
        for path in src.rglob("*.py"):
            parts = list(path.relative_to(src).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            found[".".join(parts)] = path
    return found


def _imports(name: str, path: Path, modules: dict[str, Path]) -> set[str]:
    """The modules of ours that ``name`` imports anywhere in its file."""
    is_package = path.name == "__init__.py"
    package = name if is_package else name.rpartition(".")[0]
    targets: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            targets.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*anchor, base] if base else anchor)
            targets.add(base)
            targets.update(f"{base}.{alias.name}" for alias in node.names)
    out = set()
    for target in targets:
        while target and target not in modules:
            target = target.rpartition(".")[0]
        if target and target != name:
            out.add(target)
    return out


def _edges() -> dict[str, set[str]]:
    modules = _modules()
    edges = {name: _imports(name, path, modules) for name, path in modules.items()}
    for name, path in modules.items():
        if path.name == "__init__.py":  # a package importing its own submodules does not count
            edges[name] = {t for t in edges[name] if not t.startswith(name + ".")}
    return edges


def mutual_imports() -> list[tuple[str, str]]:
    """Every pair of modules that import each other, each pair once."""
    edges = _edges()
    pairs = set()
    for a, targets in edges.items():
        for b in targets:
            if a in edges.get(b, ()):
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
    modules = {"pkg": src / "__init__.py", "pkg.a": src / "a.py", "pkg.b": src / "b.py"}
    assert _imports("pkg.a", src / "a.py", modules) == {"pkg", "pkg.b"}
    assert _imports("pkg.b", src / "b.py", modules) == {"pkg.a"}


if __name__ == "__main__":
    for a, b in mutual_imports():
        print(f"{a} <-> {b}")
