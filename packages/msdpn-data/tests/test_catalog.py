"""Dataset-name resolution: paths, the cached synthetic stores, real datasets and errors."""

from __future__ import annotations

from pathlib import Path

import pytest
from msdpn_core.errors import MsdpnError
from msdpn_data.catalog import (
    REAL_DATASETS,
    SYNTHETIC_PRESETS,
    DatasetNotFoundError,
    UnknownDatasetError,
    known_datasets,
    open_dataset,
    resolve_dataset,
    synthetic_config,
    synthetic_store_path,
)
from msdpn_data.store import open_store
from msdpn_data.synthetic.generate import (
    GENERATOR_VERSION,
    SequenceRenderer,
    declare_sequence,
    open_writer,
    plan_sequences,
)
from msdpn_data.testing.stores import make_store

TINY = {"frames": 4, "test_frames": 2, "width": 40, "height": 30, "min_length": 2, "max_length": 3}


@pytest.fixture()
def cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    folder = tmp_path / "cache"
    monkeypatch.setenv("MSDPN_CACHE", str(folder))
    return folder


def test_an_existing_path_is_returned_as_is(tmp_path: Path) -> None:
    path = tmp_path / "mine.h5"
    path.write_bytes(b"")
    assert resolve_dataset(path) == path
    assert resolve_dataset(str(path)) == path


def test_synthetic_is_generated_once_into_the_cache(cache: Path) -> None:
    path = resolve_dataset("synthetic", progress=False, **TINY)
    config = synthetic_config("synthetic", **TINY)
    assert path == cache / f"synthetic-indoor-v{GENERATOR_VERSION}-{config.digest()}.h5"
    assert len(open_store(path)) == 6
    stamp = path.stat().st_mtime_ns
    assert resolve_dataset("synthetic", **TINY) == path
    assert path.stat().st_mtime_ns == stamp  # reused, not regenerated
    other = resolve_dataset("synthetic", progress=False, **(TINY | {"seed": 1}))
    assert other != path and other.parent == cache


def test_interrupted_synthetic_generation_resumes(cache: Path) -> None:
    config = synthetic_config("synthetic", **TINY)
    path = synthetic_store_path(config)
    path.parent.mkdir(parents=True)
    plan = plan_sequences(config)[0]
    with pytest.raises(KeyboardInterrupt), open_writer(config, path) as writer:
        r = SequenceRenderer(config, plan)
        declare_sequence(writer, r)
        f = r.render(0)
        writer.add_frame(plan.name, key=f.key, rgb=f.rgb, depth=f.depth, scan=f.scan,
                         timestamp=f.timestamp, split=plan.split)
        raise KeyboardInterrupt
    assert not path.exists()
    assert resolve_dataset("synthetic", progress=False, **TINY) == path
    store = open_store(path)
    assert len(store) == 6
    assert (store[0].rgb == f.rgb).all()


def test_named_synthetic_presets() -> None:
    quick = SYNTHETIC_PRESETS["synthetic-quick"]
    assert (quick.frames, quick.test_frames, quick.width, quick.height) == (600, 100, 304, 228)
    assert SYNTHETIC_PRESETS["synthetic"].frames == 2000
    assert SYNTHETIC_PRESETS["synthetic-street"].family == "street"
    assert synthetic_store_path(quick) != synthetic_store_path(SYNTHETIC_PRESETS["synthetic"])


@pytest.mark.parametrize("name", sorted(REAL_DATASETS))
def test_missing_real_dataset_says_how_to_create_it(name: str, tmp_path: Path,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("MSDPN_DATA_ROOT", str(tmp_path / "env-root"))
    with pytest.raises(DatasetNotFoundError) as err:
        resolve_dataset(name)
    message = str(err.value)
    assert "\n" not in message
    assert f"msdpn-data convert {name} SOURCE --out {tmp_path / 'env-root' / f'{name}.h5'}" in message
    with pytest.raises(DatasetNotFoundError, match=str(tmp_path / "arg-root")):
        resolve_dataset(name, data_root=tmp_path / "arg-root")
    (tmp_path / "arg-root").mkdir()
    (tmp_path / "arg-root" / f"{name}.h5").write_bytes(b"")
    assert resolve_dataset(name.upper(), data_root=tmp_path / "arg-root") == tmp_path / "arg-root" / f"{name}.h5"


def test_default_data_root_is_in_home(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.delenv("MSDPN_DATA_ROOT", raising=False)
    monkeypatch.setenv("HOME", str(tmp_path))
    with pytest.raises(DatasetNotFoundError, match=str(tmp_path / "msdpn-data" / "kitti.h5")):
        resolve_dataset("kitti")


def test_unknown_name_lists_every_known_dataset() -> None:
    with pytest.raises(UnknownDatasetError) as err:
        resolve_dataset("imagenet")
    message = str(err.value)
    assert isinstance(err.value, MsdpnError) and "\n" not in message
    for name in known_datasets():
        assert name in message
    assert "msdpn-data convert nclt SOURCE" in message


def test_bad_overrides_are_refused(cache: Path) -> None:
    with pytest.raises(UnknownDatasetError, match="framez"):
        resolve_dataset("synthetic", framez=3)
    with pytest.raises(UnknownDatasetError, match="only to synthetic"):
        resolve_dataset("kitti", frames=3)
    with pytest.raises(MsdpnError, match="family"):
        resolve_dataset("synthetic", family="forest")


def test_known_datasets_cover_presets_and_real_ones() -> None:
    names = known_datasets()
    assert set(names) == set(SYNTHETIC_PRESETS) | set(REAL_DATASETS)
    assert "generated on first use" in names["synthetic"]
    assert "msdpn-data convert kaist" in names["kaist"]


def test_identity_follows_the_frames_a_view_serves(tmp_path: Path) -> None:
    plain = open_dataset(make_store(tmp_path / "a.h5", frames=4)).identity
    again = open_dataset(make_store(tmp_path / "b.h5", frames=4)).identity
    assert plain == again  # the content, not the path
    # the same frames with every scan flagged (181 beams < 200): other frames for the views
    flagged = open_dataset(make_store(tmp_path / "c.h5", frames=4, min_valid_beams=200)).identity
    assert flagged["content"] == plain["content"] and flagged != plain
