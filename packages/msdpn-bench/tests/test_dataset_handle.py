"""One dataset handle: a whole experiment opens the store file once per process, and a handle
travels into loader processes and through pickle, each process opening its own file."""

from __future__ import annotations

import collections
import pickle
from collections.abc import Iterator
from pathlib import Path

import h5py
import pytest
from click.testing import CliRunner
from msdpn_bench.cli import main
from msdpn_data.catalog import open_dataset
from msdpn_data.views import DepthView

pytestmark = pytest.mark.usefixtures("one_thread")

#: msdpn at 32x48, one step of 4 frames per run
TINY = ("data.size=[32, 48]", "optim.batch_size=4", "optim.epochs=1", "data.max_train_frames=4",
        "data.num_workers=0", "data.augment=false")


@pytest.fixture()
def opens(monkeypatch: pytest.MonkeyPatch) -> Iterator[collections.Counter]:
    """Every ``h5py.File`` opened in this process, counted by path."""
    counts: collections.Counter = collections.Counter()
    real = h5py.File.__init__

    def counting(self: h5py.File, name: object, *args: object, **kwargs: object) -> None:
        counts[str(name)] += 1
        real(self, name, *args, **kwargs)

    monkeypatch.setattr(h5py.File, "__init__", counting)
    yield counts


def test_a_whole_compare_opens_the_store_once(tiny_store: Path, tmp_path: Path, opens: collections.Counter) -> None:
    args = ["compare", "--dataset", str(tiny_store), "--preset", "quick", "--out", str(tmp_path / "out"),
            "--no-progress", *[a for s in TINY for a in ("--set", s)]]
    for what in ("trained", "every run and evaluation reused"):
        opens.clear()
        res = CliRunner().invoke(main, args)
        assert res.exit_code == 0, res.output
        assert opens[str(tiny_store)] == 1, what  # 3 runs x (train, evaluate, picture) + the handle


def test_a_handle_is_pickled_without_its_file(tiny_store: Path, opens: collections.Counter) -> None:
    handle = open_dataset(tiny_store)
    view = DepthView(handle, split="test", size=(24, 32))
    first = view[0]["gt"]
    copy = pickle.loads(pickle.dumps(view))  # what a spawned loader worker receives
    assert (copy[0]["gt"] == first).all()
    assert opens[str(tiny_store)] == 2  # the handle's, then the copy's own
    assert handle.identity == pickle.loads(pickle.dumps(handle)).identity
