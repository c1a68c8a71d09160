"""``merge_stores``: one store from stores converted separately (a sequence per machine, say).

The merged store is what converting all the parts' sequences at once gives, the parts taken in
the order given: the same sequences (each part's in its own order), frames, arrays, flags and
sequence attributes, and the same root attributes but two, which record how it was made:
``command`` is the merge's, and ``options`` is ``{"merged": [{"store", "command", "options"},
...]}``, each part's own (a merged part's entries are listed in its place). Its ``summary`` adds
the parts' frames and skip counts up.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from contextlib import ExitStack
from pathlib import Path
from typing import Any

from msdpn_data.store import backends, schema
from msdpn_data.store.copy import store_plan, write_new_store
from msdpn_data.store.errors import StoreError
from msdpn_data.store.reader import Store, open_store
from msdpn_data.store.writer import WRITER

#: Root attributes the parts must share: the schema, the dataset and how it is stored and flagged.
SHARED = ("schema_version", "dataset", "depth_units", "depth_range", schema.MIN_VALID_BEAMS)


def merge_stores(parts: Sequence[str | Path], out: str | Path, *, command: str,
                 backend: str | None = None) -> Path:
    """Write the new store ``out`` (backend from its suffix or ``backend``) holding every
    sequence of the complete stores ``parts``, in order; returns ``out``.

    Raises:
        StoreError: a part is missing, incomplete or not a store; two parts differ in a
            :data:`SHARED` attribute or hold the same sequence (naming both); ``out`` exists.
    """
    paths, out = [Path(p) for p in parts], Path(out)
    if not paths:
        raise StoreError(f"{out}: no stores to merge")
    kind = backends.backend_for(out, backend)
    roots = [_root(p) for p in paths]
    for path, root in zip(paths[1:], roots[1:], strict=True):
        _check_compatible(path, root, paths[0], roots[0])
    with ExitStack() as stack:
        stores = [stack.enter_context(open_store(p)) for p in paths]
        owner: dict[str, Path] = {}
        for path, store in zip(paths, stores, strict=True):
            for name in store.sequences:
                if name in owner:
                    raise StoreError(f"{path}: sequence {name} is also in {owner[name]}; "
                                     f"each sequence must come from one store")
                owner[name] = path
        write_new_store(out, kind, merged_root(paths, stores, command),
                        [store_plan(store, name) for store in stores for name in store.sequences])
    return out


def merged_root(paths: Sequence[Path], stores: Sequence[Store], command: str) -> dict[str, Any]:
    """The root attributes of the merge of ``stores`` (read from ``paths``), but ``complete``."""
    first = stores[0].attrs_all
    root = {k: first[k] for k in ("format", "depth_encoding", *SHARED)}
    skipped: Counter[str] = Counter()
    by_sequence: dict[str, Any] = {}
    for store in stores:
        summary = store.attrs_all["summary"]
        skipped.update(summary.get("skipped", {}))
        by_sequence |= summary.get("skipped_by_sequence", {})
    summary = {"frames": sum(len(s) for s in stores), "skipped": dict(sorted(skipped.items()))}
    if by_sequence:
        summary["skipped_by_sequence"] = by_sequence
    return root | {
        "command": command,
        "options": {"merged": [entry for path, store in zip(paths, stores, strict=True)
                               for entry in _made_by(path, store)]},
        "sequences": [name for store in stores for name in store.sequences],
        "splits": sorted({name for store in stores for name in store.split_names}),
        "summary": summary,
        "writer": WRITER,
    }


def _made_by(path: Path, store: Store) -> list[dict[str, Any]]:
    """How the part at ``path`` was made: its command and options, or its own parts'."""
    attrs = store.attrs_all
    options = attrs["options"]
    if isinstance(options, dict) and list(options) == ["merged"]:
        return list(options["merged"])
    return [{"store": str(path), "command": attrs["command"], "options": options}]


def _root(path: Path) -> dict[str, Any]:
    """The root attributes of an msdpn store, read before opening it (to name two files when
    parts differ); :func:`open_store` explains any other file."""
    if path.exists():
        h = backends.open_reader(path, backends.backend_for(path))
        try:
            root = h.attrs("")
        finally:
            h.close()
        if root.get("format") == schema.FORMAT:
            return root
    with open_store(path):  # raises: missing, incomplete, foreign
        raise StoreError(f"{path}: not an msdpn store")


def _check_compatible(path: Path, root: dict[str, Any], other: Path, other_root: dict[str, Any]) -> None:
    for key in SHARED:
        here, there = schema.canonical_json(root.get(key)), schema.canonical_json(other_root.get(key))
        if here != there:
            hint = ("; convert both with the same --min-valid-beams" if key == schema.MIN_VALID_BEAMS
                    else "")
            raise StoreError(f"{path}: cannot merge with {other}: {key} {here} here, {there} there{hint}")
