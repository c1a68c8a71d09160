"""ROS bags (ROS 1 ``.bag``, ROS 2 sqlite3 or mcap folders, bare ``.mcap`` files) into the
store: one sequence per bag, named after it.

The bag is read by :mod:`msdpn_data.ros.bag` (the index pass, the plan, the pairing and the
streaming pass), which ``msdpn-bench predict --bag`` reads recordings with too; this module
turns a planned bag into a :class:`~msdpn_data.converters.jobs.SequenceJob`. See
docs/datasets/rosbag.md for every choice.
"""

from __future__ import annotations

import functools
from contextlib import ExitStack
from pathlib import Path

from msdpn_data.converters.jobs import FrameJob, SequenceJob, SourceFrame
from msdpn_data.ros.bag import (
    BagPair,
    BagPlan,
    BagStream,
    RosbagError,
    RosbagOptions,
    bag_name,
    bag_path,
    decode_pair,
    pair_frames,
    plan_bag,
)


def open_bag_job(plan: BagPlan, stack: ExitStack) -> SequenceJob:
    """The sequence job of a planned bag; its reader is closed by ``stack``."""
    geo = plan.geometry
    pairing = pair_frames(plan)
    stream = pairing.stream(plan)
    stack.callback(stream.close)
    frames = [FrameJob(p.key, p.time_ns * 1e-9, skip_reason=p.skip_reason) if p.skip_reason is not None
              else FrameJob(p.key, p.time_ns * 1e-9, functools.partial(_load, plan, stream, p))
              for p in pairing.pairs]
    return SequenceJob(name=plan.name, split=plan.opts.split, camera=geo.camera,
                       laser_to_camera=geo.laser_to_camera, frames=frames, gravity=geo.gravity,
                       provenance=plan.provenance, reopen=functools.partial(open_bag_job, plan))


def _load(plan: BagPlan, stream: BagStream, pair: BagPair) -> SourceFrame:
    return decode_pair(plan, pair, stream.fetch(pair.index, list(pair.wanted)))


def rosbag_jobs(bags: list[Path], opts: RosbagOptions, stack: ExitStack, *,
                strict: bool = False) -> tuple[list[SequenceJob], list[str]]:
    """One job per bag (the sequence named after the bag: :func:`~msdpn_data.ros.bag.bag_name`),
    and notes for the summary; an MCAP cut off mid-write gives its complete messages (``strict``:
    refused). A bag none of whose images pairs is refused before any store is written."""
    paths = [bag_path(Path(b)).resolve() for b in bags]
    names = [bag_name(p) for p in paths]
    dup = next((n for n in names if names.count(n) > 1), None)
    if dup is not None:
        raise RosbagError(dup, "two bags give the same sequence name; rename one")
    jobs, notes = [], []
    for path, name in zip(paths, names, strict=True):
        plan, n = plan_bag(path, opts, name, strict=strict)
        jobs.append(open_bag_job(plan, stack))
        notes += n
        if plan.depth_i is None:
            notes.append(f"{name}: no depth topic: the frames have no ground truth (0 everywhere)")
    return jobs, notes
