"""The KAIST RGBD-scan folder layout (RealSense colour + aligned depth, Hokuyo scans) into the store.

The dataset has no known public release format, so msdpn defines one (docs/datasets/kaist.md)::

    SOURCE/rig.yaml                     msdpn rig file: intrinsics, size, laser_to_camera, laser
    SOURCE/splits.txt                   optional: "SCENE SPLIT" lines
    SOURCE/[SPLIT/]SCENE/               one sequence; SPLIT folders (train, val, test) also set it
        rig.yaml                        optional, overrides SOURCE/rig.yaml for this scene
        timestamps.csv                  "name,timestamp": image stem, seconds
        rgb/NAME.png (or .jpg)          colour
        depth/NAME.png                  uint16 millimetres aligned to rgb, 0 = no value
        scans.csv | scans.npy           one scan per row: timestamp (s), then the ranges (m)
"""

from __future__ import annotations

import fnmatch
from collections.abc import Callable
from contextlib import ExitStack
from dataclasses import dataclass, replace
from functools import partial
from pathlib import Path

import numpy as np
from msdpn_core.calibration import Rig, read_rig
from msdpn_core.camera import size_text
from msdpn_core.errors import CalibrationError

from msdpn_data.converters.jobs import FrameJob, SequenceJob, SourceFrame
from msdpn_data.converters.matching import match_nearest
from msdpn_data.files import (
    EmptyScanError,
    MissingSourceError,
    SourceFormatError,
    TruncatedFileError,
    read_color_image,
    read_depth_png,
    require_dir,
    require_file,
)

SPLIT_FOLDERS = ("train", "val", "test")
DEPTH_RANGE = (0.1, 10.0)  # metres: the D435i's useful range indoors


@dataclass(frozen=True)
class KaistOptions:
    """Options of a KAIST conversion (they become the store's ``options``)."""

    scenes: tuple[str, ...] = ()
    split: dict[str, str] | None = None
    tolerance: float = 0.0125
    depth_range: tuple[float, float] = DEPTH_RANGE

    def as_options(self) -> dict[str, object]:
        return {"scenes": list(self.scenes), "split": dict(sorted((self.split or {}).items())),
                "tolerance_s": self.tolerance, "depth_range": list(self.depth_range)}


def find_scenes(source: Path) -> dict[str, tuple[Path, str | None]]:
    """``{scene: (folder, split from its SPLIT folder or None)}``: every folder holding ``rgb/``."""
    found: dict[str, tuple[Path, str | None]] = {}
    for parent, split in [(source, None)] + [(source / s, s) for s in SPLIT_FOLDERS]:
        if not parent.is_dir():
            continue
        for d in sorted(p for p in parent.iterdir() if (p / "rgb").is_dir()):
            if d.name in found:
                raise SourceFormatError(d, f"scene {d.name} also found at {found[d.name][0]}")
            found[d.name] = (d, split)
    return found


def read_splits_file(path: Path) -> dict[str, str]:
    """``splits.txt``: one ``SCENE SPLIT`` per line; ``#`` starts a comment."""
    out = {}
    for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        words = line.split("#", 1)[0].split()
        if not words:
            continue
        if len(words) != 2:
            raise SourceFormatError(f"{path}:{n}", f"expected 'SCENE SPLIT', got {line.strip()!r}")
        out[words[0]] = words[1]
    return out


def read_timestamps(path: Path) -> tuple[list[str], np.ndarray]:
    """``timestamps.csv`` -> image stems and ``(N,)`` float64 seconds."""
    require_file(path, "timestamps.csv")
    lines = [ln for ln in path.read_text(encoding="utf-8").splitlines() if ln.strip()]
    if not lines or [c.strip() for c in lines[0].split(",")] != ["name", "timestamp"]:
        raise SourceFormatError(path, "first line must be the header 'name,timestamp'")
    names, times = [], []
    for n, line in enumerate(lines[1:], 2):
        parts = [c.strip() for c in line.split(",")]
        try:
            if len(parts) != 2:
                raise ValueError
            names.append(parts[0])
            times.append(float(parts[1]))
        except ValueError:
            raise SourceFormatError(f"{path}:{n}", f"expected 'name,seconds', got {line!r}") from None
    if not names:
        raise SourceFormatError(path, "no frames listed")
    if len(set(names)) != len(names):
        raise SourceFormatError(path, "an image name is listed twice")
    return names, np.asarray(times, dtype=np.float64)


def read_scans(folder: Path, beams: int) -> tuple[Path, np.ndarray, np.ndarray]:
    """``scans.npy`` (float64 ``(N, 1 + beams)``) or ``scans.csv`` (the same, comma separated).

    Returns:
        The file, ``(N,)`` float64 seconds and ``(N, beams)`` float32 ranges in metres.
    """
    npy, csv = folder / "scans.npy", folder / "scans.csv"
    if npy.is_file():
        path = npy
        try:
            table = np.load(npy, allow_pickle=False)
        except (ValueError, EOFError, OSError) as exc:
            raise TruncatedFileError(npy, f"not a complete .npy array ({exc})") from None
    elif csv.is_file():
        path = csv
        table = _read_scan_csv(csv, beams)
    else:
        raise MissingSourceError(csv, "scans not found (scans.csv or scans.npy)")
    if table.size == 0:
        raise EmptyScanError(path, "holds no scan")
    if table.ndim != 2 or table.shape[1] != beams + 1:
        raise CalibrationError(path, f"scans have {table.shape[-1] - 1 if table.ndim == 2 else '?'} "
                               f"ranges per row, the rig's laser has {beams} beams (plus the timestamp "
                               f"column)", key="laser.beams")
    return path, table[:, 0].astype(np.float64), table[:, 1:].astype(np.float32)


def _read_scan_csv(path: Path, beams: int) -> np.ndarray:
    text = path.read_text(encoding="ascii", errors="replace")
    rows = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    if not rows:
        return np.zeros((0, beams + 1))
    counts = np.array([r.count(",") + 1 for r in rows])
    bad = np.flatnonzero(counts != beams + 1)
    if bad.size:
        i = int(bad[0])
        cls = TruncatedFileError if i == len(rows) - 1 and not text.endswith("\n") else CalibrationError
        problem = (f"row {i + 1} has {counts[i]} values, expected {beams + 1} (timestamp + the rig's "
                   f"{beams} beams)")
        raise cls(path, problem + (": the file is cut short" if cls is TruncatedFileError else ""))
    try:
        return np.array([r.split(",") for r in rows], dtype=np.float64)
    except ValueError:
        raise SourceFormatError(path, "a value is not a number") from None


def _image_file(rgb_dir: Path, name: str) -> Path:
    for ext in (".png", ".jpg", ".jpeg"):
        if (rgb_dir / (name + ext)).is_file():
            return rgb_dir / (name + ext)
    raise MissingSourceError(rgb_dir / f"{name}.png", "listed in timestamps.csv but not found")


def _loader(image: Path, depth: Path, ranges: np.ndarray, rig: Rig, rig_path: Path,
            depth_range: tuple[float, float]) -> Callable[[], SourceFrame]:
    def load() -> SourceFrame:
        rgb = read_color_image(image)
        d = read_depth_png(depth)
        cam = rig.camera
        for path, shape in ((image, rgb.shape[:2]), (depth, d.shape)):
            if shape != cam.size:
                raise CalibrationError(path, f"image is {size_text(shape)} but the rig's camera "
                                       f"({rig_path}) is {size_text(cam.size)} (HxW)")
        d[(d < depth_range[0]) | (d > depth_range[1])] = 0.0
        return SourceFrame(rgb, d, rig.laser.scan(ranges))

    return load


def _split_of(scene: str, folder_split: str | None, split_file: dict[str, str],
              override: dict[str, str] | None) -> str | None:
    for table in (override or {}, split_file):
        if scene in table:
            return table[scene]
        hit = next((v for k, v in table.items() if "*" in k and fnmatch.fnmatch(scene, k)), None)
        if hit is not None:
            return hit
    return folder_split


def kaist_jobs(source: Path, options: KaistOptions) -> tuple[list[SequenceJob], list[str]]:
    """One job per scene, and notes for the summary."""
    source = require_dir(Path(source).resolve(), "KAIST source")
    scenes = find_scenes(source)
    if not scenes:
        raise MissingSourceError(source, "no scene folder (a folder holding rgb/) found")
    chosen = list(options.scenes) or list(scenes)
    missing = [s for s in chosen if s not in scenes]
    if missing:
        raise MissingSourceError(source / missing[0], "scene not found")
    splits_txt = source / "splits.txt"
    split_file = read_splits_file(splits_txt) if splits_txt.is_file() else {}
    jobs, notes = [], []
    for name in chosen:
        folder, folder_split = scenes[name]
        split = _split_of(name, folder_split, split_file, options.split)
        if split is None:
            raise MissingSourceError(folder, "scene has no split: list it in splits.txt, put it under "
                                     "train/ or test/, or give --split")
        rig_path = folder / "rig.yaml" if (folder / "rig.yaml").is_file() else source / "rig.yaml"
        rig = read_rig(require_file(rig_path, "rig file rig.yaml"))
        rgb_dir = require_dir(folder / "rgb", "rgb")
        depth_dir = require_dir(folder / "depth", "depth")
        names, t_img = read_timestamps(folder / "timestamps.csv")
        scan_file, t_scan, ranges = read_scans(folder, rig.laser.beams)
        images = [_image_file(rgb_dir, n) for n in names]
        h, w = read_color_image(images[0]).shape[:2]
        if (w, h) != (rig.camera.width, rig.camera.height):
            raise CalibrationError(rig_path, f"camera is {size_text(rig.camera.size)} but "
                                   f"{images[0]} is {size_text((h, w))} (HxW)", key="camera")
        scan_i = match_nearest(t_img, t_scan, options.tolerance)
        frames = []
        for n, img, t, si in zip(names, images, t_img.tolist(), scan_i, strict=True):
            depth = depth_dir / f"{n}.png"
            if si < 0:
                frames.append(FrameJob(n, t, skip_reason=f"no scan within {options.tolerance * 1e3:g} ms"))
            elif not depth.is_file():
                frames.append(FrameJob(n, t, skip_reason="no depth image"))
            else:
                frames.append(FrameJob(n, t, _loader(img, depth, ranges[si], rig, rig_path, options.depth_range)))
        jobs.append(SequenceJob(
            name=name, split=split, camera=rig.camera, laser_to_camera=rig.laser_to_camera, frames=frames,
            gravity=tuple(float(x) for x in rig.gravity),  # type: ignore[arg-type]
            provenance={"dataset": "kaist", "sources": [str(folder)], "rig": str(rig_path),
                        "scans": str(scan_file)},
            reopen=partial(_reopen, source, options, name),
        ))
    return jobs, notes


def _reopen(source: Path, options: KaistOptions, scene: str, _stack: ExitStack) -> SequenceJob:
    """The job of ``scene`` alone, built again (in a conversion worker)."""
    return kaist_jobs(source, replace(options, scenes=(scene,)))[0][0]
