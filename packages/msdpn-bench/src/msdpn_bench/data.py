"""From a dataset name or path and a run configuration to stores and views.

Named datasets (``synthetic``, ``kitti``, ``nclt``, ``kaist``, ...) resolve through
:func:`msdpn_data.datasets.resolve_dataset` under the data root: the ``--data-root`` flag, else
``$MSDPN_DATA_ROOT``. A path is used as it is.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path
from typing import Any

from msdpn_data.datasets import resolve_dataset
from msdpn_data.store import open_store
from msdpn_data.views import AugmentConfig, DepthView, DropoutConfig

from msdpn_bench.config import RunConfig
from msdpn_bench.metrics import check_units


def resolve(dataset: str | Path, data_root: str | Path | None = None) -> Path:
    """The store path of ``dataset`` (a name or a path); builds ``synthetic`` on first use."""
    # generating uses every core: the frames do not depend on the number of workers
    workers = max(1, len(os.sched_getaffinity(0)))
    return Path(resolve_dataset(str(dataset), data_root=data_root, workers=workers))


def identity(path: str | Path) -> dict[str, Any]:
    """What makes a store's content unique: name, frames, splits and a hash of every frame's
    checksum, so a cache keyed on it survives a move but not a change of the data."""
    store = open_store(path)
    try:
        digest = hashlib.sha256()
        for name in sorted(store.sequences):
            digest.update(name.encode())
            digest.update(store.checksums(name).tobytes())
        return {"dataset": store.attrs["dataset"], "frames": len(store),
                "splits": list(store.split_names), "content": digest.hexdigest()[:16]}
    finally:
        store.close()


def store_facts(path: str | Path) -> dict[str, Any]:
    """``dataset`` name and ``depth_units`` (``"mm"`` or ``"m"``) of a store."""
    store = open_store(path)
    try:
        return {"dataset": store.attrs["dataset"], "depth_units": check_units(store.attrs["depth_units"])}
    finally:
        store.close()


def dropout_config(cfg: RunConfig, keep_ratio: float | None = None) -> DropoutConfig:
    """The run's scan dropout, optionally with another keep ratio (the dropout sweep)."""
    d = cfg["data"]
    ratio = float(d["keep_ratio"] if keep_ratio is None else keep_ratio)
    return DropoutConfig(mode=d["dropout_mode"], keep_ratio=ratio, seed=int(cfg["seed"]),
                         bridge=bool(d.get("dropout_bridge", True)))  # checkpoints from before the key


def view(cfg: RunConfig, path: str | Path, split: str, *, train: bool,
         dropout: DropoutConfig | None = None) -> DepthView:
    """The view of ``split`` the run trains (``train=True``: augmented) or evaluates on."""
    d = cfg["data"]
    crop = d["crop"]
    crop = tuple(crop) if isinstance(crop, list) else crop
    return DepthView(
        path, split=split, input_method=cfg["input_method"], size=cfg.size, crop=crop,
        dropout=dropout or dropout_config(cfg),
        augment=AugmentConfig() if (train and d["augment"]) else None,
        seed=int(cfg["seed"]),
    )
