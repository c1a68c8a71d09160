"""torch.distributed helpers: one process per device under ``torchrun`` (DDP), or one process.

``torchrun`` sets ``RANK``, ``WORLD_SIZE`` and ``LOCAL_RANK``; :func:`setup` reads them, joins
the process group (NCCL on CUDA, gloo on CPU) and picks the device. Without them training runs in
one process and nothing here talks to the network.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from dataclasses import dataclass

import torch
import torch.distributed as dist
from msdpn_core.errors import MsdpnError
from torch.utils.data import Sampler


@dataclass(frozen=True)
class DistContext:
    """Where this process sits: ``rank`` of ``world_size``, its ``device``."""

    rank: int = 0
    world_size: int = 1
    local_rank: int = 0
    device: torch.device = torch.device("cpu")
    initialised_here: bool = False

    @property
    def is_main(self) -> bool:
        """True on the process that writes checkpoints, logs and progress bars."""
        return self.rank == 0

    @property
    def distributed(self) -> bool:
        """True when more than one process trains."""
        return self.world_size > 1

    def barrier(self) -> None:
        """Wait for every process (no-op in one process)."""
        if self.distributed:
            dist.barrier()

    def close(self) -> None:
        """Leave the process group if :func:`setup` joined it."""
        if self.initialised_here and dist.is_initialized():
            dist.destroy_process_group()


def pick_device(name: str = "auto", local_rank: int = 0) -> torch.device:
    """``"auto"``: this process's CUDA device when there is one, else the CPU."""
    if name == "auto":
        return torch.device(f"cuda:{local_rank}") if torch.cuda.is_available() else torch.device("cpu")
    device = torch.device(name)
    if device.type == "cuda" and not torch.cuda.is_available():
        raise MsdpnError(f"device {name!r} requested but CUDA is not available here")
    return device


def setup(device: str = "auto") -> DistContext:
    """Join the process group ``torchrun`` describes, if any, and choose the device."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    local_rank = int(os.environ.get("LOCAL_RANK", "0"))
    if world <= 1:
        return DistContext(device=pick_device(device, local_rank))
    dev = pick_device(device, local_rank)
    if dev.type == "cuda":
        torch.cuda.set_device(dev)
    here = False
    if not dist.is_initialized():
        dist.init_process_group(backend="nccl" if dev.type == "cuda" else "gloo")
        here = True
    return DistContext(dist.get_rank(), dist.get_world_size(), local_rank, dev, here)


class GlobalBatchSampler(Sampler[list[int]]):
    """Seeded global batches, each split evenly over the processes.

    Every epoch draws one permutation of the dataset from ``(seed, epoch)`` alone, cuts it into
    global batches of ``batch_size`` (dropping a last partial one, so every step has the same
    size everywhere), and gives process ``rank`` the ``rank``-th slice of each. With one process
    that is the whole batch, so a run on N processes sees exactly the samples of a run on one
    with the same global batch, and a resumed run sees those of an uninterrupted one.

    Args:
        size: number of samples.
        batch_size: the global batch, a multiple of ``world_size``.
        seed: the run's seed.
        rank, world_size: this process and the number of processes.
    """

    def __init__(self, size: int, batch_size: int, seed: int, rank: int = 0, world_size: int = 1) -> None:
        if batch_size % world_size:
            raise MsdpnError(f"global batch {batch_size} is not a multiple of {world_size} processes")
        if size < batch_size:
            raise MsdpnError(f"the training split has {size} samples, fewer than one batch of {batch_size}")
        self.size, self.batch_size, self.seed = size, batch_size, seed
        self.rank, self.world_size = rank, world_size
        self.epoch, self.start = 0, 0

    @property
    def steps_per_epoch(self) -> int:
        """Global batches in a whole epoch."""
        return self.size // self.batch_size

    def set_epoch(self, epoch: int, start: int = 0) -> None:
        """Choose the epoch whose permutation to draw, and the batch of it to start at (a run
        resumed mid-epoch continues where it stopped)."""
        self.epoch, self.start = epoch, start

    def __len__(self) -> int:
        return self.steps_per_epoch - self.start

    def __iter__(self) -> Iterator[list[int]]:
        g = torch.Generator().manual_seed(self.seed * 1_000_003 + self.epoch)
        order = torch.randperm(self.size, generator=g).tolist()
        local = self.batch_size // self.world_size
        for b in range(self.start, self.steps_per_epoch):
            start = b * self.batch_size + self.rank * local
            yield order[start:start + local]
