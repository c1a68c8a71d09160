"""Synthetic sequences: configuration, the split plan, frame rendering, and writing a store.

Everything is drawn from ``numpy.random.default_rng([seed, family, split, scene, purpose, ...])``
so each scene, each sequence's rig and each frame's noise has its own stream: a frame comes out
byte-identical whatever else was generated before it, which is what lets an interrupted run
resume frame by frame. Train and test scenes come from separate streams, so no scene is in both
splits, and changing the number of train frames leaves the test split unchanged.
"""

from __future__ import annotations

import hashlib
import json
import shlex
from collections import deque
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, fields
from functools import cached_property
from multiprocessing import get_context
from pathlib import Path

import numpy as np
from msdpn_core.camera import keeps_aspect, size_text
from msdpn_core.errors import MsdpnError
from msdpn_core.scan import LaserScan
from msdpn_core.transform import RigidTransform, rotation_from_rpy
from tqdm import tqdm

from msdpn_data import __version__
from msdpn_data.store import StoreWriter
from msdpn_data.synthetic import rig as rigmod
from msdpn_data.synthetic.builder import Scene
from msdpn_data.synthetic.raycast import cast_camera, cast_rays, surface_at
from msdpn_data.synthetic.scenes import DEPTH_RANGE, DEPTH_UNITS, FAMILIES, SCENE_FAMILIES
from msdpn_data.synthetic.sensor_noise import realsense_like
from msdpn_data.synthetic.shading import albedo, expose, irradiance, sky_color

#: Bumped whenever the same configuration would produce different data or another store layout.
GENERATOR_VERSION = 2  # 2: the HDF5 store keeps strings and numbers as native attributes
#: Seconds between frames (the robot's images after de-duplication, like the paper's dataset).
FRAME_PERIOD = 0.2

_SPLITS = {"train": 0, "test": 1}
_PURPOSE = {"lengths": 0, "scene": 1, "rig": 2, "frame": 3}


class SynthConfigError(MsdpnError):
    """A synthetic-data option is out of range."""


@dataclass(frozen=True)
class SynthConfig:
    """What determines a synthetic dataset; equal configs give byte-identical stores.

    Attributes:
        family: ``"indoor"`` or ``"street"``.
        frames: train frames.
        test_frames: test frames.
        seed: the master seed (>= 0).
        width: stored image width, pixels.
        height: stored image height, pixels.
        laser_noise: laser range noise (1 sigma), metres.
        depth_noise: degrade the ground truth like a RealSense (holes and noise).
        sequences_per_scene: trajectories through each scene.
        min_length: shortest sequence, frames.
        max_length: longest sequence, frames.
    """

    family: str = "indoor"
    frames: int = 2000
    test_frames: int = 200
    seed: int = 0
    width: int = 304
    height: int = 228
    laser_noise: float = rigmod.LASER_NOISE
    depth_noise: bool = False
    sequences_per_scene: int = 2
    min_length: int = 20
    max_length: int = 50

    def __post_init__(self) -> None:
        if self.family not in FAMILIES:
            raise SynthConfigError(f"unknown scene family {self.family!r}; choose one of {', '.join(FAMILIES)}")
        for name in ("frames", "test_frames", "seed"):
            if getattr(self, name) < 0:
                raise SynthConfigError(f"synthetic {name} must be >= 0, got {getattr(self, name)}")
        if self.width < 8 or self.height < 8:
            raise SynthConfigError(f"synthetic image size must be at least 8x8, got {size_text((self.height, self.width))} (HxW)")
        if not (1 <= self.min_length <= self.max_length) or self.sequences_per_scene < 1:
            raise SynthConfigError(
                f"synthetic sequence lengths need 1 <= min_length <= max_length and sequences_per_scene >= 1, "
                f"got {self.min_length}, {self.max_length}, {self.sequences_per_scene}")
        if self.laser_noise < 0:
            raise SynthConfigError(f"laser noise must be >= 0 m, got {self.laser_noise}")

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in fields(cls))

    def options(self) -> dict:
        """The store's ``options``: every field plus the generator version."""
        return {**asdict(self), "generator_version": GENERATOR_VERSION}

    def digest(self) -> str:
        """12 hex digits identifying this configuration and generator version."""
        text = json.dumps(self.options(), sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:12]

    def command(self, out: object) -> str:
        """The ``msdpn-data synth`` command line that (re)creates this dataset at ``out``."""
        default = SynthConfig()
        args = ["msdpn-data", "synth", "--out", str(out)]
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in ("width", "height") or value == getattr(default, f.name):
                continue
            flag = "--" + f.name.replace("_", "-")
            if isinstance(value, bool):
                args.append(flag if value else "--no-" + flag[2:])
            else:
                args += [flag, str(value)]
        if (self.width, self.height) != (default.width, default.height):
            args += ["--size", size_text((self.height, self.width))]
            if not keeps_aspect(rigmod.NATIVE_CAMERA.size, (self.height, self.width)):
                args.append("--stretch")
        return shlex.join(args)

    def rng(self, split: str, scene: int, purpose: str, *extra: int) -> np.random.Generator:
        """The random stream for one purpose of one scene (and sequence, frame)."""
        key = [self.seed, FAMILIES.index(self.family), _SPLITS[split], scene, _PURPOSE[purpose], *extra]
        return np.random.default_rng(key)


@dataclass(frozen=True)
class SequencePlan:
    """One sequence of the dataset: which scene, which trajectory, how many frames.

    ``length`` is the trajectory's drawn length; ``n_frames`` may be shorter for the last
    sequence of a split, so the split has exactly the requested number of frames.
    """

    split: str
    scene: int
    index: int
    n_frames: int
    scene_lengths: tuple[int, ...]

    @property
    def scene_name(self) -> str:
        return f"{self.split}-scene{self.scene:04d}"

    @property
    def name(self) -> str:
        return f"{self.scene_name}-seq{self.index}"


def plan_sequences(config: SynthConfig) -> list[SequencePlan]:
    """The dataset's sequences in order, train then test."""
    plans = []
    for split, total in (("train", config.frames), ("test", config.test_frames)):
        remaining, scene = total, 0
        while remaining > 0:
            rng = config.rng(split, scene, "lengths")
            lengths = tuple(int(n) for n in rng.integers(config.min_length, config.max_length + 1,
                                                          config.sequences_per_scene))
            for index, length in enumerate(lengths):
                n = min(length, remaining)
                if n == 0:
                    break
                plans.append(SequencePlan(split, scene, index, n, lengths))
                remaining -= n
            scene += 1
    return plans


def frame_key(i: int) -> str:
    return f"{i:06d}"


@dataclass(frozen=True)
class RenderedFrame:
    """One frame: ``rgb`` ``(H, W, 3)`` uint8, ``depth`` ``(H, W)`` float32 metres (0 = none),
    the 2D ``scan``, and the ``timestamp`` in seconds from the sequence start."""

    key: str
    rgb: np.ndarray
    depth: np.ndarray
    scan: LaserScan
    timestamp: float


class SequenceRenderer:
    """Renders the frames of one planned sequence."""

    def __init__(self, config: SynthConfig, plan: SequencePlan, scene: Scene | None = None) -> None:
        """``scene``: the plan's scene if already built (see :func:`build_scene`)."""
        self.config = config
        self.plan = plan
        self.scene = scene if scene is not None else build_scene(config, plan)
        self.trajectory = self.scene.trajectories[plan.index]
        rng = config.rng(plan.split, plan.scene, "rig", plan.index)
        self.rig = rigmod.sample_rig(rng, config.width, config.height)
        self.gain = float(rng.uniform(0.8, 1.25))
        # A level laser only meets primitives that span its height.
        span = self.scene.geometry.z_span()
        h = self.rig.laser_height
        self._laser_prims = np.flatnonzero((span[:, 0] <= h) & (span[:, 1] >= h))
        angles = rigmod.laser_angles()
        self._beams = np.stack([np.cos(angles), np.sin(angles), np.zeros_like(angles)], 1)

    @cached_property
    def camera_to_laser(self) -> RigidTransform:
        return self.rig.laser_to_camera.inverse()

    def laser_pose(self, i: int) -> RigidTransform:
        """Laser-to-world transform at frame ``i``."""
        x, y = self.trajectory.xy[i]
        return RigidTransform(rotation_from_rpy(0.0, 0.0, float(self.trajectory.yaw[i])),
                              [x, y, self.rig.laser_height])

    def scan(self, i: int) -> LaserScan:
        """The laser's own ray cast at frame ``i``, in its scan plane, with range noise."""
        rng = self.config.rng(self.plan.split, self.plan.scene, "frame", self.plan.index, i, 1)
        pose = self.laser_pose(i)
        beams = pose.apply_direction(self._beams)
        ranges, _ = cast_rays(self.scene.geometry, pose.translation, beams, self._laser_prims)
        return rigmod.laser_scan(ranges, rng, self.config.laser_noise)

    def render(self, i: int) -> RenderedFrame:
        """Frame ``i`` of the sequence."""
        cfg, scene, g = self.config, self.scene, self.scene.geometry
        rng = cfg.rng(self.plan.split, self.plan.scene, "frame", self.plan.index, i, 0)
        laser_to_world = self.laser_pose(i)
        cam_to_world = laser_to_world @ self.camera_to_laser
        camera = self.rig.camera
        depth, prim, dirs = cast_camera(g, camera, cam_to_world.rotation, cam_to_world.translation)
        hit = np.isfinite(depth).reshape(-1)
        # Shade every pixel as if it hit something (misses use primitive 0 at depth 0), then
        # put the sky where nothing was hit: cheaper than gathering the hits.
        k = np.maximum(prim.reshape(-1), 0)
        flat_dirs = dirs.reshape(-1, 3)
        points = cam_to_world.translation.astype(np.float32) + np.where(hit, depth.reshape(-1), 0)[:, None] * flat_dirs
        surface = surface_at(g, points, k)
        radiance = albedo(scene.materials, g.material[k], surface) * irradiance(scene.lighting, surface, g.zone[k])[:, None]
        if not hit.all():
            miss = np.flatnonzero(~hit)
            radiance[miss] = sky_color(scene.lighting, flat_dirs[miss])
        rgb = expose(radiance.reshape(camera.size + (3,)), rng, gain=self.gain)
        hit = hit.reshape(camera.size)

        lo, hi = DEPTH_RANGE[cfg.family]
        gt = np.where(hit & (depth >= lo) & (depth <= hi), depth, 0).astype(np.float32)
        if cfg.depth_noise:
            gt = realsense_like(gt, rng)

        return RenderedFrame(frame_key(i), rgb, gt, self.scan(i), i * FRAME_PERIOD)


def build_scene(config: SynthConfig, plan: SequencePlan) -> Scene:
    """The scene a planned sequence runs through (with all of that scene's trajectories)."""
    rng = config.rng(plan.split, plan.scene, "scene")
    return SCENE_FAMILIES[config.family](rng, plan.scene_name, list(plan.scene_lengths))


def _render_missing(config: SynthConfig, plan: SequencePlan, todo: list[int]) -> list[RenderedFrame]:
    """Worker task: render frames ``todo`` of one sequence."""
    renderer = SequenceRenderer(config, plan)
    return [renderer.render(i) for i in todo]


def dataset_name(config: SynthConfig) -> str:
    """The store's ``dataset`` attribute: ``synthetic`` (indoor) or ``synthetic-street``."""
    return "synthetic" if config.family == "indoor" else f"synthetic-{config.family}"


def write_synthetic(config: SynthConfig, out: str | Path, *, workers: int = 1,
                    progress: bool | None = None, backend: str | None = None) -> dict:
    """Generate the dataset into the store at ``out`` (resuming whatever is already there).

    Args:
        config: what to generate.
        out: the store path (``*.h5`` or ``*.zarr``).
        workers: rendering processes (frames are identical for any number).
        progress: show a tqdm bar; ``None`` shows it only on a terminal.
        backend: ``"hdf5"`` or ``"zarr"``, overriding the suffix.

    Returns:
        The writer's summary: ``written`` (this run), ``frames`` (in the store), ``skipped``.
    """
    out = Path(out)
    plans = plan_sequences(config)
    with open_writer(config, out, backend=backend) as writer:
        bar = tqdm(total=sum(p.n_frames for p in plans), unit="frame", desc=f"synth {config.family}",
                   disable=None if progress is None else not progress)
        jobs, scene = [], None
        for plan in plans:
            if scene is None or scene.name != plan.scene_name:  # the scene's sequences share it
                scene = build_scene(config, plan)
            renderer = SequenceRenderer(config, plan, scene)
            declare_sequence(writer, renderer)
            todo = [i for i in range(plan.n_frames) if not writer.has_frame(plan.name, frame_key(i))]
            bar.update(plan.n_frames - len(todo))
            if todo:
                jobs.append((plan, renderer, todo))
        for plan, frames in _rendered(config, jobs, workers):
            for f in frames:
                writer.add_frame(plan.name, key=f.key, rgb=f.rgb, depth=f.depth, scan=f.scan,
                                 timestamp=f.timestamp, split=plan.split)
                bar.update(1)
        bar.close()
        return writer.summary()


def open_writer(config: SynthConfig, out: Path, *, backend: str | None = None) -> StoreWriter:
    """The store writer for ``config`` at ``out`` (starts, resumes, or finds it complete)."""
    return StoreWriter.open(out, dataset=dataset_name(config), depth_units=DEPTH_UNITS[config.family],
                            depth_range=DEPTH_RANGE[config.family], command=config.command(out),
                            options=config.options(), backend=backend)


def declare_sequence(writer: StoreWriter, renderer: SequenceRenderer) -> None:
    """Add the renderer's sequence (calibration, gravity, provenance) to the store."""
    plan, config = renderer.plan, renderer.config
    writer.add_sequence(plan.name, camera=renderer.rig.camera, laser_to_camera=renderer.rig.laser_to_camera,
                        gravity=rigmod.GRAVITY, provenance=_provenance(config, plan, renderer.scene))


def _rendered(config: SynthConfig, jobs: list[tuple[SequencePlan, SequenceRenderer, list[int]]],
              workers: int) -> Iterator[tuple[SequencePlan, list[RenderedFrame]]]:
    """The jobs' frames, sequence by sequence in order; in ``workers`` processes if > 1."""
    if workers <= 1:
        for plan, renderer, todo in jobs:
            for i in todo:
                yield plan, [renderer.render(i)]
        return
    with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn")) as pool:
        pending: deque = deque()
        queue = iter(jobs)
        for plan, _, todo in queue:
            pending.append((plan, pool.submit(_render_missing, config, plan, todo)))
            if len(pending) >= 2 * workers:  # bounded read-ahead keeps memory flat
                plan0, fut = pending.popleft()
                yield plan0, fut.result()
        while pending:
            plan0, fut = pending.popleft()
            yield plan0, fut.result()


def _provenance(config: SynthConfig, plan: SequencePlan, scene: Scene) -> dict:
    return {
        "sources": [],
        "tool": f"msdpn-data {__version__}",
        "generator": "msdpn_data.synthetic",
        "generator_version": GENERATOR_VERSION,
        "family": config.family,
        "seed": config.seed,
        "scene": plan.scene_name,
        "scene_digest": scene.digest(),
        "trajectory": plan.index,
    }
