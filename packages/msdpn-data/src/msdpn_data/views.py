"""The training views: a torch Dataset over one split of a store.

A view keeps one :class:`~msdpn_data.render.FrameRenderer` per sequence of its split (each
sequence has its own rig), reads frames from the store and has them rendered: ``rgb``, ``gt``,
``proj_d`` and ``ref_d`` in one sample geometry, with scan dropout drawn from
``(dropout.seed, frame index)`` and augmentation from ``(seed, epoch, frame index)``, so a sample
depends neither on the order frames are read in nor on the number of DataLoader workers.
docs/concepts/views.md explains every option; :mod:`msdpn_data.render` how a frame is rendered.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.utils.data import Dataset

from msdpn_data.augment import Augmentation, AugmentConfig, SampleGeometry
from msdpn_data.handle import DatasetHandle
from msdpn_data.lines import LidarRig
from msdpn_data.render import (
    KITTI_CROP,
    DropoutConfig,
    FrameRenderer,
    RenderSpec,
    ViewError,
    kitti_crop,
)
from msdpn_data.store import Store

__all__ = ["KITTI_CROP", "AugmentConfig", "DepthView", "DropoutConfig", "RenderSpec", "ViewError", "kitti_crop"]


class DepthView(Dataset):
    """The frames of one split of a store, rendered for one input method.

    Args:
        path_or_store: a :class:`~msdpn_data.handle.DatasetHandle` (whose store the view
            reads, as every other user of the handle does), an opened ``Store``, or a store path
            (HDF5 file or zarr directory), made a handle at once.
        split: the split to serve, e.g. ``"train"`` or ``"test"``.
        spec: what the frames are rendered with (:class:`~msdpn_data.render.RenderSpec`: input
            method, size, crop in stored-image pixels, dropout, augmentation, seed, ref-d's
            ``max_gap``, N lines of a multi-line LiDAR instead of the 2D scan); every
            sequence's renderer shares it. The LiDAR's images are read only with ``lines``.
        include_flagged: keep the frames the store flags (too few valid beams); by default they
            are left out, with a warning that counts them.
        **options: instead of ``spec``, its fields (``input_method="ref-d", size=(228, 304),
            crop=None, dropout=..., augment=None, seed=0, ref_max_gap=0.3``), made into one spec;
            a bad one raises a ViewError naming the store before it is read.

    ``view[i]`` is a dict: ``rgb`` ``(3, H, W)`` uint8, 0-255 (a model takes it divided by 255,
    in ``[0, 1]``, converted after the copy to its device); ``depth`` ``(1, H, W)`` float32
    metres, the method's input (zeros for ``rgb``); ``proj_d`` ``(1, H, W)`` metres;
    ``ref_d`` ``(1, H, W)`` metres (``ref-d`` only); ``gt`` ``(1, H, W)`` float32 metres, 0 = no
    ground truth; ``mask`` ``(1, H, W)`` bool, ``gt > 0``; ``meta``: ``index`` (the frame's
    index in the store), ``sequence``, ``key``, ``split``, ``timestamp`` (seconds). ``depth``
    is the same tensor as ``proj_d`` or ``ref_d``. ``view.__getitems__(indices)``, which a
    DataLoader calls for each batch, returns the same samples as ``view[i]`` one by one, faster.
    """

    def __init__(
        self,
        path_or_store: DatasetHandle | Store | str | os.PathLike[str],
        split: str = "train",
        *,
        spec: RenderSpec | None = None,
        include_flagged: bool = False,
        **options: Any,
    ) -> None:
        self._own: DatasetHandle | None = None  # the handle made from a path, which the view closes
        if isinstance(path_or_store, str | os.PathLike):
            path_or_store = self._own = DatasetHandle(path_or_store)
        where = Path(getattr(path_or_store, "path", "<store>"))
        # before the store is opened: a bad option fails at once, whatever the store
        self.spec = RenderSpec.given(where, spec, options)
        if not isinstance(path_or_store, DatasetHandle | Store):
            raise ViewError(f"{where}: a view needs a store path or an opened Store (or a dataset handle), "
                            f"got {type(path_or_store).__name__}")
        store = path_or_store.store if isinstance(path_or_store, DatasetHandle) else path_or_store
        self.path = Path(store.path)
        self.split = split
        self._indices = _split_indices(store, split, self.path, include_flagged)
        #: Frames of the split left out because the store flags them (too few valid beams).
        self.left_out = int(np.count_nonzero(store.table.split == split)) - int(self._indices.size)
        used = np.unique(store.table.sequence_index[self._indices])
        names = list(store.sequences)
        self._renderers = {
            names[s]: FrameRenderer(info.camera, info.laser_to_camera, info.gravity, self.spec,
                                    lidar=LidarRig.of(info.lidar, info.lidar_to_camera), where=self.path,
                                    name=names[s])
            for s in used for info in (store.sequences[names[s]],)
        }
        # A shared scalar, so that set_epoch reaches persistent DataLoader workers too.
        self._epoch = torch.zeros((), dtype=torch.int64).share_memory_()
        # The Store opens its file lazily in each process: every DataLoader worker gets its own.
        self._store = store

    def close(self) -> None:
        """Close the store's file if the view opened it from a path; a handle or store given to
        the view stays open for whoever owns it."""
        if self._own is not None:
            self._own.close()

    # ------------------------------------------------------------------ Dataset protocol

    def __len__(self) -> int:
        return int(self._indices.size)

    def __getitem__(self, i: int) -> dict[str, Any]:
        return self.__getitems__([i])[0]

    def __getitems__(self, indices: Sequence[int]) -> list[dict[str, Any]]:
        """``[view[i] for i in indices]``, rendered together: what a DataLoader fetches for one
        batch (torch calls this instead of ``__getitem__`` when a dataset has it). The frames of
        one sequence are rendered by one batched call of its renderer
        (:meth:`FrameRenderer.render_many`), several times cheaper than one by one."""
        n = len(self)
        store, t = self._store, self._store.table
        frames = []
        for i in indices:
            if not -n <= i < n:
                raise IndexError(f"{self.path}: sample {i} out of range for the {n} frames of split {self.split!r}")
            frames.append(int(self._indices[i]))
        metas = [_meta(f, t.sequence[f], t.key[f], t.split[f], t.timestamp[f]) for f in frames]
        scans = [store.read(f, ("scan",))["scan"] for f in frames]

        def images(k: int) -> tuple[np.ndarray, np.ndarray]:
            d = store.read(frames[k], ("rgb", "depth_mm"))
            return d["rgb"], d["depth_mm"]

        def lidar(k: int) -> tuple[np.ndarray, np.ndarray | None]:
            d = store.read(frames[k], ("lidar_depth", "lidar_ring"))
            return d["lidar_depth"], d["lidar_ring"]

        return self._render_groups(metas, scans, images, lidar)

    def set_epoch(self, epoch: int) -> None:
        """Select the epoch whose augmentation ``view[i]`` draws (like DistributedSampler's)."""
        self._epoch.fill_(int(epoch))

    @property
    def frame_indices(self) -> np.ndarray:
        """``(N,)`` int64 store indices of the view's frames, in view order."""
        return self._indices.copy()

    # ------------------------------------------------------------------ rendering

    def renderer(self, sequence: str) -> FrameRenderer:
        """The renderer of ``sequence``'s frames."""
        try:
            return self._renderers[sequence]
        except KeyError:
            raise ViewError(f"{self.path}: sequence {sequence!r} is not in this view") from None

    def augmentation(self, frame_index: int) -> Augmentation:
        """The augmentation frame ``frame_index`` gets in the current epoch (identity if none):
        the same for every sequence, as it is drawn from ``(seed, epoch, frame_index)``."""
        return next(iter(self._renderers.values())).augmentation(frame_index, int(self._epoch))

    def sample_geometry(self, frame_index: int, sequence: str) -> SampleGeometry:
        """The camera, extrinsics and gravity frame ``frame_index`` is rendered in this epoch."""
        return self.renderer(sequence).sample_geometry(frame_index, int(self._epoch))

    def render(self, frame: Any) -> dict[str, Any]:
        """The sample of one frame given as arrays (a store ``Frame`` or anything alike).

        ``frame`` needs ``rgb`` ``(H0, W0, 3)`` uint8, ``depth`` ``(H0, W0)`` metres, ``scan``,
        ``index``, ``sequence``, ``key``, ``split`` and ``timestamp`` (and with ``lines``,
        ``lidar_depth`` and ``lidar_ring``); it is rendered in the geometry of its sequence in
        this view's store.
        """
        return self.render_many([frame])[0]

    def render_many(self, frames: Sequence[Any]) -> list[dict[str, Any]]:
        """``[view.render(f) for f in frames]``, with the scans encoded in batches like
        ``__getitems__``."""
        metas = [_meta(f.index, f.sequence, f.key, f.split, f.timestamp) for f in frames]
        return self._render_groups(metas, [f.scan for f in frames],
                                   lambda k: (frames[k].rgb, np.asarray(frames[k].depth, np.float32)),
                                   lambda k: (frames[k].lidar_depth, frames[k].lidar_ring))

    def _render_groups(self, metas: list[dict[str, Any]], scans: list[Any], images: Any,
                       lidar: Any) -> list[dict[str, Any]]:
        """Render each sequence's frames with its renderer, in one call per sequence; ``lidar(k)``
        is read only with ``lines``."""
        groups: dict[str, list[int]] = {}
        for k, meta in enumerate(metas):
            groups.setdefault(meta["sequence"], []).append(k)
        out: list[Any] = [None] * len(metas)
        epoch = int(self._epoch)
        for sequence, members in groups.items():
            if sequence not in self._renderers:
                raise ViewError(f"{self.path}: frame {metas[members[0]]['index']} is in sequence "
                                f"{sequence!r}, not in this view")
            rendered = self._renderers[sequence].render_many(
                [scans[k] for k in members], [metas[k]["index"] for k in members],
                lambda j, members=members: images(members[j]), [metas[k] for k in members], epoch=epoch,
                lidar=lambda j, members=members: lidar(members[j]))
            for k, sample in zip(members, rendered, strict=True):
                out[k] = sample
        return out


def _meta(index: int, sequence: str, key: str, split: str, timestamp: float) -> dict[str, Any]:
    """A sample's ``meta`` dict, in plain Python types (collation turns numbers into tensors)."""
    return {"index": int(index), "sequence": str(sequence), "key": str(key), "split": str(split),
            "timestamp": float(timestamp)}


#: Split names every store may use; asking for one the store has no frames of is "empty".
CONVENTIONAL_SPLITS = ("train", "val", "test")


def _split_indices(store: Any, split: str, where: Path, include_flagged: bool = False) -> np.ndarray:
    """``(N,)`` int64 store indices of ``split``'s frames, without the flagged ones unless
    ``include_flagged`` (a warning counts those left out); ViewError if unknown or empty."""
    present = {name: int(np.count_nonzero(store.table.split == name)) for name in store.split_names}
    have = ", ".join(f"{k} ({v} frames)" for k, v in present.items() if v) or "no frames at all"
    if not isinstance(split, str) or (split not in present and split not in CONVENTIONAL_SPLITS):
        raise ViewError(f"{where}: unknown split {split!r}; the store has {have}")
    indices = store.indices(split=split)
    flagged = store.table.flags[indices] != 0
    if flagged.any() and not include_flagged:
        indices = indices[~flagged]
        threshold = store.attrs["min_valid_beams"]
        warnings.warn(f"{where}: split {split!r}: left out {int(flagged.sum())} flagged frames (scans with "
                      f"fewer than {threshold} valid beams); include_flagged=True keeps them", stacklevel=3)
        if indices.size == 0:
            raise ViewError(f"{where}: every frame of split {split!r} is flagged (scans with fewer than "
                            f"{threshold} valid beams); include_flagged=True keeps them")
    if indices.size == 0:
        raise ViewError(f"{where}: split {split!r} is empty; the store has {have}")
    return indices.astype(np.int64)
