"""The dataset catalogue: what ``--dataset NAME`` means everywhere a dataset is accepted.

- an existing path is a store, used as it is; but a bare name that is also a known dataset
  name (``kitti`` with a folder ``./kitti`` of raw data beside you) is the dataset, since a
  folder that is not a store cannot be what was meant; if ``./kitti`` looks like a store (a
  file, or a folder with ``zarr.json``) the name is refused, naming both candidates. Write
  ``./kitti`` (a path with a folder in it, or a ``Path``) to mean the path;
- ``synthetic`` (and the other names in :data:`SYNTHETIC_PRESETS`) is generated on first use
  into the cache folder (``$MSDPN_CACHE``, default ``~/.cache/msdpn``), under a file name keyed
  by the generator configuration's hash and the generator version, and reused afterwards; an
  interrupted generation resumes on the next use (the store writer keeps its partial work);
- ``kitti``, ``kitti-dc``, ``nclt``, ``kaist`` are ``<data root>/<name>.h5``, where the data root is the
  argument, else ``$MSDPN_DATA_ROOT``, else ``~/msdpn-data``; they are converted once by the
  user with ``msdpn-data convert``.

:func:`open_dataset` resolves a name or path once into a
:class:`~msdpn_data.handle.DatasetHandle`, the one way a dataset travels past the command line.
"""

from __future__ import annotations

import dataclasses
import os
import time
from collections.abc import Callable
from pathlib import Path

from msdpn_core.errors import MsdpnError

from msdpn_data.handle import DatasetHandle
from msdpn_data.store import Store, StoreError, open_store
from msdpn_data.synthetic.generate import GENERATOR_VERSION, SynthConfig, write_synthetic

#: Named synthetic configurations.
SYNTHETIC_PRESETS: dict[str, SynthConfig] = {
    "synthetic": SynthConfig(),
    "synthetic-quick": SynthConfig(frames=600, test_frames=100),
    "synthetic-street": SynthConfig(family="street"),
}

#: Real datasets: name -> (what it is, the command that creates its store; {path} = the store).
REAL_DATASETS: dict[str, tuple[str, str]] = {
    "kitti": ("KITTI odometry / raw, 2D scans sliced from the Velodyne",
              "msdpn-data convert kitti SOURCE --out {path}"),
    "kitti-dc": ("KITTI depth completion benchmark, annotated ground truth, velodyne_raw and 2D slices",
                 "msdpn-data convert kitti-dc SOURCE --out {path}"),
    "nclt": ("NCLT (Michigan North Campus), Ladybug3 camera + Hokuyo 2D laser",
             "msdpn-data convert nclt SOURCE --out {path}"),
    "kaist": ("KAIST RGBD-scan, RealSense D435i + Hokuyo UST-20LX",
              "msdpn-data convert kaist SOURCE --out {path}"),
}


class UnknownDatasetError(MsdpnError):
    """A dataset name that is neither a path, a synthetic preset nor a known real dataset."""


class DatasetNotFoundError(MsdpnError):
    """A known real dataset whose store has not been converted yet."""


class AmbiguousDatasetError(MsdpnError):
    """A bare dataset name that is also a store here: which one is meant is not clear."""


def cache_dir() -> Path:
    """Where generated synthetic stores live: ``$MSDPN_CACHE`` or ``~/.cache/msdpn``."""
    return Path(os.environ.get("MSDPN_CACHE") or Path.home() / ".cache" / "msdpn").expanduser()


def data_root_dir(root: str | Path | None = None) -> Path:
    """Where converted real stores live: ``root``, else ``$MSDPN_DATA_ROOT``, else ``~/msdpn-data``."""
    return Path(root or os.environ.get("MSDPN_DATA_ROOT") or Path.home() / "msdpn-data").expanduser()


def known_datasets() -> dict[str, str]:
    """Every dataset name with a one-line description (and, for real ones, how to create it)."""
    out = {}
    for name, cfg in SYNTHETIC_PRESETS.items():
        out[name] = (f"synthetic {cfg.family}, {cfg.frames} train + {cfg.test_frames} test frames at "
                     f"{cfg.width}x{cfg.height}, generated on first use")
    for name, (what, command) in REAL_DATASETS.items():
        out[name] = f"{what}; create with: {command.format(path=f'<data root>/{name}.h5')}"
    return out


def synthetic_config(name: str = "synthetic", **overrides: object) -> SynthConfig:
    """The configuration of a synthetic preset, with fields replaced by ``overrides``."""
    unknown = sorted(set(overrides) - set(SynthConfig.field_names()))
    if unknown:
        raise UnknownDatasetError(f"unknown synthetic option(s) {', '.join(unknown)}; "
                                  f"known: {', '.join(SynthConfig.field_names())}")
    return dataclasses.replace(SYNTHETIC_PRESETS[name], **overrides)


def synthetic_store_path(config: SynthConfig, cache: str | Path | None = None) -> Path:
    """The cache file of a configuration: ``synthetic-<family>-v<version>-<hash>.h5``."""
    folder = Path(cache).expanduser() if cache is not None else cache_dir()
    return folder / f"synthetic-{config.family}-v{GENERATOR_VERSION}-{config.digest()}.h5"


def resolve_dataset(name_or_path: str | Path, *, data_root: str | Path | None = None,
                    progress: bool | None = None, workers: int = 1,
                    echo: Callable[[str], None] | None = None, **synth_overrides: object) -> Path:
    """The store path for a dataset name or path, generating a synthetic one if needed.

    Args:
        name_or_path: an existing store path, or a name from :func:`known_datasets`.
        data_root: folder of the converted real stores (see :func:`data_root_dir`).
        progress: progress bar while generating (``None``: only on a terminal).
        workers: rendering processes while generating.
        echo: where a line goes before and after generating (say, stderr when no progress bar
            shows: a first synthetic dataset takes minutes).
        **synth_overrides: :class:`SynthConfig` fields replacing the preset's (synthetic only),
            e.g. ``frames=100, seed=3``; they change the cache file name.

    Raises:
        DatasetNotFoundError: a real dataset that has not been converted (says how to).
        UnknownDatasetError: neither a path nor a known name (lists the names).
        AmbiguousDatasetError: a bare known name that is also a store here (names both).
    """
    return _locate(name_or_path, data_root, progress, workers, echo, synth_overrides)[0]


def _locate(name_or_path: str | Path, data_root: str | Path | None, progress: bool | None, workers: int,
            echo: Callable[[str], None] | None,
            synth_overrides: dict[str, object]) -> tuple[Path, Store | None, str]:
    """``(store path, the store if it was opened to check it, label)`` of
    :func:`resolve_dataset`; the label is the catalogue name, or the file name of a path."""
    path = Path(name_or_path).expanduser()
    name = str(name_or_path)
    key = name.lower()
    if path.exists() and not (_is_bare(name_or_path) and key in known_datasets()):
        return path, None, path.stem
    if path.exists() and _looks_like_store(path):
        where = _store_of(key, data_root)
        raise AmbiguousDatasetError(
            f"{name}: both the store ./{name} here and the dataset {key} ({where}); write ./{name} "
            f"for the store here, or move it, to use the dataset"
        )
    if key in SYNTHETIC_PRESETS:
        config = synthetic_config(key, **synth_overrides)
        store = synthetic_store_path(config)
        opened = _opened_if_complete(store)
        if opened is None:
            store.parent.mkdir(parents=True, exist_ok=True)
            total = config.frames + config.test_frames
            if echo:
                echo(f"{key}: generating {total} frames into {store} ({workers} process(es), minutes the first time)")
            start = time.perf_counter()
            summary = write_synthetic(config, store, progress=progress, workers=workers)
            if echo:
                echo(f"{key}: {summary['written']} frames generated in {time.perf_counter() - start:.0f} s")
        return store, opened, key
    if synth_overrides:
        raise UnknownDatasetError(f"synthetic options ({', '.join(sorted(synth_overrides))}) "
                                  f"apply only to synthetic datasets, not {name!r}")
    if key in REAL_DATASETS:
        store = data_root_dir(data_root) / f"{key}.h5"
        if store.exists():
            return store, None, key
        command = REAL_DATASETS[key][1].format(path=store)
        raise DatasetNotFoundError(f"{store}: the {key} store does not exist; create it with: {command}")
    choices = "; ".join(f"{n} ({d})" for n, d in known_datasets().items())
    raise UnknownDatasetError(f"{name}: neither an existing store nor a known dataset; known: {choices}")


def _is_bare(name_or_path: str | Path) -> bool:
    """A string with no folder in it (``kitti``, not ``./kitti`` nor ``~/kitti``): a name first."""
    return isinstance(name_or_path, str) and Path(name_or_path).name == name_or_path and name_or_path[:1] != "~"


def _looks_like_store(path: Path) -> bool:
    """A file (HDF5, or anything a user may have meant as a store) or a zarr folder."""
    return path.is_file() or (path / "zarr.json").is_file()


def _store_of(key: str, data_root: str | Path | None) -> str:
    """Where the catalogue keeps the dataset ``key``, for a message."""
    if key in REAL_DATASETS:
        return str(data_root_dir(data_root) / f"{key}.h5")
    return f"generated into {cache_dir()}"


def _opened_if_complete(store: Path) -> Store | None:
    """``store``, opened, when it is complete; ``None`` when it is missing or unfinished (an
    unfinished one resumes when written again)."""
    if not store.exists():
        return None
    try:
        return open_store(store)
    except StoreError:
        return None


def open_dataset(dataset: str | Path | DatasetHandle, *, data_root: str | Path | None = None,
                 workers: int | None = None, progress: bool | None = None,
                 echo: Callable[[str], None] | None = None) -> DatasetHandle:
    """Resolve a dataset name or store path (:func:`resolve_dataset`) into a handle, its store
    opened (once) so that a missing, foreign or incomplete one fails here; a handle is returned
    as it is.

    Args:
        workers: rendering processes if a synthetic dataset must be generated first (default:
            every core this process may use; the frames do not depend on it).
        progress: as :func:`resolve_dataset`'s.
        echo: as :func:`resolve_dataset`'s.
    """
    if isinstance(dataset, DatasetHandle):
        return dataset
    workers = workers or max(1, len(os.sched_getaffinity(0)))
    path, store, label = _locate(dataset, data_root, progress, workers, echo, {})
    return DatasetHandle(path, label=label, store=store or open_store(path))
