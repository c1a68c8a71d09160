"""Shared fixtures: tiny real stores written with msdpn_data.testing.stores.make_store."""

from __future__ import annotations

from pathlib import Path

import pytest
from msdpn_data.testing.stores import make_store

#: A run small enough for a test: the example plugin's U-Net at 48x64, 2 steps per epoch.
TINY = ("model=example-unet", "data.size=[48, 64]", "optim.batch_size=4", "data.num_workers=0",
        "data.augment=true", "optim.lr=1e-3")


@pytest.fixture(scope="session")
def tiny() -> list[str]:
    """``--set`` overrides of a tiny run (the quick preset with the example U-Net at 48x64)."""
    return list(TINY)


@pytest.fixture(scope="session")
def tiny_store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """16 frames (8 train, 8 test) of 48x64 in two sequences."""
    return make_store(tmp_path_factory.mktemp("store") / "tiny.h5", frames=8, sequences=2,
                      size=(48, 64))
