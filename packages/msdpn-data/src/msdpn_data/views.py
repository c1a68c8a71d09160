"""The training views: a torch Dataset over one split of a store.

A sample is rendered in one camera geometry, the *sample geometry*: the stored camera, cropped
(:meth:`PinholeCamera.crop`), resized (:meth:`PinholeCamera.resize`) and, for training, zoomed,
rotated about the optical axis and mirrored (:mod:`msdpn_data.augment`). Everything in a sample
is produced in that geometry:

- ``rgb``: the stored image resampled (area-averaged, then bilinear if augmented);
- ``gt``: the stored depth resampled by nearest neighbour, never interpolated;
- ``proj_d``: the (dropped-out) scan projected with the final intrinsics and extrinsics;
- ``ref_d``: ``reference_depth`` of the same scan in the same geometry, joined across the beams
  dropout removed (``DropoutConfig.bridge``).

Scan dropout is drawn from ``(dropout.seed, frame index)``, augmentation from
``(seed, epoch, frame index)``; neither depends on the order frames are read in or on the number
of DataLoader workers. docs/concepts/views.md explains every option.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import torch
from msdpn_core.camera import PinholeCamera
from msdpn_core.dropout import decimate_scan, random_beam_dropout
from msdpn_core.errors import MsdpnError
from msdpn_core.inputs import INPUT_METHODS
from msdpn_core.projection import projected_depth_batch
from msdpn_core.reference import scan_depth_images_batch
from msdpn_core.scan import LaserScan
from torch.utils.data import Dataset

from msdpn_data.augment import (
    Augmentation,
    AugmentConfig,
    SampleGeometry,
    augmented_geometry,
    draw_augmentation,
    jitter_colour,
)
from msdpn_data.resample import (
    area_reduce,
    invert_affine,
    pixel_map,
    reduction,
    warp_linear,
    warp_nearest,
)
from msdpn_data.store import Store, open_store
from msdpn_data.store.schema import decode_depth

DROPOUT_MODES = ("random", "decimate")
#: sparse-to-dense's KITTI crop (rows 130-370, columns 10-1210) followed by its centre crop to
#: 228x912, as one crop ``(top, left, height, width)`` of a 375x1242 image.
KITTI_CROP = (136, 154, 228, 912)
KITTI_IMAGE_SIZE = (375, 1242)

#: The identity, shared: evaluation views return it for every frame (Augmentation is frozen).
_NO_AUGMENTATION = Augmentation()

__all__ = ["AugmentConfig", "DepthView", "DropoutConfig", "ViewError", "kitti_crop"]


class ViewError(MsdpnError, ValueError):
    """Bad view options for a store: the message names the store's path."""


@dataclass(frozen=True)
class DropoutConfig:
    """Scan dropout, applied to every frame before any projection.

    Attributes:
        mode: ``"random"``: drop beams at random, keeping ``keep_ratio`` of them;
            ``"decimate"``: keep every k-th beam to emulate a sensor with ``target_increment``
            radians between beams, then (if ``keep_ratio < 1``) drop at random as well.
        keep_ratio: fraction of the valid beams kept by the random dropout, in ``[0, 1]``.
        target_increment: radians between beams after decimation (``"decimate"`` only).
        seed: the random dropout of frame ``i`` is seeded with ``(seed, i)``.
        bridge: ``ref-d`` joins the remaining beams across the ones the random dropout removed,
            as the scan of a sparser sensor would be joined (the default; the paper's Fig. 4
            study). ``False``: a dropped beam breaks the polyline like a no-return, so ``ref-d``
            keeps only about ``keep_ratio ** 2`` of its segments.
    """

    mode: str = "random"
    keep_ratio: float = 1.0
    target_increment: float | None = None
    seed: int = 0
    bridge: bool = True

    def __post_init__(self) -> None:
        if self.mode not in DROPOUT_MODES:
            raise ViewError(f"unknown dropout mode {self.mode!r}; use one of {', '.join(DROPOUT_MODES)}")
        if not (0 <= self.keep_ratio <= 1):
            raise ViewError(f"dropout keep_ratio must be in [0, 1], got {self.keep_ratio}")
        if self.mode == "decimate" and not (self.target_increment and self.target_increment > 0):
            raise ViewError(f"decimate dropout needs a positive target_increment, got {self.target_increment}")
        if int(self.seed) != self.seed or self.seed < 0:
            raise ViewError(f"dropout seed must be a non-negative integer, got {self.seed}")
        if not isinstance(self.bridge, bool):
            raise ViewError(f"dropout bridge must be True or False, got {self.bridge!r}")

    def apply(self, scan: LaserScan, frame_index: int) -> LaserScan:
        """The scan of frame ``frame_index`` after dropout (same for every call)."""
        return self.drop(scan, frame_index)[0]

    def drop(self, scan: LaserScan, frame_index: int) -> tuple[LaserScan, np.ndarray]:
        """:meth:`apply`, and ``(N,)`` bool of the result's beams the random dropout removed."""
        if self.mode == "decimate":
            scan = decimate_scan(scan, self.target_increment)
        if self.keep_ratio >= 1:
            return scan, np.zeros(len(scan), dtype=bool)
        kept = random_beam_dropout(scan, self.keep_ratio, (self.seed, int(frame_index)))
        return kept, scan.valid & ~kept.valid


def kitti_crop(height: int, width: int) -> tuple[int, int, int, int]:
    """The ``crop="kitti"`` preset for an image of ``height x width`` pixels.

    Every KITTI image (370-376 rows, 1224-1242 columns) holds sparse-to-dense's crop, so the
    pixel numbers :data:`KITTI_CROP` are used as they are; any other image gets them scaled by
    ``(height / 375, width / 1242)``.
    """
    if height >= 370 and width >= 1210:
        return KITTI_CROP
    sy, sx = height / KITTI_IMAGE_SIZE[0], width / KITTI_IMAGE_SIZE[1]
    top, left, h, w = KITTI_CROP
    return round(top * sy), round(left * sx), max(1, round(h * sy)), max(1, round(w * sx))


@dataclass(frozen=True, eq=False)
class _SequenceGeometry:
    """What every frame of one sequence shares, computed once.

    Colour goes source -> ``region`` averaged down to ``reduced`` (camera ``reduced_camera``)
    -> bilinear into the sample camera; depth goes source -> nearest into the sample camera.
    """

    source: PinholeCamera
    region: tuple[int, int, int, int]
    reduced: tuple[int, int]
    reduced_camera: PinholeCamera
    base: SampleGeometry
    rgb_map: np.ndarray | None  # (2, 3) base pixels -> reduced pixels; None: identity
    gt_map: np.ndarray  # (2, 3) base pixels -> source pixels


class _Plan(NamedTuple):
    """How one frame is rendered."""

    seq: _SequenceGeometry
    aug: Augmentation
    geo: SampleGeometry  # the sequence's own (one shared object) or a moved one
    gt_map: np.ndarray  # (2, 3) sample pixels -> stored depth pixels


class DepthView(Dataset):
    """The frames of one split of a store, rendered for one input method.

    Args:
        path_or_store: a store path (HDF5 file or zarr directory) or an opened ``Store``.
        split: the split to serve, e.g. ``"train"`` or ``"test"``.
        input_method: ``"rgb"``, ``"proj-d"`` or ``"ref-d"``; decides ``sample["depth"]``.
        size: output ``(H, W)`` pixels after the crop; ``None`` keeps the crop's (or image's)
            size.
        crop: ``(top, left, height, width)`` in stored-image pixels, applied before resizing;
            ``"kitti"`` for sparse-to-dense's KITTI crop (:func:`kitti_crop`, use it with
            ``size=(228, 912)`` or ``None``); ``None`` for the whole image.
        dropout: scan dropout, deterministic per frame.
        augment: training augmentation, or ``None`` (evaluation: the samples never change).
        seed: augmentation seed; frame ``i`` in epoch ``e`` draws from ``(seed, e, i)``.
        ref_max_gap: ``max_gap`` of :func:`msdpn_core.reference.reference_depth`, metres.

    ``view[i]`` is a dict: ``rgb`` ``(3, H, W)`` float32 in ``[0, 1]``; ``depth`` ``(1, H, W)``
    float32 metres, the method's input (zeros for ``rgb``); ``proj_d`` ``(1, H, W)`` metres;
    ``ref_d`` ``(1, H, W)`` metres (``ref-d`` only); ``gt`` ``(1, H, W)`` float32 metres, 0 = no
    ground truth; ``mask`` ``(1, H, W)`` bool, ``gt > 0``; ``meta``: ``index`` (the frame's
    index in the store), ``sequence``, ``key``, ``split``, ``timestamp`` (seconds). ``depth``
    is the same tensor as ``proj_d`` or ``ref_d``. ``view.__getitems__(indices)``, which a
    DataLoader calls for each batch, returns the same samples as ``view[i]`` one by one, faster.
    """

    def __init__(
        self,
        path_or_store: str | os.PathLike[str] | Any,
        split: str = "train",
        input_method: str = "ref-d",
        size: tuple[int, int] | None = (228, 304),
        crop: tuple[int, int, int, int] | str | None = None,
        dropout: DropoutConfig = DropoutConfig(),
        augment: AugmentConfig | None = None,
        seed: int = 0,
        ref_max_gap: float = 0.3,
    ) -> None:
        opened = isinstance(path_or_store, (str, os.PathLike))
        where = Path(path_or_store) if opened else Path(getattr(path_or_store, "path", "<store>"))
        if input_method not in INPUT_METHODS:
            raise ViewError(
                f"{where}: unknown input method {input_method!r}; use one of {', '.join(INPUT_METHODS)}"
            )
        if int(seed) != seed or seed < 0:
            raise ViewError(f"{where}: seed must be a non-negative integer, got {seed}")
        if not isinstance(dropout, DropoutConfig):
            raise ViewError(f"{where}: dropout must be a DropoutConfig, got {type(dropout).__name__}")
        if augment is not None and not isinstance(augment, AugmentConfig):
            raise ViewError(f"{where}: augment must be an AugmentConfig or None, got {type(augment).__name__}")
        if not opened and not isinstance(path_or_store, Store):
            raise ViewError(f"{where}: a view needs a store path or an opened Store, got {type(path_or_store).__name__}")
        store = open_store(where) if opened else path_or_store
        self.path = Path(store.path)
        self.split = split
        self.input_method = input_method
        self.size = _check_size(size, self.path)
        self.dropout = dropout
        self.augment = augment
        self.seed = int(seed)
        self.ref_max_gap = float(ref_max_gap)
        self._indices = _split_indices(store, split, self.path)
        used = np.unique(store.table.sequence_index[self._indices])
        names = list(store.sequences)
        self._geometry = {
            names[s]: self._sequence_geometry(names[s], store.sequences[names[s]], crop) for s in used
        }
        # A shared scalar, so that set_epoch reaches persistent DataLoader workers too.
        self._epoch = torch.zeros((), dtype=torch.int64).share_memory_()
        # The Store opens its file lazily in each process: every DataLoader worker gets its own.
        self._store = store

    # ------------------------------------------------------------------ Dataset protocol

    def __len__(self) -> int:
        return int(self._indices.size)

    def __getitem__(self, i: int) -> dict[str, Any]:
        return self.__getitems__([i])[0]

    def __getitems__(self, indices: Sequence[int]) -> list[dict[str, Any]]:
        """``[view[i] for i in indices]``, rendered together: what a DataLoader fetches for one
        batch (torch calls this instead of ``__getitem__`` when a dataset has it). Frames that
        share a sample geometry (every frame of a sequence, unless augmentation moves it) have
        their scans encoded in one batched call, several times cheaper than one by one."""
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

        return self._render_many(metas, scans, images, millimetres=True)

    def set_epoch(self, epoch: int) -> None:
        """Select the epoch whose augmentation ``view[i]`` draws (like DistributedSampler's)."""
        self._epoch.fill_(int(epoch))

    @property
    def frame_indices(self) -> np.ndarray:
        """``(N,)`` int64 store indices of the view's frames, in view order."""
        return self._indices.copy()

    # ------------------------------------------------------------------ rendering

    def augmentation(self, frame_index: int) -> Augmentation:
        """The augmentation frame ``frame_index`` gets in the current epoch (identity if none)."""
        if self.augment is None:
            return _NO_AUGMENTATION
        rng = np.random.default_rng([self.seed, int(self._epoch), int(frame_index)])
        return draw_augmentation(self.augment, rng)

    def render(self, frame: Any) -> dict[str, Any]:
        """The sample of one frame given as arrays (a store ``Frame`` or anything alike).

        ``frame`` needs ``rgb`` ``(H0, W0, 3)`` uint8, ``depth`` ``(H0, W0)`` metres, ``scan``,
        ``index``, ``sequence``, ``key``, ``split`` and ``timestamp``; it is rendered in the
        geometry of its sequence in this view's store.
        """
        return self.render_many([frame])[0]

    def render_many(self, frames: Sequence[Any]) -> list[dict[str, Any]]:
        """``[view.render(f) for f in frames]``, with the scans encoded in batches like
        ``__getitems__``."""
        metas = [_meta(f.index, f.sequence, f.key, f.split, f.timestamp) for f in frames]
        return self._render_many(
            metas, [f.scan for f in frames],
            lambda k: (frames[k].rgb, np.asarray(frames[k].depth, np.float32)), millimetres=False,
        )

    def _render_many(
        self,
        metas: list[dict[str, Any]],
        scans: list[LaserScan],
        images: Callable[[int], tuple[np.ndarray, np.ndarray]],
        *,
        millimetres: bool,
    ) -> list[dict[str, Any]]:
        """Samples of frames given by their metadata, scans and ``images(k)`` -> ``(rgb, depth)``
        (stored millimetres or metres). The scans are encoded first, all together; each frame's
        images are then loaded and resampled in turn, while they are still in the CPU's cache."""
        plans = [self._plan(meta) for meta in metas]
        encoded = self._encode_scans(scans, [meta["index"] for meta in metas], plans)
        return [
            self._sample(*images(k), metas[k], plans[k], *encoded[k], millimetres=millimetres)
            for k in range(len(metas))
        ]

    def _plan(self, meta: dict[str, Any]) -> _Plan:
        seq = self._geometry.get(meta["sequence"])
        if seq is None:
            raise ViewError(
                f"{self.path}: frame {meta['index']} is in sequence {meta['sequence']!r}, not in this view"
            )
        aug = self.augmentation(meta["index"])
        if not aug.moves_geometry:
            return _Plan(seq, aug, seq.base, seq.gt_map)
        geo = augmented_geometry(seq.base, aug, divide_depth=self.augment.divide_depth_by_scale)
        return _Plan(seq, aug, geo, invert_affine(pixel_map(seq.source, geo.camera, geo.camera_map)))

    def _encode_scans(
        self, scans: list[LaserScan], indices: list[int], plans: list[_Plan]
    ) -> list[tuple[np.ndarray, np.ndarray | None]]:
        """``(proj-d, ref-d or None)`` of each frame, after dropout; one batched call per sample
        geometry."""
        groups: dict[int, list[int]] = {}
        for k, plan in enumerate(plans):
            groups.setdefault(id(plan.geo), []).append(k)
        out: list[Any] = [None] * len(scans)
        for members in groups.values():
            geo = plans[members[0]].geo
            batch, bridges = [], []
            for k in members:
                scan, dropped = self.dropout.drop(scans[k], indices[k])
                if geo.mirrored:  # mirroring reverses the beams
                    scan, dropped = scan.mirrored(), dropped[::-1]
                batch.append(scan)
                bridges.append(dropped if self.dropout.bridge and self.dropout.keep_ratio < 1 else None)
            if self.input_method == "ref-d":
                proj, ref = scan_depth_images_batch(
                    batch, geo.camera, geo.laser_to_camera, gravity=geo.gravity, max_gap=self.ref_max_gap,
                    bridges=bridges,
                )
            else:
                proj, ref = projected_depth_batch(batch, geo.camera, geo.laser_to_camera), None
            for j, k in enumerate(members):
                out[k] = (proj[j], None if ref is None else ref[j])
        return out

    def _sample(
        self,
        rgb: np.ndarray,
        depth: np.ndarray,
        meta: dict[str, Any],
        plan: _Plan,
        proj: np.ndarray,
        ref: np.ndarray | None,
        *,
        millimetres: bool,
    ) -> dict[str, Any]:
        """One sample from a frame's images and its encoded scan."""
        seq, aug, geo, gt_map = plan
        size = seq.base.camera.size
        rgb = area_reduce(rgb, seq.region, seq.reduced)
        if aug.moves_geometry:
            rgb = warp_linear(rgb, invert_affine(pixel_map(seq.reduced_camera, geo.camera, geo.camera_map)), size)
        elif seq.rgb_map is not None:
            rgb = warp_linear(rgb, seq.rgb_map, size, replicate=True)
        # Nearest neighbour commutes with the decoding, so decode only the output pixels.
        gt = warp_nearest(depth, gt_map, size)
        if millimetres:
            gt = decode_depth(gt)
        if geo.depth_factor != 1.0:
            f = np.float32(geo.depth_factor)
            gt, proj = gt * f, proj * f
            ref = None if ref is None else ref * f
        sample: dict[str, Any] = {"rgb": _rgb_tensor(rgb, aug)}
        proj_t = _depth_tensor(proj)
        # The input is the same tensor as proj_d or ref_d: collation copies it anyway, and a
        # clone would be a sixth of the sample's bytes again.
        if self.input_method == "rgb":
            sample["depth"] = torch.zeros_like(proj_t)
        elif self.input_method == "proj-d":
            sample["depth"] = proj_t
        else:
            sample["depth"] = sample["ref_d"] = _depth_tensor(ref)
        sample["proj_d"] = proj_t
        sample["gt"] = _depth_tensor(gt)
        sample["mask"] = torch.from_numpy(gt > 0)[None]  # numpy compares faster than torch here
        sample["meta"] = meta
        return sample

    def sample_geometry(self, frame_index: int, sequence: str) -> SampleGeometry:
        """The camera, extrinsics and gravity frame ``frame_index`` is rendered in this epoch."""
        seq = self._geometry[sequence]
        aug = self.augmentation(frame_index)
        if not aug.moves_geometry:
            return seq.base
        return augmented_geometry(seq.base, aug, divide_depth=self.augment.divide_depth_by_scale)

    # ------------------------------------------------------------------ internals

    def _sequence_geometry(self, name: str, info: Any, crop: Any) -> _SequenceGeometry:
        source: PinholeCamera = info.camera
        box = _resolve_crop(crop, source, self.path, name)
        camera = source
        if box is not None:
            top, left, h, w = box
            camera = camera.crop(left, top, w, h)
        if self.size is not None:
            camera = camera.resize(self.size[1], self.size[0])
        base = SampleGeometry(
            camera=camera, laser_to_camera=info.laser_to_camera,
            gravity=np.asarray(info.gravity, dtype=np.float64),
        )
        region, reduced = reduction(box or (0, 0, source.height, source.width), camera.size)
        top, left, h, w = region
        reduced_camera = source.crop(left, top, w, h).resize(reduced[1], reduced[0])
        rgb_map = invert_affine(pixel_map(reduced_camera, camera))
        if reduced == camera.size and np.abs(rgb_map - np.eye(2, 3)).max() < 1e-9:
            rgb_map = None
        return _SequenceGeometry(
            source=source, region=region, reduced=reduced, reduced_camera=reduced_camera,
            base=base, rgb_map=rgb_map, gt_map=invert_affine(pixel_map(source, camera)),
        )


def _meta(index: int, sequence: str, key: str, split: str, timestamp: float) -> dict[str, Any]:
    """A sample's ``meta`` dict, in plain Python types (collation turns numbers into tensors)."""
    return {"index": int(index), "sequence": str(sequence), "key": str(key), "split": str(split),
            "timestamp": float(timestamp)}


def _rgb_tensor(rgb: np.ndarray, aug: Augmentation) -> torch.Tensor:
    """``(H, W, 3)`` uint8 -> ``(3, H, W)`` float32 in ``[0, 1]``, colour-jittered if drawn."""
    if aug.jitters_colour:
        f = rgb.astype(np.float32)
        f *= np.float32(1 / 255)
        f = jitter_colour(f, aug).transpose(2, 0, 1)
    else:  # transposing the bytes, not the floats, moves a quarter of the data
        f = rgb.transpose(2, 0, 1).astype(np.float32, order="C")
        f *= np.float32(1 / 255)
    return torch.from_numpy(np.ascontiguousarray(f))


def _depth_tensor(depth: np.ndarray) -> torch.Tensor:
    """``(H, W)`` metres -> ``(1, H, W)`` float32."""
    return torch.from_numpy(np.ascontiguousarray(depth, dtype=np.float32)[None])


def _check_size(size: Any, where: Path) -> tuple[int, int] | None:
    if size is None:
        return None
    try:
        h, w = (int(s) for s in size)
    except (TypeError, ValueError):
        raise ViewError(f"{where}: size must be (height, width) or None, got {size!r}") from None
    if h <= 0 or w <= 0 or (h, w) != tuple(size):
        raise ViewError(f"{where}: size must be two positive whole pixel counts, got {size!r}")
    return h, w


def _resolve_crop(
    crop: Any, camera: PinholeCamera, where: Path, sequence: str
) -> tuple[int, int, int, int] | None:
    """The crop box for one sequence's images, checked against their size."""
    if crop is None:
        return None
    if isinstance(crop, str):
        if crop != "kitti":
            raise ViewError(f"{where}: unknown crop preset {crop!r}; use 'kitti' or (top, left, height, width)")
        return kitti_crop(camera.height, camera.width)
    try:
        top, left, h, w = (int(c) for c in crop)
    except (TypeError, ValueError):
        raise ViewError(f"{where}: crop must be (top, left, height, width), 'kitti' or None, got {crop!r}") from None
    if (top, left, h, w) != tuple(crop) or h <= 0 or w <= 0:
        raise ViewError(f"{where}: crop must be whole pixels with positive size, got {crop!r}")
    if top < 0 or left < 0 or top + h > camera.height or left + w > camera.width:
        raise ViewError(
            f"{where}: crop (top={top}, left={left}, height={h}, width={w}) lies outside the "
            f"{camera.width}x{camera.height} images of sequence {sequence!r}"
        )
    return top, left, h, w


#: Split names every store may use; asking for one the store has no frames of is "empty".
CONVENTIONAL_SPLITS = ("train", "val", "test")


def _split_indices(store: Any, split: str, where: Path) -> np.ndarray:
    """``(N,)`` int64 store indices of ``split``'s frames; ViewError if unknown or empty."""
    present = {name: int(np.count_nonzero(store.table.split == name)) for name in store.split_names}
    have = ", ".join(f"{k} ({v} frames)" for k, v in present.items() if v) or "no frames at all"
    if not isinstance(split, str) or (split not in present and split not in CONVENTIONAL_SPLITS):
        raise ViewError(f"{where}: unknown split {split!r}; the store has {have}")
    indices = store.indices(split=split)
    if indices.size == 0:
        raise ViewError(f"{where}: split {split!r} is empty; the store has {have}")
    return indices.astype(np.int64)
