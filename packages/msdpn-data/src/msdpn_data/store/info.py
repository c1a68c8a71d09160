"""``info``: what a store holds, its sensor geometry, where the scan lands in the image, and how
good the scans are.

The scan-row statistic is the paper's: per frame, the smallest image row ``v`` among the
projected valid beams (after the z-buffer), summarised over frames as mean ± std (numpy's
population std) and 10th/90th percentiles, at the stored image size and with the intrinsics
resized to 228x304 (HxW, the paper's 304x228 W x H; every size here is HxW). Scan quality, per frame: the valid beams (``LaserScan.valid``) and the share
of them that lands in the image at the stored size (z-buffered hits, i.e. ``proj-d`` pixels, over
valid beams), each summarised as min / median / max; and the frames the store flags (fewer valid
beams than its ``min_valid_beams``). ``msdpn-data convert`` prints the same quality lines.

The extrinsics check's verdict, per sequence at the stored size (:func:`rows_verdict`): with the
laser fixed to the camera, the scan's top-most row changes between frames only with the depth
of the farthest surface it hits (a laser ``dh`` below the camera lands ``f dh / z`` pixels below
the horizon of its plane); a rig of a laser within some 20 cm of the camera's height and a
camera of ordinary field of view keeps that within :data:`DRIFT_SHARE` of the image height (a
standard deviation over frames), so rows spread wider say that the transform puts the laser
elsewhere (another height, a plane tilted through the image, a camera frame that is not the
optical one): "drifts by N px between frames: check the extrinsics". "consistent" does not prove
the transform right: a wrong height or a small tilt moves every frame's rows alike, which the
overlay shows (the dots beside the surfaces the laser hits). docs/datasets/rosbag.md explains it.
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
from msdpn_core.camera import size_text
from msdpn_core.projection import project_scan

from msdpn_data.store.reader import Store, open_store

#: The paper's network input size, (H, W) (it writes W x H, 304x228).
PAPER_SIZE = (228, 304)
#: Flagged frames named in text (``--json`` lists them all).
FLAGGED_SHOWN = 10
#: The spread of the scan rows between frames (standard deviation) that is still consistent,
#: as a share of the image height (the module docstring says why).
DRIFT_SHARE = 0.1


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
    summary = store.attrs_all["summary"]
    by_sequence = summary.get("skipped_by_sequence", {})
    out: dict[str, Any] = {
        "path": str(store.path), "backend": store.backend, "size_bytes": disk_size(store.path),
        "dataset": store.attrs["dataset"], "schema_version": store.attrs["schema_version"],
        "depth_units": store.attrs["depth_units"], "depth_range": list(store.attrs["depth_range"]),
        "depth_encoding": store.attrs["depth_encoding"], "frames": len(store),
        "splits": dict(sorted(Counter(t.split.tolist()).items())),
        "skipped": summary.get("skipped", {}), "min_valid_beams": store.attrs["min_valid_beams"],
        "flagged": [f"{q}/{k}" for q, k in zip(t.sequence[t.flags != 0], t.key[t.flags != 0], strict=True)],
        "sequences": {},
    }
    all_rows: dict[str, list[np.ndarray]] = {"stored": [], "paper": []}
    all_hits: dict[str, list[np.ndarray]] = {"stored": [], "paper": []}
    all_valid: list[np.ndarray] = []
    for name, info in store.sequences.items():
        idx = store.indices(sequence=name)
        beams, params = store.scan_meta(name)
        cam = info.camera
        sizes = {"stored": cam, "paper": cam.resize(PAPER_SIZE[1], PAPER_SIZE[0])}
        rows, hits, valid = _scan_rows(store, idx, sizes)
        for k in sizes:
            all_rows[k].append(rows[k])
            all_hits[k].append(hits[k])
        all_valid.append(valid)
        out["sequences"][name] = {
            "frames": int(idx.size),
            "splits": dict(sorted(Counter(t.split[idx].tolist()).items())),
            "camera": {"width": cam.width, "height": cam.height, "fx": cam.fx, "fy": cam.fy,
                       "cx": cam.cx, "cy": cam.cy, "skew": cam.skew},
            "laser_to_camera": info.laser_to_camera.matrix.tolist(),
            "gravity": list(info.gravity),
            "scan": _scan_geometry(beams, params),
            "scan_rows": {k: _summary(rows[k], hits[k], sizes[k]) for k in sizes},
            "extrinsics": rows_verdict(rows["stored"], cam.height),
            "scan_quality": _quality(valid, hits["stored"]),
            "skipped": by_sequence.get(name, {}),
            "flagged": t.key[idx[t.flags[idx] != 0]].tolist(),
        }
    out["scan_rows"] = {
        k: _summary(_cat(all_rows[k]), _cat(all_hits[k]), None) for k in ("stored", "paper")
    }
    out["scan_quality"] = _quality(_cat(all_valid), _cat(all_hits["stored"]))
    return out


def _cat(parts: list[np.ndarray]) -> np.ndarray:
    return np.concatenate(parts) if parts else np.zeros(0)


def _scan_rows(store: Store, idx: np.ndarray, sizes: dict[str, Any]
               ) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray], np.ndarray]:
    """Per frame and size: the minimum row of the hits (NaN without hits) and the hit count;
    and per frame the valid beams."""
    rows = {k: np.full(idx.size, np.nan) for k in sizes}
    hits = {k: np.zeros(idx.size, np.int64) for k in sizes}
    valid = np.zeros(idx.size, np.int64)
    for n, i in enumerate(idx):
        d = store.read(int(i), ("scan", "laser_to_camera"))
        valid[n] = np.count_nonzero(d["scan"].valid)
        for k, cam in sizes.items():
            p = project_scan(d["scan"], cam, d["laser_to_camera"])
            hits[k][n] = len(p)
            if len(p):
                rows[k][n] = p.v.min()
    return rows, hits, valid


def _quality(valid: np.ndarray, hits: np.ndarray) -> dict[str, Any]:
    """Valid beams per frame and the share of them in the image, as min / median / max."""
    share = np.divide(hits, valid, out=np.zeros(valid.shape), where=valid > 0)
    return {"valid_beams": _spread(valid), "in_image_share": _spread(share)}


def _spread(x: np.ndarray) -> dict[str, float | None]:
    if x.size == 0:
        return {"min": None, "median": None, "max": None}
    return {"min": x.min().item(), "median": float(np.median(x)), "max": x.max().item()}


def quality_text(q: dict[str, Any]) -> str:
    """One line of :func:`store_info`'s ``scan_quality``."""
    v, s = q["valid_beams"], q["in_image_share"]
    if v["min"] is None:
        return "no frames"
    return (f"valid beams per scan {v['min']:.0f} / {v['median']:g} / {v['max']:.0f} (min / median / "
            f"max), in the image {100 * s['min']:.0f}% / {100 * s['median']:.0f}% / {100 * s['max']:.0f}% of them")


def flagged_text(names: list[str], min_valid_beams: int) -> str:
    """What the store flags: ``names`` (the first :data:`FLAGGED_SHOWN`) and why."""
    if not names:
        return f"none (a frame with fewer than {min_valid_beams} valid beams would be)" if min_valid_beams else "off"
    shown = ", ".join(names[:FLAGGED_SHOWN])
    more = f" and {len(names) - FLAGGED_SHOWN} more (info --json lists all)" if len(names) > FLAGGED_SHOWN else ""
    return (f"{len(names)} frame{'s' if len(names) > 1 else ''} with fewer than {min_valid_beams} valid "
            f"beams (training views leave them out): {shown}{more}")


def _summary(rows: np.ndarray, hits: np.ndarray, cam: Any) -> dict[str, Any]:
    seen = rows[np.isfinite(rows)]
    out: dict[str, Any] = {
        "frames_with_hits": int(seen.size), "frames_without_hits": int(rows.size - seen.size),
        "beams_in_image_mean": float(hits.mean()) if hits.size else None,
    }
    if cam is not None:
        out["size"] = [cam.height, cam.width]
    if seen.size:
        out |= {"min_v_mean": float(seen.mean()), "min_v_std": float(seen.std()),
                "min_v_p10": float(np.percentile(seen, 10)), "min_v_p90": float(np.percentile(seen, 90))}
    return out


def rows_verdict(rows: np.ndarray, height: int) -> dict[str, Any]:
    """The extrinsics check of one sequence: whether its frames' top-most scan rows (``(N,)``
    pixels, NaN without hits) spread more than :data:`DRIFT_SHARE` of the image ``height``
    between frames (their standard deviation); ``"verdict"`` ``None`` below two frames with hits."""
    seen = rows[np.isfinite(rows)]
    threshold = DRIFT_SHARE * height
    if not seen.size:
        return {"verdict": "no beam in the image", "drift_px": None, "threshold_px": threshold}
    drift = float(seen.std())
    verdict = None if seen.size < 2 else "consistent" if drift <= threshold else "drifts"
    return {"verdict": verdict, "drift_px": drift, "threshold_px": threshold}


def verdict_text(v: dict[str, Any]) -> str:
    """The extrinsics check in words, with its threshold."""
    share = f"{v['threshold_px']:.1f} px, {100 * DRIFT_SHARE:g} % of the height"
    if v["verdict"] == "no beam in the image":
        return "extrinsics: no beam lands in the image: check the extrinsics (and that the camera frame is the optical one)"
    if v["verdict"] is None:
        return "extrinsics: one frame with beams in the image: no drift to measure"
    if v["verdict"] == "consistent":
        return f"extrinsics: consistent (the rows spread {v['drift_px']:.1f} px between frames, within {share})"
    return f"extrinsics: drifts by {v['drift_px']:.1f} px between frames (over {share}): check the extrinsics"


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
    lines.append(f"flagged   {flagged_text(info['flagged'], info['min_valid_beams'])}")
    for name, s in info["sequences"].items():
        c, g = s["camera"], s["scan"]
        t = np.asarray(s["laser_to_camera"])[:3, 3]
        lines += [
            f"sequence  {name}: {s['frames']} frames ({splits(s['splits'])})",
            f"  camera  {size_text((c['height'], c['width']))} (HxW), fx {c['fx']:.2f} fy {c['fy']:.2f} "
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
            lines.append(f"  scan rows at {size_text(rows[k]['size'])}: {_rows(rows[k])}")
        lines.append(f"  {verdict_text(s['extrinsics'])}")
        lines.append(f"  scans   {quality_text(s['scan_quality'])}")
        if s["skipped"]:
            lines.append(f"  skipped {splits(s['skipped'])}")
        if s["flagged"]:
            lines.append(f"  flagged {flagged_text(s['flagged'], info['min_valid_beams'])}")
    lines.append("projected scan rows (per frame, the minimum v of the projected valid beams):")
    lines.append(f"  at the stored size: {_rows(info['scan_rows']['stored'])}")
    seqs = info["sequences"].values()
    if any(q["scan_rows"]["stored"]["size"] != q["scan_rows"]["paper"]["size"] for q in seqs):
        lines.append(f"  at {size_text(PAPER_SIZE)}:         {_rows(info['scan_rows']['paper'])}")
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

