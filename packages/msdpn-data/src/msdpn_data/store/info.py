"""``info``: what a store holds, its sensor geometry, and where the scan lands in the image.

The scan statistic is the paper's: per frame, the smallest image row ``v`` among the projected
valid beams (after the z-buffer), summarised over frames as mean ± std (numpy's population std)
and 10th/90th percentiles, at the stored image size and with the intrinsics resized to 304x228.
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
from msdpn_core.projection import project_scan

from msdpn_data.store.reader import Store, open_store

#: The paper's network input size, (width, height).
PAPER_SIZE = (304, 228)


def disk_size(path: Path) -> int:
    """Bytes on disk of a store file or directory."""
    if path.is_file():
        return path.stat().st_size
    return sum(f.stat().st_size for f in path.rglob("*") if f.is_file())


def store_info(path: str | Path) -> dict[str, Any]:
    """A JSON-ready summary of the store at ``path`` (the ``info --json`` output)."""
    with open_store(path) as store:
        return _info(store)


def _info(store: Store) -> dict[str, Any]:
    t = store.table
    out: dict[str, Any] = {
        "path": str(store.path), "backend": store.backend, "size_bytes": disk_size(store.path),
        "dataset": store.attrs["dataset"], "schema_version": store.attrs["schema_version"],
        "depth_units": store.attrs["depth_units"], "depth_range": list(store.attrs["depth_range"]),
        "depth_encoding": store.attrs["depth_encoding"], "frames": len(store),
        "splits": dict(sorted(Counter(t.split.tolist()).items())),
        "skipped": store.attrs_all["summary"].get("skipped", {}), "sequences": {},
    }
    all_rows: dict[str, list[np.ndarray]] = {"stored": [], "paper": []}
    all_hits: dict[str, list[np.ndarray]] = {"stored": [], "paper": []}
    for name, info in store.sequences.items():
        idx = store.indices(sequence=name)
        beams, params = store.scan_meta(name)
        cam = info.camera
        sizes = {"stored": cam, "paper": cam.resize(*PAPER_SIZE)}
        rows, hits = _scan_rows(store, idx, sizes)
        for k in sizes:
            all_rows[k].append(rows[k])
            all_hits[k].append(hits[k])
        out["sequences"][name] = {
            "frames": int(idx.size),
            "splits": dict(sorted(Counter(t.split[idx].tolist()).items())),
            "camera": {"width": cam.width, "height": cam.height, "fx": cam.fx, "fy": cam.fy,
                       "cx": cam.cx, "cy": cam.cy, "skew": cam.skew},
            "laser_to_camera": info.laser_to_camera.matrix.tolist(),
            "gravity": list(info.gravity),
            "scan": _scan_geometry(beams, params),
            "scan_rows": {k: _summary(rows[k], hits[k], sizes[k]) for k in sizes},
        }
    out["scan_rows"] = {
        k: _summary(_cat(all_rows[k]), _cat(all_hits[k]), None) for k in ("stored", "paper")
    }
    return out


def _cat(parts: list[np.ndarray]) -> np.ndarray:
    return np.concatenate(parts) if parts else np.zeros(0)


def _scan_rows(store: Store, idx: np.ndarray, sizes: dict[str, Any]) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """Per frame and size: the minimum row of the hits (NaN without hits) and the hit count."""
    rows = {k: np.full(idx.size, np.nan) for k in sizes}
    hits = {k: np.zeros(idx.size, np.int64) for k in sizes}
    for n, i in enumerate(idx):
        d = store.read(int(i), ("scan", "laser_to_camera"))
        for k, cam in sizes.items():
            p = project_scan(d["scan"], cam, d["laser_to_camera"])
            hits[k][n] = len(p)
            if len(p):
                rows[k][n] = p.v.min()
    return rows, hits


def _summary(rows: np.ndarray, hits: np.ndarray, cam: Any) -> dict[str, Any]:
    seen = rows[np.isfinite(rows)]
    out: dict[str, Any] = {
        "frames_with_hits": int(seen.size), "frames_without_hits": int(rows.size - seen.size),
        "beams_in_image_mean": float(hits.mean()) if hits.size else None,
    }
    if cam is not None:
        out["size"] = [cam.width, cam.height]
    if seen.size:
        out |= {"min_v_mean": float(seen.mean()), "min_v_std": float(seen.std()),
                "min_v_p10": float(np.percentile(seen, 10)), "min_v_p90": float(np.percentile(seen, 90))}
    return out


def _scan_geometry(beams: np.ndarray, params: np.ndarray) -> dict[str, Any]:
    if beams.size == 0:
        return {}
    a0, inc = params[:, 0], params[:, 1]
    a1 = a0 + (beams - 1) * inc
    return {
        "beams_min": int(beams.min()), "beams_max": int(beams.max()),
        "angle_min_deg": float(np.rad2deg(np.minimum(a0, a1).min())),
        "angle_max_deg": float(np.rad2deg(np.maximum(a0, a1).max())),
        "angle_increment_deg": float(np.rad2deg(np.median(inc))),
        "range_min": float(params[:, 2].min()), "range_max": float(params[:, 3].max()),
    }


def format_info(info: dict[str, Any]) -> str:
    """The human-readable form of :func:`store_info`."""
    def splits(d: dict[str, int]) -> str:
        return ", ".join(f"{k} {v}" for k, v in d.items()) or "none"

    lines = [
        f"store     {info['path']} ({info['backend']}, {_size(info['size_bytes'])}, schema {info['schema_version']})",
        f"dataset   {info['dataset']}: depth units {info['depth_units']}, depth range "
        f"{info['depth_range'][0]:g}-{info['depth_range'][1]:g} m, stored as "
        f"{info['depth_encoding']['dtype']} mm",
        f"frames    {info['frames']}: {splits(info['splits'])}",
    ]
    if info["skipped"]:
        lines.append(f"skipped   {splits(info['skipped'])}")
    for name, s in info["sequences"].items():
        c, g = s["camera"], s["scan"]
        t = np.asarray(s["laser_to_camera"])[:3, 3]
        lines += [
            f"sequence  {name}: {s['frames']} frames ({splits(s['splits'])})",
            f"  camera  {c['width']}x{c['height']}, fx {c['fx']:.2f} fy {c['fy']:.2f} "
            f"cx {c['cx']:.2f} cy {c['cy']:.2f} skew {c['skew']:g}",
        ]
        if g:
            beams = f"{g['beams_min']}" if g["beams_min"] == g["beams_max"] else f"{g['beams_min']}-{g['beams_max']}"
            lines.append(
                f"  laser   {beams} beams, {g['angle_min_deg']:.1f} to {g['angle_max_deg']:.1f} deg "
                f"by {g['angle_increment_deg']:.3f}, ranges {g['range_min']:g}-{g['range_max']:g} m"
            )
        lines.append(f"  laser->camera t = [{t[0]:.3f}, {t[1]:.3f}, {t[2]:.3f}] m, gravity (laser) = "
                     f"[{', '.join(f'{x:.3f}' for x in s['gravity'])}]")
        rows = s["scan_rows"]
        # One line when the stored size is already the paper's.
        for k in ("stored",) if rows["stored"]["size"] == rows["paper"]["size"] else ("stored", "paper"):
            lines.append(f"  scan rows at {'x'.join(map(str, rows[k]['size']))}: {_rows(rows[k])}")
    lines.append("projected scan rows (per frame, the minimum v of the projected valid beams):")
    lines.append(f"  at the stored size: {_rows(info['scan_rows']['stored'])}")
    seqs = info["sequences"].values()
    if any(q["scan_rows"]["stored"]["size"] != q["scan_rows"]["paper"]["size"] for q in seqs):
        lines.append(f"  at {PAPER_SIZE[0]}x{PAPER_SIZE[1]}:         {_rows(info['scan_rows']['paper'])}")
    return "\n".join(lines)


def _rows(r: dict[str, Any]) -> str:
    if not r["frames_with_hits"]:
        return f"no beam lands in the image ({r['frames_without_hits']} frames)"
    text = (f"min v {r['min_v_mean']:.1f} ± {r['min_v_std']:.1f} px (p10 {r['min_v_p10']:.1f}, "
            f"p90 {r['min_v_p90']:.1f}), {r['beams_in_image_mean']:.1f} beams in the image per frame")
    if r["frames_without_hits"]:
        text += f", {r['frames_without_hits']} frames without hits"
    return text


def _size(n: int) -> str:
    for unit in ("B", "KB", "MB", "GB"):
        if n < 1000 or unit == "GB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1000  # type: ignore[assignment]
    return f"{n} B"

