"""Where the shared real recordings are (``../shared/data``, see its README): the KITTI frames
of :mod:`msdpn_test_helpers.sweeps` and the Hokuyo bag of :mod:`msdpn_data.testing.bags`."""

from __future__ import annotations

import os
from pathlib import Path


def shared_data_dir(start: Path) -> Path | None:
    """The shared real-data folder: ``$MSDPN_SHARED_DATA``, else ``<repository root>/../shared/data``
    (the repository root: the nearest folder above ``start`` holding ``.git``); ``None`` if absent."""
    env = os.environ.get("MSDPN_SHARED_DATA")
    if env:
        return Path(env) if Path(env).is_dir() else None
    root = next((p for p in Path(start).resolve().parents if (p / ".git").exists()), None)
    cand = root.parent / "shared" / "data" if root is not None else None
    return cand if cand is not None and cand.is_dir() else None
