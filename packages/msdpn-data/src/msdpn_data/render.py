"""Rendering one rig's frames into a model's inputs, with no store involved.

A :class:`FrameRenderer` holds one rig (camera, laser-to-camera transform, gravity) and a
:class:`RenderSpec`, the render settings (input method, crop, size, scan dropout, augmentation,
seed), checked once when the spec is made. Every sample is produced in one camera geometry, the
*sample geometry*: the rig's camera cropped (:meth:`PinholeCamera.crop`), resized
(:meth:`PinholeCamera.resize`) and, for training, zoomed, rotated about the optical axis and
mirrored (:mod:`msdpn_data.augment`):

- ``rgb``: the image resampled (area-averaged, then bilinear if augmented);
- ``gt``: the ground truth resampled by nearest neighbour, never interpolated;
- ``proj_d``: the (dropped-out) scan projected with the final intrinsics and extrinsics, or with
  ``lines`` N lines of the sequence's multi-line LiDAR instead (:mod:`msdpn_data.lines`);
- ``ref_d``: ``reference_depth`` of the same scan in the same geometry, joined across the beams
  dropout removed (``DropoutConfig.bridge``).

Scan dropout is drawn from ``(dropout.seed, frame index)``, augmentation from
``(seed, epoch, frame index)``, so a frame renders the same whatever order frames come in.
:class:`~msdpn_data.views.DepthView` keeps one renderer per sequence of a store;
``msdpn-bench predict`` uses one directly on a robot's image, scan and rig file.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import cv2
import numpy as np
import torch
from msdpn_core.camera import PinholeCamera, size_text
from msdpn_core.dropout import decimate_scan, random_beam_dropout
from msdpn_core.errors import MsdpnError
from msdpn_core.inputs import INPUT_METHODS, InputMethod
from msdpn_core.lines import LINE_PROTOCOLS, LineProtocolError
from msdpn_core.projection import projected_depth_batch
from msdpn_core.reference import scan_depth_images_batch
from msdpn_core.scan import LaserScan
from msdpn_core.transform import RigidTransform

from msdpn_data.augment import (
    Augmentation,
    AugmentConfig,
    SampleGeometry,
    augmented_geometry,
    draw_augmentation,
    jitter_colour,
)
from msdpn_data.depth_encoding import decode_depth
from msdpn_data.lines import LidarRig, LineInput
from msdpn_data.resample import (
    area_reduce,
    invert_affine,
    pixel_map,
    reduction,
    warp_linear,
    warp_nearest,
)

DROPOUT_MODES = ("random", "decimate")
#: sparse-to-dense's KITTI crop (rows 130-370, columns 10-1210) followed by its centre crop to
#: 228x912, as one crop ``(top, left, height, width)`` of a 375x1242 image.
KITTI_CROP = (136, 154, 228, 912)
KITTI_IMAGE_SIZE = (375, 1242)
#: The KITTI depth completion benchmark's crop (val_selection_cropped): the bottom 352 rows and
#: the middle 1216 columns, ``(H, W)``.
KITTI_DC_SIZE = (352, 1216)
#: The crop presets a spec's ``crop`` may name.
CROP_PRESETS = ("kitti", "kitti-dc", "centre")

#: The identity, shared: evaluation renders return it for every frame (Augmentation is frozen).
_NO_AUGMENTATION = Augmentation()

#: ``images(k) -> (rgb, depth)`` of the k-th frame of a batch, read when it is rendered.
ImageSource = Callable[[int], tuple[np.ndarray, np.ndarray]]
#: ``lidar(k) -> (lidar_depth, lidar_ring or None)`` of the k-th frame of a batch (``--lines``).
LidarSource = Callable[[int], tuple[np.ndarray, np.ndarray | None]]


class ViewError(MsdpnError, ValueError):
    """Bad render or view options: the message names the store or file they were used on."""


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
            as the scan of a sparser sensor would be joined (the default; the paper's Fig. 5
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


def kitti_dc_crop(height: int, width: int) -> tuple[int, int, int, int] | None:
    """The ``crop="kitti-dc"`` preset: the benchmark's crop of val_selection_cropped, the bottom
    :data:`KITTI_DC_SIZE` rows and the middle columns, so that a full KITTI frame (train and val
    drives) and an already cropped one give the same pixels; ``None`` for an image smaller than
    the crop. ``(top, left, height, width)``, pixels."""
    h, w = KITTI_DC_SIZE
    if height < h or width < w:
        return None
    return height - h, (width - w) // 2, h, w


def centre_crop(height: int, width: int, size: tuple[int, int] | None) -> tuple[int, int, int, int] | None:
    """The ``crop="centre"`` preset: the largest centred box of an ``height x width`` image with
    the aspect ratio of the output ``size`` ``(H, W)``, so that resizing never squashes; ``None``
    (no crop) without an output size. ``(top, left, height, width)``, pixels."""
    if size is None:
        return None
    out_h, out_w = size
    h, w = (height, round(height * out_w / out_h)) if width * out_h > height * out_w else (round(width * out_h / out_w), width)
    h, w = min(h, height), min(w, width)
    return (height - h) // 2, (width - w) // 2, h, w


@dataclass(frozen=True)
class RenderSpec:
    """What a view or renderer renders with, checked once when made.

    Attributes:
        input_method: ``"rgb"``, ``"proj-d"`` or ``"ref-d"``; decides ``sample["depth"]``.
        size: output ``(H, W)`` pixels after the crop; ``None`` keeps the crop's (or image's).
        crop: ``(top, left, height, width)`` in image pixels, applied before resizing;
            ``"kitti"`` for sparse-to-dense's KITTI crop (:func:`kitti_crop`, use it with
            ``size=(228, 912)`` or ``None``); ``"centre"`` for the largest centred box with the
            output's aspect ratio (:func:`centre_crop`); ``"kitti-dc"`` for the KITTI depth
            completion benchmark's crop (:func:`kitti_dc_crop`); ``None``: none. Whether a box
            fits is checked against each rig's images.
        dropout: scan dropout, deterministic per frame.
        augment: training augmentation, or ``None`` (evaluation: samples never change).
        seed: augmentation seed; frame ``i`` in epoch ``e`` draws from ``(seed, e, i)``.
        ref_max_gap: ``max_gap`` of :func:`msdpn_core.reference.reference_depth`, metres.
        lines: ``proj_d`` holds N lines of each sequence's multi-line LiDAR instead of the 2D
            scan (:mod:`msdpn_data.lines`); ``None``, the default, is the paper's 2D scan. Not
            with ``ref-d`` (it extrudes one scan line), nor with scan dropout (which thins the
            2D scan that the lines replace).
        line_protocol: which N lines (:data:`msdpn_core.lines.LINE_PROTOCOLS`); ``None``:
            ``rings``, the true rings, refused by a sequence whose rings are unknown.
    """

    input_method: InputMethod = "ref-d"
    size: tuple[int, int] | None = (228, 304)
    crop: tuple[int, int, int, int] | str | None = None
    dropout: DropoutConfig = DropoutConfig()
    augment: AugmentConfig | None = None
    seed: int = 0
    ref_max_gap: float = 0.3
    lines: int | None = None
    line_protocol: str | None = None

    def __post_init__(self) -> None:
        if self.input_method not in INPUT_METHODS:
            raise ViewError(f"unknown input method {self.input_method!r}; use one of {', '.join(INPUT_METHODS)}")
        if int(self.seed) != self.seed or self.seed < 0:
            raise ViewError(f"seed must be a non-negative integer, got {self.seed}")
        if not isinstance(self.dropout, DropoutConfig):
            raise ViewError(f"dropout must be a DropoutConfig, got {type(self.dropout).__name__}")
        if self.augment is not None and not isinstance(self.augment, AugmentConfig):
            raise ViewError(f"augment must be an AugmentConfig or None, got {type(self.augment).__name__}")
        # whole numbers as ints, sequences as tuples: a spec compares and hashes by value
        object.__setattr__(self, "size", _check_size(self.size))
        object.__setattr__(self, "crop", _check_crop(self.crop))
        object.__setattr__(self, "seed", int(self.seed))
        object.__setattr__(self, "ref_max_gap", float(self.ref_max_gap))
        self._check_lines()

    def _check_lines(self) -> None:
        """Refuse lines that no rig could render (each rig checks its own LiDAR)."""
        if self.line_protocol is not None and self.line_protocol not in LINE_PROTOCOLS:
            raise ViewError(f"unknown line protocol {self.line_protocol!r}; use one of {', '.join(LINE_PROTOCOLS)}")
        if self.lines is None:
            if self.line_protocol is not None:
                raise ViewError(f"line_protocol {self.line_protocol!r} needs lines (--lines N)")
            return
        if isinstance(self.lines, bool) or int(self.lines) != self.lines or self.lines < 1:
            raise ViewError(f"lines must be a positive whole number, got {self.lines!r}")
        object.__setattr__(self, "lines", int(self.lines))
        if self.input_method == "ref-d":
            raise ViewError(f"--lines {self.lines} replaces the 2D scan by N lines of a multi-line LiDAR, "
                            "which ref-d (one scan line extruded along gravity) cannot take; use proj-d")
        d = self.dropout
        if d.keep_ratio < 1 or d.mode != "random":
            raise ViewError(f"--lines {self.lines} replaces the 2D scan, which scan dropout thins; "
                            "leave the dropout at its default (keep_ratio 1)")

    @classmethod
    def given(cls, where: Path | str, spec: RenderSpec | None, options: dict[str, Any]) -> RenderSpec:
        """``spec``, or else the spec made of its fields given as keywords (``options``), for a
        view or renderer of ``where``: the ViewError of a bad option names ``where``."""
        if spec is None:
            try:
                return cls(**options)
            except ViewError as err:
                raise ViewError(f"{where}: {err}") from None
        if options:
            raise ViewError(f"{where}: give a spec or its fields ({', '.join(options)}), not both")
        if not isinstance(spec, RenderSpec):
            raise ViewError(f"{where}: spec must be a RenderSpec, got {type(spec).__name__}")
        return spec


def _check_size(size: Any) -> tuple[int, int] | None:
    """A spec's ``size`` as ``(H, W)`` ints, or ``None``."""
    if size is None:
        return None
    try:
        h, w = (int(s) for s in size)
    except (TypeError, ValueError):
        raise ViewError(f"size must be (height, width) or None, got {size!r}") from None
    if h <= 0 or w <= 0 or (h, w) != tuple(size):
        raise ViewError(f"size must be two positive whole pixel counts, got {size!r}")
    return h, w


def _check_crop(crop: Any) -> tuple[int, int, int, int] | str | None:
    """A spec's ``crop`` as ``(top, left, height, width)`` ints, a preset's name, or ``None``;
    whether a box fits each rig's images is checked when its renderer is made."""
    if crop is None:
        return None
    if isinstance(crop, str):
        if crop not in CROP_PRESETS:
            raise ViewError(f"unknown crop preset {crop!r}; use {', '.join(map(repr, CROP_PRESETS))} or "
                            f"(top, left, height, width)")
        return crop
    try:
        top, left, h, w = (int(c) for c in crop)
    except (TypeError, ValueError):
        raise ViewError(f"crop must be (top, left, height, width), {', '.join(map(repr, CROP_PRESETS))} "
                        f"or None, got {crop!r}") from None
    if (top, left, h, w) != tuple(crop) or h <= 0 or w <= 0:
        raise ViewError(f"crop must be whole pixels with positive size, got {crop!r}")
    return top, left, h, w


@dataclass(frozen=True, eq=False)
class _Geometry:
    """What every frame of the rig shares, computed once.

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

    aug: Augmentation
    geo: SampleGeometry  # the rig's own (one shared object) or a moved one
    gt_map: np.ndarray  # (2, 3) sample pixels -> source depth pixels


class FrameRenderer:
    """Renders the frames of one rig for one input method.

    Args:
        camera: the rig's camera, the size of the images it will be given.
        laser_to_camera: laser-frame points to camera-frame points.
        gravity: ``(3,)`` unit vector pointing down, in the laser frame.
        spec: what the frames are rendered with (input method, size, crop, dropout, ...).
        lidar: the rig's multi-line LiDAR, where it has one; ``spec.lines`` needs it.
        where: named in error messages (a store's or rig file's path).
        name: the sequence (or frame) the rig belongs to, named in error messages.
        **options: instead of ``spec``, its fields (``input_method="proj-d", size=None, ...``),
            made into one :class:`RenderSpec`.

    A sample is a dict: ``rgb`` ``(3, H, W)`` uint8, 0-255 (the models take it divided by 255,
    in ``[0, 1]``); ``depth`` ``(1, H, W)`` float32 metres, the method's input (zeros for
    ``rgb``), the same tensor as ``proj_d`` or ``ref_d``; ``proj_d`` ``(1, H, W)`` metres, the
    projected scan (or the kept lines);
    ``ref_d`` ``(1, H, W)`` metres (``ref-d`` only); ``gt`` ``(1, H, W)`` float32 metres, 0 = no
    ground truth; ``mask`` ``(1, H, W)`` bool, ``gt > 0``; ``meta``: what the caller passed.
    """

    def __init__(
        self,
        camera: PinholeCamera,
        laser_to_camera: RigidTransform,
        gravity: Sequence[float] | np.ndarray = (0.0, 0.0, -1.0),
        spec: RenderSpec | None = None,
        *,
        lidar: LidarRig | None = None,
        where: Path | str = "frame renderer",
        name: str = "",
        **options: Any,
    ) -> None:
        self.spec = RenderSpec.given(where, spec, options)
        self._geometry = self._rig_geometry(camera, laser_to_camera, gravity, where, name)
        self._where = where
        self._lines: LineInput | None = None
        if self.spec.lines is not None:
            try:
                self._lines = LineInput(self.spec.lines, self.spec.line_protocol, lidar, camera, where, name)
            except LineProtocolError as exc:
                raise ViewError(str(exc)) from None

    @property
    def camera(self) -> PinholeCamera:
        """The sample camera without augmentation (after crop and resize)."""
        return self._geometry.base.camera

    def augmentation(self, frame_index: int, epoch: int = 0) -> Augmentation:
        """The augmentation frame ``frame_index`` gets in ``epoch`` (identity if none)."""
        spec = self.spec
        if spec.augment is None:
            return _NO_AUGMENTATION
        rng = np.random.default_rng([spec.seed, int(epoch), int(frame_index)])
        return draw_augmentation(spec.augment, rng)

    def sample_geometry(self, frame_index: int, epoch: int = 0) -> SampleGeometry:
        """The camera, extrinsics and gravity frame ``frame_index`` is rendered in, in ``epoch``."""
        return self._plan(frame_index, epoch).geo

    def render(self, rgb: np.ndarray, depth: np.ndarray, scan: LaserScan, *, index: int = 0,
               epoch: int = 0, meta: dict[str, Any] | None = None, lidar_depth: np.ndarray | None = None,
               lidar_ring: np.ndarray | None = None) -> dict[str, Any]:
        """The sample of one frame.

        Args:
            rgb: ``(H0, W0, 3)`` uint8 RGB of the rig camera's size.
            depth: ``(H0, W0)`` ground truth: float32 metres, or the store's integer
                millimetres; 0 = none.
            scan: the frame's 2D scan.
            index: the frame's number (seeds its dropout and augmentation).
            epoch: the training epoch (seeds the augmentation).
            meta: returned as ``sample["meta"]`` (default ``{"index": index}``).
            lidar_depth: ``(H0, W0)`` metres, the frame's LiDAR depth image (``spec.lines``).
            lidar_ring: ``(H0, W0)`` uint8, its rings where known.
        """
        lidar = None if lidar_depth is None else (lambda _: (lidar_depth, lidar_ring))
        return self.render_many([scan], [index], lambda _: (rgb, depth), [meta or {"index": int(index)}],
                                epoch=epoch, lidar=lidar)[0]

    def render_many(self, scans: Sequence[LaserScan], indices: Sequence[int], images: ImageSource,
                    metas: Sequence[dict[str, Any]], *, epoch: int = 0,
                    lidar: LidarSource | None = None) -> list[dict[str, Any]]:
        """``[render(...) for each frame]``, faster: the scans of the frames that share a sample
        geometry (all of them, unless augmentation moves it) are encoded in one batched call,
        then each frame's images are read with ``images(k)`` and resampled in turn, while they
        are still in the CPU's cache. With ``spec.lines``, ``lidar(k)`` gives each frame's LiDAR
        image, whose kept lines are ``proj_d``."""
        plans = [self._plan(i, epoch) for i in indices]
        if self._lines is None:
            encoded = self._encode_scans(scans, indices, plans)
        else:
            encoded = self._encode_lines(self._lines, len(scans), plans, lidar)
        return [self._sample(*images(k), metas[k], plans[k], *encoded[k]) for k in range(len(scans))]

    # ------------------------------------------------------------------ internals

    def _plan(self, frame_index: int, epoch: int) -> _Plan:
        seq = self._geometry
        aug = self.augmentation(frame_index, epoch)
        if not aug.moves_geometry:
            return _Plan(aug, seq.base, seq.gt_map)
        geo = augmented_geometry(seq.base, aug, divide_depth=self.spec.augment.divide_depth_by_scale)
        return _Plan(aug, geo, invert_affine(pixel_map(seq.source, geo.camera, geo.camera_map)))

    def _encode_scans(
        self, scans: Sequence[LaserScan], indices: Sequence[int], plans: list[_Plan]
    ) -> list[tuple[np.ndarray, np.ndarray | None]]:
        """``(proj-d, ref-d or None)`` of each frame, after dropout; one batched call per sample
        geometry."""
        spec, dropout = self.spec, self.spec.dropout
        groups: dict[int, list[int]] = {}
        for k, plan in enumerate(plans):
            groups.setdefault(id(plan.geo), []).append(k)
        out: list[Any] = [None] * len(scans)
        for members in groups.values():
            geo = plans[members[0]].geo
            batch, bridges = [], []
            for k in members:
                scan, dropped = dropout.drop(scans[k], indices[k])
                if geo.mirrored:  # mirroring reverses the beams
                    scan, dropped = scan.mirrored(), dropped[::-1]
                batch.append(scan)
                bridges.append(dropped if dropout.bridge and dropout.keep_ratio < 1 else None)
            if spec.input_method == "ref-d":
                proj, ref = scan_depth_images_batch(
                    batch, geo.camera, geo.laser_to_camera, gravity=geo.gravity, max_gap=spec.ref_max_gap,
                    bridges=bridges,
                )
            else:
                proj, ref = projected_depth_batch(batch, geo.camera, geo.laser_to_camera), None
            for j, k in enumerate(members):
                out[k] = (proj[j], None if ref is None else ref[j])
        return out

    def _encode_lines(self, lines: LineInput, count: int, plans: list[_Plan],
                      lidar: LidarSource | None) -> list[tuple[np.ndarray, None]]:
        """``(the kept lines in the sample geometry, None)`` of each frame."""
        out = []
        for k in range(count):
            depth, ring = (None, None) if lidar is None else lidar(k)
            if depth is None:
                raise ViewError(f"{self._where}: --lines {lines.lines} needs each frame's LiDAR depth image")
            out.append((lines.depth(depth, ring, plans[k].geo), None))
        return out

    def _sample(self, rgb: np.ndarray, depth: np.ndarray, meta: dict[str, Any], plan: _Plan,
                proj: np.ndarray, ref: np.ndarray | None) -> dict[str, Any]:
        """One sample from a frame's images and its encoded scan."""
        seq = self._geometry
        aug, geo, gt_map = plan
        size = seq.base.camera.size
        rgb = area_reduce(rgb, seq.region, seq.reduced)
        if aug.moves_geometry:
            rgb = warp_linear(rgb, invert_affine(pixel_map(seq.reduced_camera, geo.camera, geo.camera_map)), size)
        elif seq.rgb_map is not None:
            rgb = warp_linear(rgb, seq.rgb_map, size, replicate=True)
        # Nearest neighbour commutes with the decoding, so the store's millimetres are decoded
        # at the output pixels only.
        gt = warp_nearest(depth, gt_map, size)
        if np.issubdtype(gt.dtype, np.integer):
            gt = decode_depth(gt)
        elif gt.dtype != np.float32:
            gt = gt.astype(np.float32)
        if geo.depth_factor != 1.0:
            f = np.float32(geo.depth_factor)
            gt, proj = gt * f, proj * f
            ref = None if ref is None else ref * f
        sample: dict[str, Any] = {"rgb": _rgb_tensor(rgb, aug)}
        proj_t = _depth_tensor(proj)
        # The input is the same tensor as proj_d or ref_d: collation copies it anyway, and a
        # clone would be a sixth of the sample's bytes again.
        method = self.spec.input_method
        if method == "rgb":
            sample["depth"] = torch.zeros_like(proj_t)
        elif method == "proj-d":
            sample["depth"] = proj_t
        else:
            sample["depth"] = sample["ref_d"] = _depth_tensor(ref)
        sample["proj_d"] = proj_t
        sample["gt"] = _depth_tensor(gt)
        sample["mask"] = torch.from_numpy(gt > 0)[None]  # numpy compares faster than torch here
        sample["meta"] = meta
        return sample

    def _rig_geometry(self, source: PinholeCamera, laser_to_camera: RigidTransform,
                      gravity: Sequence[float] | np.ndarray, where: Path | str, name: str) -> _Geometry:
        size = self.spec.size
        box = _resolve_crop(self.spec.crop, source, size, where, name)
        camera = source
        if box is not None:
            top, left, h, w = box
            camera = camera.crop(left, top, w, h)
        if size is not None:
            camera = camera.resize(size[1], size[0])
        base = SampleGeometry(camera=camera, laser_to_camera=laser_to_camera,
                              gravity=np.asarray(gravity, dtype=np.float64))
        region, reduced = reduction(box or (0, 0, source.height, source.width), camera.size)
        top, left, h, w = region
        reduced_camera = source.crop(left, top, w, h).resize(reduced[1], reduced[0])
        rgb_map = invert_affine(pixel_map(reduced_camera, camera))
        if reduced == camera.size and np.abs(rgb_map - np.eye(2, 3)).max() < 1e-9:
            rgb_map = None
        return _Geometry(source=source, region=region, reduced=reduced, reduced_camera=reduced_camera,
                         base=base, rgb_map=rgb_map, gt_map=invert_affine(pixel_map(source, camera)))


def _rgb_tensor(rgb: np.ndarray, aug: Augmentation) -> torch.Tensor:
    """``(H, W, 3)`` uint8 -> ``(3, H, W)`` uint8, colour-jittered if drawn.

    The sample keeps the bytes, a quarter of float32's to collate, pin and copy to the device,
    where the consumer makes them float (msdpn-bench's ``model_inputs``). Jitter works in float32
    ``[0, 1]`` and is rounded back to the nearest of the 256 levels.
    """
    if aug.jitters_colour:
        f = rgb.astype(np.float32)
        f *= np.float32(1 / 255)
        # x 255, rounded half to even, as uint8, in one pass (f is in [0, 1]: the absolute
        # value changes nothing): 3x faster than numpy's three
        rgb = cv2.convertScaleAbs(jitter_colour(f, aug), alpha=255.0)
    return torch.from_numpy(np.ascontiguousarray(rgb.transpose(2, 0, 1)))


def _depth_tensor(depth: np.ndarray) -> torch.Tensor:
    """``(H, W)`` metres -> ``(1, H, W)`` float32."""
    return torch.from_numpy(np.ascontiguousarray(depth, dtype=np.float32)[None])


def _resolve_crop(crop: tuple[int, int, int, int] | str | None, camera: PinholeCamera,
                  size: tuple[int, int] | None, where: Path | str, name: str) -> tuple[int, int, int, int] | None:
    """The crop box (a spec's checked crop) for one rig's images, checked against their size."""
    if crop == "kitti":
        return kitti_crop(camera.height, camera.width)
    if crop == "centre":
        return centre_crop(camera.height, camera.width, size)
    if crop is None:
        return None
    if crop == "kitti-dc":
        box = kitti_dc_crop(camera.height, camera.width)
        if box is None:
            of = f" of sequence {name!r}" if name else ""
            raise ViewError(f"{where}: crop 'kitti-dc' ({size_text(KITTI_DC_SIZE)}, HxW) does not fit the "
                            f"{size_text(camera.size)} images{of}")
        return box
    top, left, h, w = crop
    if top < 0 or left < 0 or top + h > camera.height or left + w > camera.width:
        of = f" of sequence {name!r}" if name else ""
        raise ViewError(
            f"{where}: crop (top={top}, left={left}, height={h}, width={w}) lies outside the "
            f"{size_text(camera.size)} (HxW) images{of}"
        )
    return top, left, h, w
