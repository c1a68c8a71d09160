"""Training: the paper's recipe (Adam, lr decayed every epoch or ``optim.schedule``'s, the input
method's loss), resumable.

A run lives in one folder: ``config.json`` (the resolved configuration), ``metrics.jsonl`` (one
line per epoch), ``last.safetensors`` (written atomically after every epoch, and where a run that
stops after ``optim.steps`` stops), ``steps/step-NNNNNN.safetensors`` (the weights at the steps
asked to be kept: a learning curve's budgets) and, with TensorBoard installed, ``tensorboard/``.
Re-running with ``resume=True`` continues from ``last.safetensors`` exactly, mid-epoch too:
weights, optimizer, grad scaler and RNG states are restored, the learning rate is a function of
the step (:mod:`msdpn_bench.schedule`, ``optim.schedule``), and each epoch's sample
order depends on ``(seed, epoch)`` alone (:class:`~msdpn_bench.distributed.GlobalBatchSampler`),
so on CPU a killed and resumed run ends with the same weights, bit for bit, as an uninterrupted
one. A run may also start where another left off (``branch_from``): a wsd cooldown from the
checkpoint of a stable phase (``optim.cooldown = 0``) with the same settings, which is then, bit
for bit, the run trained straight to its length.

Under ``torchrun`` each process trains on its slice of every global batch (DDP; gradients are
averaged, BatchNorm is synchronised on CUDA). ``optim.micro_batches`` splits each process's
share further into chunks whose gradients accumulate before the step.

Built for a GPU: the loader's workers persist across epochs and prefetch, batches arrive in
pinned memory and are copied without blocking (RGB as uint8, a quarter of float's bytes,
normalised on the device: :func:`~msdpn_bench.run_models.model_inputs`); autocast in bf16 where the
GPU has it (:func:`amp_mode`), channels-last tensors on CUDA, ``torch.compile`` on request;
and a step never waits for the device: losses add up on it and are read every
:data:`PROGRESS_EVERY` steps for the progress bar and once at the end of each epoch.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import random
import sys
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from msdpn_core.atomic import atomic_write
from msdpn_core.errors import MsdpnError, writing
from msdpn_data.handle import DatasetHandle
from msdpn_data.loading import keep_freed_memory, prepare_loader_process
from torch import nn
from torch.nn.parallel import DistributedDataParallel
from torch.utils.data import DataLoader, Dataset, Subset, default_collate
from tqdm import tqdm

from msdpn_bench import run_views
from msdpn_bench.checkpoint import (
    CheckpointError,
    load_checkpoint,
    load_model_state,
    model_meta,
    restore_rng,
    rng_state,
    run_meta,
    save_checkpoint,
)
from msdpn_bench.config import OptimConfig, RunConfig
from msdpn_bench.distributed import DistContext, GlobalBatchSampler, setup
from msdpn_bench.run_models import (
    accepts_sparse,
    build_model,
    load_backbone_weights,
    make_loss,
    model_inputs,
)
from msdpn_bench.schedule import cooldown_start, learning_rate, set_learning_rate

LAST = "last.safetensors"
#: The folder of the checkpoints kept at given steps (weights only).
KEPT = "steps"
#: Steps between reads of the loss for the progress bar (a read waits for the device).
PROGRESS_EVERY = 20
#: Batches each loader worker prepares ahead of the step.
PREFETCH_FACTOR = 4


@dataclass(frozen=True)
class TrainResult:
    """What a finished (or stopped) run leaves: its checkpoint and speed.

    Attributes:
        checkpoint: ``last.safetensors`` of the run.
        epochs: epochs completed in total (including any before a resume).
        seconds: wall time of this invocation's training epochs.
        samples_per_s: training samples per second over those epochs (all processes).
        steps: optimiser steps this invocation took.
    """

    checkpoint: Path
    epochs: int
    seconds: float
    samples_per_s: float
    steps: int


def seed_everything(seed: int) -> None:
    """Seed Python, NumPy and torch (CPU and CUDA)."""
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)


def worker_init(worker_id: int) -> None:
    """Give each DataLoader worker NumPy and Python seeds derived from its torch seed, and set
    it up as a loader process (:func:`msdpn_data.loading.prepare_loader_process`)."""
    seed = torch.initial_seed() % 2**32
    np.random.seed(seed)
    random.seed(seed)
    prepare_loader_process(worker_id)


def train_subset(dataset: Dataset, max_frames: int | None, seed: int) -> Dataset:
    """A fixed, seeded subset of ``max_frames`` training samples (all of them when ``None``)."""
    n = len(dataset)  # type: ignore[arg-type]
    if max_frames is None or max_frames >= n:
        return dataset
    keep = np.sort(np.random.default_rng(seed).choice(n, size=int(max_frames), replace=False))
    return Subset(dataset, keep.tolist())


def amp_mode(mode: str, device: torch.device) -> tuple[torch.dtype | None, bool]:
    """``(autocast dtype or None, whether to scale gradients)`` for ``RunConfig.amp`` on ``device``.

    ``"auto"``: bf16 on a CUDA device with native bf16 (Ampere and later), fp16 with a GradScaler
    on an older one, off on any other device; ``"bf16"``: bf16 autocast on any device (CPU
    included); ``"fp16"``: fp16 with a GradScaler, CUDA only; ``"off"``: fp32.
    """
    if mode == "off" or (mode == "auto" and device.type != "cuda"):
        return None, False
    if mode == "bf16" or (mode == "auto" and torch.cuda.is_bf16_supported(including_emulation=False)):
        return torch.bfloat16, False
    if device.type != "cuda":
        raise MsdpnError(f"amp={mode!r} needs a CUDA device (its GradScaler); use amp=bf16 or amp=off on {device}")
    return torch.float16, True


def make_optimizer(model: nn.Module, o: OptimConfig) -> torch.optim.Optimizer:
    """The optimiser of ``model``'s parameters, as the paper trains: Adam (``o.lr``, ``o.betas``,
    ``o.weight_decay``). Its learning rate is set before every step from ``o.schedule``
    (:func:`msdpn_bench.schedule.learning_rate`, a function of the step alone, so a resumed run
    needs no scheduler state)."""
    # foreach: one kernel per tensor list instead of one per parameter (about 3% of a CPU step)
    return torch.optim.Adam(model.parameters(), lr=o.lr, betas=o.betas, weight_decay=o.weight_decay, foreach=True)


class RunLog:
    """A run's log, called with each epoch's record (main process only): a line of
    ``metrics.jsonl``, the TensorBoard scalars when TensorBoard is installed, and a line on
    stderr if ``echo``.

    Args:
        folder: the run folder.
        epoch: the epochs done so far (those its checkpoint holds).
        resumed: a resumed run keeps the log lines of its ``epoch`` epochs and drops any after
            them; a new one starts an empty log.
        echo: print each epoch's line to stderr.
    """

    def __init__(self, folder: Path, epoch: int, *, resumed: bool, echo: bool) -> None:
        self.path, self.tensorboard, self.echo = folder / "metrics.jsonl", folder / "tensorboard", echo
        if resumed:
            _truncate_log(self.path, epoch)
        else:
            _replace_text(self.path, "")
        self._tb = _tensorboard(self.tensorboard, epoch)

    def __call__(self, record: dict[str, Any]) -> None:
        """Log one epoch: ``epoch``, ``step``, ``loss``, ``lr``, ``samples_per_s``, ``seconds``."""
        _append_line(self.path, json.dumps(record))
        if self._tb is not None:
            with writing(self.tensorboard):
                for key in ("loss", "lr", "samples_per_s"):
                    self._tb.add_scalar(f"train/{key}", record[key], record["epoch"])
                self._tb.flush()  # a killed run keeps the epochs it logged
        if self.echo:
            tqdm.write(f"epoch {record['epoch']}: loss {record['loss']:.4f}, lr {record['lr']:.2e}, "
                       f"{record['samples_per_s']:.1f} samples/s", file=sys.stderr)

    def close(self) -> None:
        """Close the TensorBoard writer, if any."""
        if self._tb is not None:
            self._tb.close()


def _tensorboard(folder: Path, epoch: int) -> Any:
    """A TensorBoard writer into ``folder`` (``None`` without TensorBoard, which is optional)."""
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError:
        return None
    # On a resume, purge_step hides what a killed run logged after its last checkpoint, so
    # that each epoch appears once.
    return SummaryWriter(str(folder), purge_step=epoch + 1 if epoch else None)


class Trainer:
    """One training run; :meth:`run` trains the remaining epochs.

    Args:
        cfg: the run's configuration (an ``"auto"`` loss is resolved here, for its model).
        dataset: the dataset (:func:`msdpn_data.catalog.open_dataset`).
        out: the run folder.
        resume: continue from ``out/last.safetensors`` when it exists.
        init_from: a checkpoint of the same model and input method to start from (fine-tuning).
        branch_from: without a ``last.safetensors`` of its own, continue from this whole
            checkpoint of another run (weights, optimiser, RNG states, sampler position), as a
            resume does; refused unless that run was trained with this one's settings but for
            the ``"wsd"`` schedule's length and cooldown, and stopped before this run's cooldown
            (:func:`~msdpn_bench.schedule.cooldown_start`): a budget's cooldown from the stable
            phase.
        progress: show a tqdm progress bar (main process only).
        echo: print one line per epoch to stderr (main process only).
        keep_at: steps at which to keep the weights (:func:`kept_checkpoint`), for evaluating a
            run at several lengths.
    """

    def __init__(self, cfg: RunConfig, dataset: DatasetHandle, out: str | Path, *, resume: bool = False,
                 init_from: str | Path | None = None, progress: bool = True, echo: bool = True,
                 keep_at: Sequence[int] = (), branch_from: str | Path | None = None) -> None:
        cfg = cfg.resolved()
        self.cfg, self.out, self.progress = cfg, Path(out), progress
        self.keep_at = frozenset(keep_at)
        self.ctx: DistContext = setup(cfg.device)
        self.dataset = dataset
        self.seed = cfg.seed
        # deterministic: cuDNN's reproducible algorithms; otherwise it times each and keeps the fastest
        torch.backends.cudnn.benchmark = not cfg.deterministic
        torch.backends.cudnn.deterministic = cfg.deterministic
        seed_everything(self.seed + self.ctx.rank)
        keep_freed_memory()  # the step's buffers are reused, not faulted in again (msdpn_data.loading)

        model = build_model(cfg)  # first: a bad model name fails before any data is read
        self._set_up_data()
        resuming = resume and (self.out / LAST).is_file()
        start = self.out / LAST if resuming else None if branch_from is None else Path(branch_from)
        self._set_up_model(model, init_from, new=init_from is None and start is None, echo=echo)
        self.optimizer = make_optimizer(self.model, cfg.optim)
        self.amp_dtype, scale = amp_mode(cfg.amp, self.ctx.device)
        self.scaler = torch.amp.GradScaler("cuda", enabled=scale)
        self.loss_fn = make_loss(cfg)

        self.epoch, self.step = 0, 0
        # a stopped epoch's loss so far (sum, steps) and the training seconds of every invocation
        self._partial: tuple[float, int] = (0.0, 0)
        self.train_seconds = 0.0
        if start is not None:
            self._resume(start, branched=not resuming)
        if self.ctx.is_main:
            self.out.mkdir(parents=True, exist_ok=True)
        if self.ctx.is_main:
            _replace_text(self.out / "config.json", json.dumps(
                {"preset": cfg.preset, "config": cfg.to_dict(), "dataset": self.dataset.identity},
                indent=2, default=str) + "\n")
        self.net = self._network()
        self._train_loader: DataLoader | None = None
        #: called after every epoch, on the main process only
        self.log = RunLog(self.out, self.epoch, resumed=resuming, echo=echo) if self.ctx.is_main else None

    # -- setting up ------------------------------------------------------------------------

    def _set_up_data(self) -> None:
        """``view`` (the training split, augmented), ``train_set`` (its seeded subset of
        ``data.max_train_frames``), ``sampler`` (this process's share of each global batch) and
        the loader's ``loader_generator``; refuses a split of less than one batch, and a batch
        that does not split into the processes' micro-batches."""
        cfg = self.cfg
        split = cfg.data.train_split
        view = run_views.view(cfg, self.dataset, split, train=True)
        self.view = view
        self.train_set = train_subset(view, cfg.data.max_train_frames, self.seed)
        o = cfg.optim
        if len(self.train_set) < o.batch_size:
            raise MsdpnError(f"{self.dataset.path}: split {split!r} has {len(self.train_set)} frames, "
                             f"fewer than one batch (optim.batch_size={o.batch_size})")
        local = o.batch_size // self.ctx.world_size
        if o.batch_size % self.ctx.world_size or local % o.micro_batches:
            raise MsdpnError(f"optim.batch_size={o.batch_size} does not split into "
                             f"{self.ctx.world_size} process(es) x {o.micro_batches} micro-batch(es)")
        self.sampler = GlobalBatchSampler(len(self.train_set), o.batch_size, self.seed,
                                          self.ctx.rank, self.ctx.world_size)
        self.loader_generator = torch.Generator().manual_seed(self.seed + self.ctx.rank)

    def _set_up_model(self, model: nn.Module, init_from: str | Path | None, *, new: bool, echo: bool) -> None:
        """``model`` with its starting weights (ImageNet's encoders for a ``new`` run, or
        ``init_from``'s; a resumed run's come in :meth:`_resume`), on the device, channels-last
        if asked; and ``sparse``, whether it takes the projected hits."""
        cfg, device = self.cfg, self.ctx.device
        # ImageNet starts a new run only: a resumed or fine-tuned one overwrites the encoders
        if cfg.weights and new and not load_backbone_weights(model, cfg.weights) and self.ctx.is_main and echo:
            tqdm.write(f"{cfg.model} has no ResNet encoder: it starts from its own initialisation, "
                       "not from ImageNet", file=sys.stderr)
        if init_from is not None:
            ckpt = load_checkpoint(init_from)
            ckpt.check_matches(init_from, cfg.model, cfg.input_method)
            load_model_state(model, ckpt, init_from, built=model_meta(cfg))
        self.channels_last = device.type == "cuda" if cfg.channels_last == "auto" else bool(cfg.channels_last)
        model.to(device)
        if self.channels_last:
            model.to(memory_format=torch.channels_last)
        self.model = model
        self.sparse = accepts_sparse(model)

    def _network(self) -> nn.Module:
        """The model as the steps call it: under DDP across processes (BatchNorm synchronised on
        CUDA, which makes ``model`` the converted module; told to look for the parameters the loss
        does not reach, if there are any: :meth:`_unreached`), compiled if ``compile``."""
        net: nn.Module = self.model
        if self.ctx.distributed:
            device = self.ctx.device
            if device.type == "cuda":
                self.model = net = nn.SyncBatchNorm.convert_sync_batchnorm(self.model)
            net = DistributedDataParallel(net, device_ids=[device] if device.type == "cuda" else None,
                                          find_unused_parameters=self._unreached())
        if self.cfg.compile:  # the network only: checkpoints keep the plain module's names
            net = torch.compile(net, dynamic=False)  # every batch has the same shape
        return net

    def _unreached(self) -> bool:
        """True when the loss leaves some trained parameter without a gradient, as msdpn's
        earlier heads with ``stage_input="features"`` and ``loss.stages="last"``: DDP then has to
        find them every step, or it waits for their gradients forever. Found by one backward
        pass of one training sample, the model in eval mode (no BatchNorm statistics move) and
        torch's RNG state kept, so that the run trains as it would without it."""
        params = [p for p in self.model.parameters() if p.requires_grad]
        args, kwargs, target = model_inputs(default_collate([self.train_set[0]]), self.cfg.input_method,
                                            self.ctx.device, self.channels_last, self.sparse)
        cuda = [self.ctx.device] if self.ctx.device.type == "cuda" else []
        with torch.random.fork_rng(devices=cuda):
            self.model.eval()
            try:
                with self.autocast():
                    loss = self.loss_fn(self.model, args, kwargs, target)
                grads = torch.autograd.grad(loss, params, allow_unused=True)
            finally:
                self.model.train()
        return any(g is None for g in grads)

    # -- state -----------------------------------------------------------------------------

    def _resume(self, path: Path, *, branched: bool = False) -> None:
        """Continue from the whole checkpoint ``path``: this run's own, or (``branched``) another
        run's stable phase."""
        ckpt = load_checkpoint(path)
        ckpt.check_matches(path, self.cfg.model, self.cfg.input_method)
        saved = RunConfig.from_json(json.dumps(ckpt.meta["config"]), self.cfg.preset)
        if branched:
            if _stable_phase(saved) != _stable_phase(self.cfg):
                raise CheckpointError(f"{path}: a cooldown branches from a run with its own settings but for "
                                      "the wsd schedule's length and cooldown; this one was trained with others")
            start = cooldown_start(self.cfg.optim, self.total_steps)
            if int(ckpt.meta["step"]) > start:
                raise CheckpointError(f"{path}: trained to step {ckpt.meta['step']}, past step {start}, "
                                      "where this run's cooldown starts")
        elif saved.training_identity() != self.cfg.training_identity():
            raise CheckpointError(f"{path}: this run folder was trained with another configuration; "
                                  "use a new --out folder, or the same settings to resume")
        load_model_state(self.model, ckpt, path, built=model_meta(self.cfg))
        self.optimizer.load_state_dict(ckpt.optimizer_state())
        if ckpt.meta.get("scaler"):
            self.scaler.load_state_dict(ckpt.meta["scaler"])
        self.epoch, self.step = int(ckpt.meta["epoch"]), int(ckpt.meta["step"])
        self._partial = (float(ckpt.meta["epoch_loss"][0]), int(ckpt.meta["epoch_loss"][1]))
        self.train_seconds = float(ckpt.meta["train_seconds"])
        restore_rng(ckpt, self.loader_generator)

    @property
    def total_steps(self) -> int:
        """The step the run ends at: ``optim.steps``, or ``optim.epochs`` whole epochs."""
        return self.cfg.optim.steps or self.cfg.optim.epochs * self.sampler.steps_per_epoch

    def _meta(self, seconds: float) -> dict[str, Any]:
        return run_meta(self.cfg, self.dataset.identity, self.dataset.depth_range, epoch=self.epoch, step=self.step,
                        seconds=seconds, complete=self.step >= self.total_steps, world_size=self.ctx.world_size)

    def save(self) -> Path:
        """Write ``last.safetensors`` for the steps done so far (main process only)."""
        tensors, extra = rng_state(self.loader_generator)
        meta = {**self._meta(self.train_seconds), "epoch_loss": list(self._partial),
                "scaler": self.scaler.state_dict(), "rng": extra}
        return save_checkpoint(self.out / LAST, model_state=self.model.state_dict(), meta=meta,
                               optimizer_state=self.optimizer.state_dict(), rng_tensors=tensors)

    def keep(self, seconds: float) -> Path:
        """Write the weights at this step to :func:`kept_checkpoint` (main process only)."""
        return save_checkpoint(kept_checkpoint(self.out, self.step), model_state=self.model.state_dict(),
                               meta=self._meta(seconds))

    # -- training --------------------------------------------------------------------------

    def loader(self) -> DataLoader:
        """The training DataLoader, built once: its workers persist from epoch to epoch (the view's
        epoch reaches them through shared memory) and keep :data:`PREFETCH_FACTOR` batches each
        ready; on CUDA the batches come in pinned memory, for copies that do not block."""
        if self._train_loader is None:
            # more workers than cores only adds contention
            workers = min(self.cfg.data.num_workers, len(os.sched_getaffinity(0)))
            ahead = {"persistent_workers": True, "prefetch_factor": PREFETCH_FACTOR} if workers else {}
            self._train_loader = DataLoader(self.train_set, batch_sampler=self.sampler, num_workers=workers,
                                            worker_init_fn=worker_init, generator=self.loader_generator,
                                            pin_memory=self.ctx.device.type == "cuda", **ahead)
        return self._train_loader

    def _chunks(self, batch: dict[str, Any]) -> Iterator[dict[str, Any]]:
        size = batch["rgb"].shape[0] // self.cfg.optim.micro_batches
        for start in range(0, batch["rgb"].shape[0], size):
            yield {key: v[start:start + size] for key, v in batch.items() if isinstance(v, torch.Tensor)}

    def autocast(self) -> contextlib.AbstractContextManager:
        """The run's autocast (:func:`amp_mode`) on its device; does nothing in fp32."""
        return torch.autocast(self.ctx.device.type, dtype=self.amp_dtype or torch.float32,
                              enabled=self.amp_dtype is not None)

    def train_step(self, batch: dict[str, Any]) -> torch.Tensor:
        """One optimizer step on one (local) batch.

        Returns:
            The mean loss of its chunks: a detached 0-dim float32 tensor on the device, not read
            here, so that the step does not wait for the device.
        """
        self.optimizer.zero_grad(set_to_none=True)
        chunks = list(self._chunks(batch))
        total = torch.zeros((), device=self.ctx.device)
        for i, chunk in enumerate(chunks):
            sync = i == len(chunks) - 1 or not isinstance(self.net, DistributedDataParallel)
            ctx = contextlib.nullcontext() if sync else self.net.no_sync()
            with ctx:
                args, kwargs, target = model_inputs(chunk, self.cfg.input_method, self.ctx.device,
                                                    self.channels_last, self.sparse)
                with self.autocast():
                    loss = self.loss_fn(self.net, args, kwargs, target) / len(chunks)
                self.scaler.scale(loss).backward()
            total += loss.detach()
        set_learning_rate(self.optimizer, learning_rate(self.step, self.cfg.optim, self.sampler.steps_per_epoch,
                                                        self.total_steps))
        self.scaler.step(self.optimizer)
        self.scaler.update()
        self.step += 1
        return total

    def run(self, stop_after: int | None = None) -> TrainResult:
        """Train until ``optim.steps`` or ``optim.epochs`` (or ``stop_after`` more epochs),
        saving after each epoch and where it stops, keeping the weights at ``keep_at``."""
        per_epoch = self.sampler.steps_per_epoch
        epochs = -(-self.total_steps // per_epoch)
        last = self.total_steps if stop_after is None else min(self.total_steps, (self.epoch + stop_after) * per_epoch)
        seen, seconds = 0, 0.0
        show = self.progress and self.ctx.is_main
        self.net.train()
        while self.step < last:
            done = self.step - self.epoch * per_epoch  # batches of this epoch before a resume
            self.sampler.set_epoch(self.epoch, start=done)
            if hasattr(self.view, "set_epoch"):
                self.view.set_epoch(self.epoch)
            start = time.perf_counter()
            total = torch.full((), self._partial[0], device=self.ctx.device)
            steps, shown = self._partial[1], float(self._partial[0])
            bar = tqdm(self.loader(), total=min(len(self.sampler), last - self.step), disable=not show,
                       desc=f"epoch {self.epoch + 1}/{epochs}", unit="batch", leave=False, dynamic_ncols=True)
            for batch in bar:
                total += self.train_step(batch)
                steps += 1
                if show and steps % PROGRESS_EVERY == 0:
                    now = float(total)  # waits for the device: only every PROGRESS_EVERY steps
                    rate = (steps - self._partial[1]) * self.cfg.optim.batch_size / (time.perf_counter() - start)
                    bar.set_postfix(loss=f"{(now - shown) / PROGRESS_EVERY:.4f}", samples_s=f"{rate:.1f}")
                    shown = now
                if self.step in self.keep_at and self.ctx.is_main:
                    self.keep(self.train_seconds + time.perf_counter() - start)
                if self.step >= last:
                    break
            bar.close()
            elapsed = time.perf_counter() - start
            samples = (steps - self._partial[1]) * self.cfg.optim.batch_size
            seen, seconds, self.train_seconds = seen + samples, seconds + elapsed, self.train_seconds + elapsed
            if steps < per_epoch:  # stopped mid-epoch: the rest of it comes when the run resumes
                self._partial = (float(total), steps)
                if self.ctx.is_main:
                    self.save()
                self.ctx.barrier()
                break
            loss = _mean_over_processes(float(total) / steps, self.ctx)
            lr = self.optimizer.param_groups[0]["lr"]
            self.epoch += 1
            self._partial = (0.0, 0)
            if self.log is not None:
                self.log({"epoch": self.epoch, "step": self.step, "loss": loss, "lr": lr,
                          "samples_per_s": samples / elapsed, "seconds": elapsed})
            if self.ctx.is_main:
                self.save()
            self.ctx.barrier()
        if self.log is not None:
            self.log.close()
        return TrainResult(self.out / LAST, self.epoch, seconds, seen / seconds if seconds else 0.0,
                           seen // self.cfg.optim.batch_size)

    def close(self) -> None:
        """End the loader's workers and leave the process group :func:`setup` joined, if any."""
        self._train_loader = None  # its workers end with it
        self.ctx.close()


def _stable_phase(cfg: RunConfig) -> dict[str, Any]:
    """What a run shares with the stable phase it may branch from: its training identity but for
    how long it trains and its cooldown."""
    return cfg.replace(optim=dataclasses.replace(cfg.optim, cooldown=0.0, steps=1)).training_identity()


def _mean_over_processes(value: float, ctx: DistContext) -> float:
    if not ctx.distributed:
        return value
    t = torch.tensor([value], dtype=torch.float64, device=ctx.device if ctx.device.type == "cuda" else "cpu")
    torch.distributed.all_reduce(t)
    return float(t.item()) / ctx.world_size


def _truncate_log(path: Path, epochs: int) -> None:
    """Keep the log lines of the epochs a resumed checkpoint holds, drop any after them."""
    if not path.is_file():
        return
    keep = [line for line in path.read_text().splitlines()
            if line.strip() and json.loads(line).get("epoch", 0) <= epochs]
    _replace_text(path, "".join(line + "\n" for line in keep))


def _replace_text(path: Path, text: str) -> None:
    """Write ``path`` in one step (:func:`~msdpn_core.atomic.atomic_write`): on a full disk it
    keeps what it held."""
    with atomic_write(path) as tmp:
        tmp.write_text(text)


def _append_line(path: Path, line: str) -> None:
    """Append ``line`` to the log ``path``; a write the disk has no room for is undone (the file
    cut back to its length before), so that the log never ends in half a record."""
    size = path.stat().st_size if path.exists() else 0
    try:
        with writing(path), open(path, "a") as fh:
            fh.write(line + "\n")
    except BaseException:
        os.truncate(path, size)
        raise


def kept_checkpoint(folder: str | Path, step: int) -> Path:
    """The checkpoint a run in ``folder`` keeps at ``step`` (:class:`Trainer`'s ``keep_at``)."""
    return Path(folder) / KEPT / f"step-{step:06d}.safetensors"


def train(cfg: RunConfig, dataset: DatasetHandle, out: str | Path, *, resume: bool = False,
          init_from: str | Path | None = None, progress: bool = True,
          stop_after: int | None = None, keep_at: Sequence[int] = (),
          branch_from: str | Path | None = None) -> TrainResult:
    """Train ``cfg`` on ``dataset`` into the run folder ``out``; see :class:`Trainer`."""
    trainer = Trainer(cfg, dataset, out, resume=resume, init_from=init_from, progress=progress, keep_at=keep_at,
                      branch_from=branch_from)
    try:
        return trainer.run(stop_after)
    finally:
        trainer.close()

