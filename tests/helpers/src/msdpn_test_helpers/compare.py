"""Comparing stores in tests: every file's bytes, or every array and attribute by node."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def tree_bytes(path: Path) -> dict[str, bytes]:
    """Every file's bytes, by relative path (a file store is one entry)."""
    if path.is_file():
        return {"": path.read_bytes()}
    return {str(p.relative_to(path)): p.read_bytes() for p in sorted(path.rglob("*")) if p.is_file()}


def files_holding(root: Path, needle: bytes) -> list[Path]:
    """The files below ``root`` whose bytes hold ``needle`` (where crafted bytes went), sorted."""
    return sorted(p for p in root.rglob("*") if p.is_file() and needle in p.read_bytes())


def moved_aside(path: Path) -> Path:
    """``path`` renamed beside itself (``N-name``), so that the next conversion writes the same
    path again: a store records its ``--out``, so only stores written at one path are equal."""
    return path.rename(path.with_name(f"{len(list(path.parent.iterdir()))}-{path.name}"))


def workers_agree(args: list[str], out: Path) -> None:
    """Run ``msdpn-data ARGS --out OUT`` with ``--workers 1`` and ``--workers 2`` (in this
    process; the workers are spawned), check both succeed and write the same store, byte for
    byte, and print the same summary."""
    from click.testing import CliRunner
    from msdpn_data.cli import main

    runs = []
    for workers in ("1", "2"):
        result = CliRunner().invoke(main, [*args, "--out", str(out), "--no-progress", "--workers", workers])
        assert result.exit_code == 0, result.output
        runs.append((tree_bytes(moved_aside(out)), result.stdout))
    assert runs[0] == runs[1]


def content(path: Path) -> dict[str, object]:
    """Every attribute and array of a store, by node path (``"/"`` for the root attributes),
    read through its backend: the same for the same store in either backend."""
    from msdpn_data.store import open_store
    from msdpn_data.store.backends import open_reader
    from msdpn_data.store.schema import (
        FRAME_ARRAYS,
        LIDAR_CHECKSUM,
        LIDAR_DEPTH,
        LIDAR_RING,
        META_ARRAYS,
    )

    with open_store(path) as store:
        h = open_reader(path, store.backend)
        try:
            out: dict[str, object] = {"/": h.attrs("")}
            for name in store.sequences:
                g = f"sequences/{name}"
                out[g] = h.attrs(g)
                lidar = [a for a in (LIDAR_DEPTH, LIDAR_RING, LIDAR_CHECKSUM) if h.has(f"{g}/{a}")]
                for a in (*FRAME_ARRAYS, *META_ARRAYS, *lidar):
                    out[f"{g}/{a}"] = h.read(f"{g}/{a}")
        finally:
            h.close()
    return out


def assert_same(a: dict[str, object], b: dict[str, object]) -> None:
    """Two :func:`content` s are equal: the same nodes, arrays of one dtype and shape, values."""
    assert a.keys() == b.keys()
    for k, x in a.items():
        y = b[k]
        if isinstance(x, np.ndarray):
            assert isinstance(y, np.ndarray) and x.dtype == y.dtype and x.shape == y.shape, k
            np.testing.assert_array_equal(x, y, err_msg=k)  # NaN equals NaN here
        else:
            assert x == y, k
