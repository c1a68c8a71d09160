"""The small parser every text calibration format shares: read a file, split ``KEY: numbers``
lines, pull fixed-size numeric arrays out, and turn geometry failures into CalibrationError.

Each failure names the file and the key or line, and says what was expected.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TypeVar

import numpy as np
import yaml

from msdpn_core.errors import CalibrationError, GeometryError

T = TypeVar("T")
#: The most values a calibration YAML document may hold, its aliases followed (a rig has ~40).
MAX_YAML_VALUES = 10_000


def read_text(path: str | Path) -> str:
    """The whole file as text; a missing, unreadable, binary or empty file is a CalibrationError."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise CalibrationError(p, "file not found") from None
    except IsADirectoryError:
        raise CalibrationError(p, "expected a file, found a directory") from None
    except UnicodeDecodeError:
        raise CalibrationError(p, "not a UTF-8 text file") from None
    except OSError as e:
        raise CalibrationError(p, f"cannot read: {e.strerror or e}") from None
    if not text.strip():
        raise CalibrationError(p, "file is empty")
    return text


@dataclass(frozen=True)
class Entry:
    """One ``KEY: value`` line: the raw value text and its 1-based line number."""

    value: str
    line: int


class KeyValueFile:
    """A parsed ``KEY: v1 v2 ...`` text file (KITTI's calib formats).

    Blank lines are skipped. Only the first ``:`` separates key and value, so values such as
    ``calib_time: 09-Jan-2012 13:57:47`` survive; unknown keys are kept but never parsed.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.entries: dict[str, Entry] = {}
        for n, raw in enumerate(read_text(self.path).splitlines(), start=1):
            line = raw.strip()
            if not line:
                continue
            key, sep, value = line.partition(":")
            key = key.strip()
            if not sep or not key:
                raise CalibrationError(
                    self.path, f"expected 'KEY: numbers', got {_excerpt(line)}", key=f"line {n}"
                )
            if key in self.entries:
                raise CalibrationError(
                    self.path,
                    f"duplicate key (first on line {self.entries[key].line})",
                    key=f"{key}, line {n}",
                )
            self.entries[key] = Entry(value.strip(), n)

    def __contains__(self, key: str) -> bool:
        return key in self.entries

    def numbers(self, key: str, count: int) -> np.ndarray:
        """The ``count`` float64 numbers stored under ``key``; ``(count,)``."""
        entry = self.entries.get(key)
        if entry is None:
            raise CalibrationError(self.path, f"missing key; expected {count} numbers", key=key)
        return parse_numbers(entry.value, count, self.path, f"{key}, line {entry.line}")

    def matrix(self, key: str, rows: int, cols: int) -> np.ndarray:
        """The numbers under ``key`` as a row-major ``(rows, cols)`` float64 matrix."""
        return self.numbers(key, rows * cols).reshape(rows, cols)


def parse_numbers(text: str, count: int | None, path: Path, where: str) -> np.ndarray:
    """Split ``text`` on whitespace or commas into ``count`` finite float64 numbers.

    ``count=None`` accepts any non-zero count.
    """
    tokens = text.replace(",", " ").split()
    try:
        values = np.array([float(t) for t in tokens], dtype=np.float64)
    except ValueError:
        bad = next(t for t in tokens if not _is_float(t))
        raise CalibrationError(
            path, f"expected {_count(count)} numbers, found non-numeric {bad!r}", key=where
        ) from None
    if count is not None and values.size != count:
        raise CalibrationError(
            path, f"expected {_count(count)} numbers, got {values.size}", key=where
        )
    if count is None and values.size == 0:
        raise CalibrationError(path, "expected numbers, got none", key=where)
    if not np.all(np.isfinite(values)):
        raise CalibrationError(path, "expected finite numbers, got nan or inf", key=where)
    return values


def read_csv_matrix(path: str | Path, rows: int, cols: int) -> np.ndarray:
    """A comma- or space-separated text file holding exactly ``rows x cols`` numbers.

    The numbers may be laid out over any lines (NCLT writes a 6-vector on one line and a 3x3
    matrix on three). Returns ``(rows, cols)`` float64.
    """
    p = Path(path)
    lines = [(n, s.strip()) for n, s in enumerate(read_text(p).splitlines(), start=1) if s.strip()]
    parts = [parse_numbers(s, None, p, f"line {n}") for n, s in lines]
    if rows > 1 and len(parts) == rows and any(x.size != cols for x in parts):
        n, _ = lines[next(i for i, x in enumerate(parts) if x.size != cols)]
        raise CalibrationError(
            p, f"expected {cols} numbers per row of a {rows}x{cols} matrix", key=f"line {n}"
        )
    values = np.concatenate(parts)
    if values.size != rows * cols:
        first, last = lines[0][0], lines[-1][0]
        raise CalibrationError(
            p,
            f"expected {rows * cols} numbers ({rows}x{cols}), got {values.size}",
            key=f"line {first}" if first == last else f"lines {first}-{last}",
        )
    return values.reshape(rows, cols)


def read_yaml_mapping(path: str | Path) -> dict:
    """A YAML file whose top level is a mapping; a syntax error names its line."""
    p = Path(path)
    text = read_text(p)
    try:
        # `rostopic echo` dumps end with '---', which starts a second, empty document.
        docs = [d for d in yaml.safe_load_all(text) if d is not None]
    except yaml.MarkedYAMLError as e:
        mark = e.problem_mark
        where = f"line {mark.line + 1}" if mark is not None else None
        raise CalibrationError(p, f"invalid YAML: {e.problem}", key=where) from None
    except yaml.YAMLError as e:
        raise CalibrationError(p, f"invalid YAML: {e}") from None
    if len(docs) != 1:
        raise CalibrationError(p, f"expected one YAML document, found {len(docs)}")
    data = docs[0]
    if not isinstance(data, dict):
        raise CalibrationError(
            p, f"expected a YAML mapping at the top level, got {type(data).__name__}"
        )
    _check_aliases(data, p)
    return data


def yaml_numbers(value: object, count: int, path: Path, key: str) -> np.ndarray:
    """A YAML list (nested lists allowed, e.g. a matrix) of exactly ``count`` finite numbers,
    from a document :func:`read_yaml_mapping` read (so without recursive aliases).

    Flattening stops past ``count`` numbers: an alias repeated in a few lines cannot make it
    run long.
    """
    if not isinstance(value, (list, tuple)):
        raise CalibrationError(
            path, f"expected a list of {count} numbers, got {_excerpt(str(value))}", key=key
        )
    flat: list[object] = []
    stack = [value]
    while stack:  # flatten nested lists without recursion, keeping order
        item = stack.pop()
        if isinstance(item, (list, tuple)):
            stack.extend(reversed(item))
        elif len(flat) == count:
            raise CalibrationError(path, f"expected {count} numbers, got more", key=key)
        else:
            flat.append(item)
    bad = [x for x in flat if isinstance(x, bool) or not isinstance(x, (int, float))]
    if bad:
        raise CalibrationError(
            path, f"expected {count} numbers, found non-numeric {bad[0]!r}", key=key
        )
    if len(flat) != count:
        raise CalibrationError(path, f"expected {count} numbers, got {len(flat)}", key=key)
    out = np.array(flat, dtype=np.float64)
    if not np.all(np.isfinite(out)):
        raise CalibrationError(path, "expected finite numbers, got nan or inf", key=key)
    return out


def _check_aliases(data: dict, path: Path) -> None:
    """Refuse a document whose aliases recurse (a list or mapping that holds itself) or expand
    to more than :data:`MAX_YAML_VALUES` values: either would make reading it, or printing a
    value of it in a message, run without end. The error names the key."""
    seen = 0
    stack = [_children(data, "")]
    inside = [id(data)]  # the containers being walked, outermost first
    while stack:
        child = next(stack[-1], None)
        if child is None:
            stack.pop()
            inside.pop()
            continue
        key, value = child
        seen += 1
        if seen > MAX_YAML_VALUES:
            raise CalibrationError(
                path, f"expands to more than {MAX_YAML_VALUES} values (an alias used over and over)",
                key=key,
            )
        if isinstance(value, (dict, list)):
            if id(value) in inside:
                raise CalibrationError(path, "a recursive YAML alias: the value holds itself", key=key)
            stack.append(_children(value, key))
            inside.append(id(value))


def _children(node: dict | list, key: str) -> Iterator[tuple[str, object]]:
    """``(dotted key, value)`` of each item of ``node`` (a list's items keep its key)."""
    if isinstance(node, dict):
        return ((f"{key}.{k}" if key else str(k), v) for k, v in node.items())
    return ((key, v) for v in node)


def geometry(path: Path, key: str, build: Callable[[], T]) -> T:
    """Run ``build`` and report a GeometryError (non-orthonormal R, bad K...) against ``key``."""
    try:
        return build()
    except GeometryError as e:
        raise CalibrationError(path, str(e), key=key) from None


def _is_float(token: str) -> bool:
    try:
        float(token)
    except ValueError:
        return False
    return True


def _count(count: int | None) -> str:
    return "some" if count is None else str(count)


def _excerpt(line: str, limit: int = 40) -> str:
    return repr(line if len(line) <= limit else line[:limit] + "...")
