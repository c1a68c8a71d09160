"""Our modules and what each imports, read from the source with ``ast``: for the tests of the
import graph (no circles, the layers, no runtime module importing a ``testing`` one) and of
docs/architecture.md (every module named).

Every import in a file counts: at the top, inside a function (lazy) or under ``TYPE_CHECKING``,
so that an import which runs only on some path is seen as well.
"""

from __future__ import annotations

import ast
from collections.abc import Iterable
from pathlib import Path


def modules(sources: Iterable[Path]) -> dict[str, Path]:
    """Every module under the ``src`` folders ``sources``, by dotted name (a package by its
    own name, for its ``__init__.py``)."""
    found = {}
    for src in sources:
        for path in src.rglob("*.py"):
            parts = list(path.relative_to(src).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            found[".".join(parts)] = path
    return found


def imports(name: str, path: Path, known: dict[str, Path]) -> set[str]:
    """The modules of ``known`` that module ``name`` (the file ``path``) imports anywhere in its
    file, itself left out. ``from pkg import x`` imports ``pkg``, and ``pkg.x`` too where that
    is a module; a name of no module stands for the nearest module above it."""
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
        while target and target not in known:
            target = target.rpartition(".")[0]
        if target and target != name:
            out.add(target)
    return out


def edges(known: dict[str, Path]) -> dict[str, set[str]]:
    """What each module of ``known`` imports of ``known``."""
    return {name: imports(name, path, known) for name, path in known.items()}
