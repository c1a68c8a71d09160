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



def real_hokuyo_bags() -> list:
    """A ``pytest.param`` for each real Hokuyo bag: the committed excerpt (24 scans, in
    msdpn-data's test data) and all 243 scans of the shared recording, skipped, saying so, where
    the shared data folder is absent."""
    import pytest
    from msdpn_data.testing.bags import HOKUYO_EXCERPT, REAL_HOKUYO

    shared = shared_data_dir(Path(__file__))
    excerpt = Path(__file__).resolve().parents[4] / "packages" / "msdpn-data" / "tests" / "data" / HOKUYO_EXCERPT
    return [pytest.param(excerpt, id="committed-excerpt"),
            pytest.param(shared / REAL_HOKUYO if shared else None, id="shared-243-scans",
                         marks=pytest.mark.skipif(shared is None, reason="no shared real data folder"))]
