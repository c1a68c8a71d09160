"""``verify``: check a store's schema, counts, every frame's checksums and flags; list what is wrong."""

from __future__ import annotations

from pathlib import Path

from msdpn_core.errors import one_line

from msdpn_data.depth_encoding import depth_encoding
from msdpn_data.store import schema
from msdpn_data.store.reader import Store, open_store


def verify_store(path: str | Path) -> tuple[Store, list[str]]:
    """Open and check the store at ``path``.

    Returns the (closed) store and the problems found, each a one-line message naming the sequence or
    frame (empty when the store is sound). A store that cannot be opened at all raises
    ``StoreError`` instead (missing, truncated, foreign, other schema version, incomplete).
    """
    with open_store(path) as store:  # closed on return; its metadata stays usable
        problems = _check_root(store)
        for name in store.sequences:
            problems += _check_sequence(store, name)
    return store, problems


def _check_root(store: Store) -> list[str]:
    a, p = store.attrs_all, []
    if not isinstance(a["dataset"], str) or not a["dataset"]:
        p.append(f"dataset name {a['dataset']!r} is not a non-empty string")
    if a["depth_units"] not in ("mm", "m"):
        p.append(f"depth_units {a['depth_units']!r} is not 'mm' or 'm'")
    r = a["depth_range"]
    if not (isinstance(r, list) and len(r) == 2 and all(isinstance(x, (int, float)) for x in r) and 0 <= r[0] < r[1]):
        p.append(f"depth_range {r!r} is not [min, max] metres with 0 <= min < max")
    elif a["depth_encoding"] != depth_encoding((r[0], r[1])):
        p.append(f"depth_encoding {a['depth_encoding']!r} does not match the depth range's "
                 f"{depth_encoding((r[0], r[1]))!r}")
    groups = store._reader().groups("sequences")
    extra = sorted(set(groups) - set(store.sequences))
    if extra:
        p.append(f"sequence groups {', '.join(extra)} are not listed in the root attribute 'sequences'")
    frames = a["summary"].get("frames") if isinstance(a["summary"], dict) else None
    if frames != len(store):
        p.append(f"summary says {frames} frames, the sequences hold {len(store)}")
    return p


def _check_sequence(store: Store, name: str) -> list[str]:
    h = store._reader()  # the arrays' dtypes and shapes were checked at open
    group, p = f"sequences/{name}", []
    lidar = store.sequences[name].lidar
    beams, params = store.scan_meta(name)
    width = h.shape(f"{group}/scan_ranges")[1]
    idx = store.indices(sequence=name)
    keys = store.table.key[idx]
    if len(set(keys)) != len(keys):
        p.append(f"sequence {name}: duplicate frame keys")
    stored = store.checksums(name)
    stored_lidar = store.lidar_checksums(name)
    threshold = store.attrs["min_valid_beams"]
    for j, i in enumerate(idx):
        where = f"frame {i} ({name}/{keys[j]})"
        if not 1 <= beams[j] <= width:
            p.append(f"{where}: beam count {beams[j]} outside 1..{width}")
            continue
        try:
            rgb, mm = h.frame(f"{group}/rgb", j), h.frame(f"{group}/depth", j)
            ranges = h.frame(f"{group}/scan_ranges", j)[: beams[j]]
        except Exception as exc:  # a damaged chunk: report it and go on
            p.append(f"{where}: unreadable: {one_line(exc)}")
            continue
        bad = schema.mismatched_parts(stored[j], rgb, mm, ranges, params[j],
                                      float(store.table.timestamp[i]), store.table.split[i], keys[j])
        if stored_lidar is not None:
            try:
                ring = h.frame(f"{group}/{schema.LIDAR_RING}", j) if lidar["rings"] else None
                if schema.lidar_checksum(h.frame(f"{group}/{schema.LIDAR_DEPTH}", j), ring) != stored_lidar[j]:
                    bad.append("lidar")
            except Exception as exc:  # a damaged chunk
                p.append(f"{where}: lidar unreadable: {one_line(exc)}")
        if bad:
            p.append(f"{where}: checksum mismatch in {', '.join(bad)}")
        valid = schema.valid_beams(ranges[None], beams[j:j + 1], params[j:j + 1])  # flags follow from the scan
        flag = int(store.table.flags[i])
        if flag != schema.frame_flags(valid, threshold)[0]:
            p.append(f"{where}: flags {flag}, but its scan has {valid[0]} valid beams "
                     f"(flagged below {threshold})")
    return p
