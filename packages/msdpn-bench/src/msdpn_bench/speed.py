"""Training throughput on this machine: what ``msdpn-bench profile --speed`` measures.

For one model, on one device, at one batch and input size, with the training loop's own
settings (:class:`~msdpn_bench.train.Trainer`: autocast, channels-last, ``torch.compile``,
Adam, the model's loss):

- **forward**: inference-mode forward passes of a batch already on the device;
- **train**: training steps (forward, loss, backward, Adam) on a batch already on the device;
- **with loader**: the same steps fed by the training DataLoader (its workers, pinned memory,
  non-blocking copies) over a view of a small store written for the purpose in a temporary
  folder (:func:`msdpn_data.scratch.make_store` at the input size, so no dataset is
  needed and the view renders without resampling, as for the synthetic dataset), one epoch
  timed from its first batch, so the loader's head start does not count;
- **loader**: that DataLoader alone, one epoch;
- the device's matmul rate in the precision the step autocasts to (:func:`matmul_rate`), and
  each figure's share of it: executed MACs per sample (:func:`msdpn_bench.model_cost.executed`)
  times samples/s, three times that for a step (the forward, the input gradients and the weight
  gradients), over the rate;
- with a reduced precision (``amp=bf16``), the training step in fp32 as well, and a plain
  verdict when the reduced one is the slower (:func:`precision_verdict`): a CPU without bf16
  instructions (AVX-512 BF16, AMX) emulates them, several times slower than fp32.

Each figure is the mean of ``iters`` timed calls after ``warmup`` untimed ones, with the device
synchronised around them (a step itself never waits for the device).
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import tempfile
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import msdpn_models
import torch
from msdpn_core.camera import size_text
from torch.utils.data import default_collate

from msdpn_bench.config import RunConfig
from msdpn_bench.model_cost import executed, profile
from msdpn_bench.run_models import default_input_method, model_inputs

if TYPE_CHECKING:
    from msdpn_data.handle import DatasetHandle

    from msdpn_bench.train import Trainer

#: Autocast dtype -> the name a row gives the precision.
PRECISIONS = {None: "fp32", torch.bfloat16: "bf16", torch.float16: "fp16"}


@dataclass(frozen=True)
class SpeedRow:
    """What :func:`measure_speed` measured for one model.

    Attributes:
        model, input_method, device, batch, input_size: what was measured, where; ``input_size``
            is ``(H, W)`` pixels.
        precision: ``"fp32"``, ``"bf16"`` or ``"fp16"``: what the forward and the step autocast to.
        macs: the paper's count of one forward pass per sample (:func:`~msdpn_bench.model_cost.profile`).
        executed_macs: the MACs one forward pass executes per sample (un-pooled zeros skipped).
        forward_samples_per_s: inference-mode forward passes.
        train_samples_per_s: training steps on a batch already on the device.
        loader_train_samples_per_s: training steps fed by the training DataLoader.
        loader_samples_per_s: the DataLoader alone, with ``loader_workers`` worker processes (0:
            the main process renders).
        matmul_macs_per_s: the device's square-matmul rate in ``precision``.
        fp32_train_samples_per_s: with a reduced ``precision``, the same training steps in fp32
            (``None`` for an fp32 row).
        cpu: the CPU's model name (:func:`cpu_name`).
    """

    model: str
    input_method: str
    device: str
    batch: int
    input_size: tuple[int, int]
    precision: str
    macs: int
    executed_macs: int
    forward_samples_per_s: float
    train_samples_per_s: float
    loader_train_samples_per_s: float
    loader_samples_per_s: float
    loader_workers: int
    matmul_macs_per_s: float
    fp32_train_samples_per_s: float | None = None
    cpu: str = ""

    def share(self, samples_per_s: float, passes: int) -> float:
        """The share of the matmul rate ``samples_per_s`` reaches at ``passes`` forward passes'
        work per sample (1: a forward, 3: a training step)."""
        return passes * self.executed_macs * samples_per_s / self.matmul_macs_per_s

    def as_json(self) -> dict[str, Any]:
        """Every attribute, with the three shares (``forward_share``, ``train_share``,
        ``loader_train_share``) and, with a reduced precision, ``vs_fp32`` (its training steps'
        speed over fp32's, below 1 when it is the slower): the ``--speed --json`` record."""
        return {
            "model": self.model, "input_method": self.input_method, "device": self.device,
            "batch": self.batch, "input_size": list(self.input_size), "precision": self.precision,
            "macs": self.macs, "executed_macs": self.executed_macs,
            "forward_samples_per_s": round(self.forward_samples_per_s, 3),
            "train_samples_per_s": round(self.train_samples_per_s, 3),
            "loader_train_samples_per_s": round(self.loader_train_samples_per_s, 3),
            "loader_samples_per_s": round(self.loader_samples_per_s, 3),
            "loader_workers": self.loader_workers,
            "matmul_macs_per_s": round(self.matmul_macs_per_s),
            "forward_share": round(self.share(self.forward_samples_per_s, 1), 4),
            "train_share": round(self.share(self.train_samples_per_s, 3), 4),
            "loader_train_share": round(self.share(self.loader_train_samples_per_s, 3), 4),
            "fp32_train_samples_per_s": None if self.fp32_train_samples_per_s is None
            else round(self.fp32_train_samples_per_s, 3),
            "vs_fp32": None if self.fp32_train_samples_per_s is None
            else round(self.train_samples_per_s / self.fp32_train_samples_per_s, 3),
            "cpu": self.cpu,
        }


def measure_speed(name: str, *, input_size: tuple[int, int] = (228, 304), input_method: str | None = None,
                  args: dict[str, Any] | None = None, device: str = "auto", batch: int = 20,
                  overrides: tuple[str, ...] | list[str] = (), warmup: int = 2, iters: int = 3) -> SpeedRow:
    """Measure one registered model (see the module docstring).

    Args:
        name: the model; ``input_method`` defaults to its first of proj-d, ref-d, rgb.
        input_size: ``(H, W)`` pixels.
        args: builder arguments.
        device: ``"auto"``, ``"cpu"``, ``"cuda"``, ``"cuda:1"``...
        batch: samples per forward and per step.
        overrides: ``--set`` items on the paper preset (``amp=bf16``, ``compile=true``,
            ``data.num_workers=8``...); the weights are random (``weights=null``) unless one says
            otherwise.
        warmup: untimed calls of each figure before the timed ones.
        iters: timed calls of each figure; the loader's epoch is ``iters`` batches.
    """
    from msdpn_bench.config import build_config

    method = input_method or default_input_method(name)
    h, w = input_size
    # first: a bad setting fails before any work; the --set items may change any of these
    cfg = build_config("paper", overrides=overrides, start={
        "model": name, "input_method": method, "data.size": (h, w), "optim.batch_size": batch,
        "weights": None, "device": device, f"model_args.{name}": args or {}})
    with scratch_trainer(cfg, batch * iters) as trainer:
        dev = trainer.ctx.device
        batch_on_device = _batch_on_device(trainer, batch)
        inputs, kwargs, _ = model_inputs(batch_on_device, method, dev, trainer.channels_last, trainer.sparse)

        def forward() -> None:
            with torch.inference_mode(), trainer.autocast():
                trainer.net(*inputs, **kwargs)

        trainer.net.eval()
        forward_s = seconds_per_call(forward, warmup, iters, dev)
        trainer.net.train()
        train_s = seconds_per_call(lambda: trainer.train_step(batch_on_device), warmup, iters, dev)
        next(iter(trainer.loader()))  # starts the workers, which persist through the epochs below
        with_loader_s = _seconds_per_epoch(trainer.loader(), trainer.train_step, dev)
        loader_s = _seconds_per_epoch(trainer.loader(), lambda _batch: None, dev)
        workers, amp_dtype = trainer.loader().num_workers, trainer.amp_dtype
    fp32_s = None
    if amp_dtype is not None:  # the same steps in fp32, to say which precision is the faster here
        with scratch_trainer(cfg.replace(amp="off"), batch) as fp32:
            on_device = _batch_on_device(fp32, batch)
            fp32.net.train()
            fp32_s = seconds_per_call(lambda: fp32.train_step(on_device), warmup, iters, dev)
    rate = matmul_rate(str(dev), amp_dtype or torch.float32)
    return SpeedRow(name, method, str(dev), batch, (h, w), PRECISIONS[amp_dtype],
                    profile(name, input_size, method, args).macs, executed(name, input_size, method, args),
                    batch / forward_s, batch / train_s, batch / with_loader_s, batch / loader_s, workers, rate,
                    None if fp32_s is None else batch / fp32_s, cpu_name())


@contextlib.contextmanager
def scratch_dataset(size: tuple[int, int], frames: int, split: str = "train") -> Iterator[DatasetHandle]:
    """A store of ``frames`` frames of ``size`` ``(H, W)``, all in ``split``, written to a
    temporary folder for as long as the block runs (:func:`msdpn_data.scratch.make_store`: no
    dataset is needed, and the view renders without resampling)."""
    from msdpn_data.handle import DatasetHandle
    from msdpn_data.scratch import make_store

    with tempfile.TemporaryDirectory(prefix="msdpn-speed-") as tmp:
        handle = DatasetHandle(make_store(Path(tmp) / "speed.h5", frames=frames, size=size, splits=(split,)))
        try:
            yield handle
        finally:
            handle.close()


@contextlib.contextmanager
def scratch_trainer(cfg: RunConfig, frames: int) -> Iterator[Trainer]:
    """A :class:`~msdpn_bench.train.Trainer` of ``cfg`` on a :func:`scratch_dataset` of ``frames``
    training frames at its size, writing into the same temporary folder; closed after the block.
    The configuration's crop and frame limit are dropped (the scratch frames are the input size)."""
    from msdpn_bench.train import Trainer

    cfg = cfg.replace(data=dataclasses.replace(cfg.data, crop=None, max_train_frames=None))
    with scratch_dataset(cfg.size, frames) as handle:
        trainer = Trainer(cfg, handle, Path(handle.path).parent / "run", progress=False, echo=False)
        try:
            yield trainer
        finally:
            trainer.close()


@functools.cache
def matmul_rate(device: str = "cpu", dtype: torch.dtype = torch.float32) -> float:
    """Multiply-accumulates per second of a square ``dtype`` matmul on ``device`` (best of 3):
    1024^3 on a CPU; 8192^3, ten back to back, on a GPU, where a smaller one is bound by the
    kernel's launch rather than by the tensor cores."""
    dev = torch.device(device)
    n, repeat = (8192, 10) if dev.type == "cuda" else (1024, 1)
    a, b = torch.rand(n, n, device=dev, dtype=dtype), torch.rand(n, n, device=dev, dtype=dtype)
    best = float("inf")
    for _ in range(4):  # the first warms up
        synchronize(dev)
        start = time.perf_counter()
        for _ in range(repeat):
            torch.mm(a, b)
        synchronize(dev)
        best = min(best, time.perf_counter() - start)
    return repeat * n**3 / best


@functools.cache
def cpu_name() -> str:
    """The CPU's model name (``/proc/cpuinfo``'s ``model name``, else the platform's)."""
    import platform

    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.partition(":")[2].strip()
    return platform.processor() or platform.machine() or "unknown CPU"


@functools.cache
def cpu_flags() -> tuple[str, ...]:
    """This CPU's feature flags as Linux lists them in ``/proc/cpuinfo`` (``avx2``, ``fma``,
    ``avx512_bf16``...); empty where they cannot be told."""
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("flags"):
                return tuple(line.partition(":")[2].split())
    return ()


#: The flags of the instruction sets that speed up what this toolkit runs: vectors, bf16, int8.
VECTOR_FLAGS = ("avx2", "fma", "avx512f", "avx512_bf16", "avx512_vnni", "avx_vnni", "amx_bf16", "amx_int8")


def cpu_summary() -> str:
    """The CPU's model and the flags of :data:`VECTOR_FLAGS` it has, e.g. ``"AMD EPYC (avx2, fma)"``:
    what a timing depends on, for a table's or a plot's title."""
    found = [f for f in VECTOR_FLAGS if f in cpu_flags()]
    return f"{cpu_name()} ({', '.join(found) or 'no AVX2'})"


def cpu_bf16_instructions() -> tuple[str, ...]:
    """The bf16 instruction sets this CPU has (``avx512_bf16``, ``amx_bf16``), as Linux lists its
    flags in ``/proc/cpuinfo``; empty where it has none, or where it cannot be told."""
    return tuple(f for f in ("avx512_bf16", "amx_bf16") if f in cpu_flags())


def precision_verdict(row: SpeedRow) -> str | None:
    """One plain line on a reduced-precision row against fp32 on this machine, e.g. ``"msdpn:
    bf16 training steps are 3.1x slower than fp32 here (AMD EPYC, no AVX-512 BF16 or AMX
    instructions): keep amp=off on this machine"``; ``None`` for an fp32 row."""
    if row.fp32_train_samples_per_s is None:
        return None
    ratio = row.train_samples_per_s / row.fp32_train_samples_per_s
    where = row.device
    if row.device == "cpu":
        found = cpu_bf16_instructions()
        has = f"with {', '.join(found)}" if found else "no AVX-512 BF16 or AMX instructions"
        where = f"{row.cpu or cpu_name()}, {has}"
    if ratio < 1:
        return (f"{row.model}: {row.precision} training steps are {1 / ratio:.1f}x slower than fp32 here "
                f"({where}): keep amp=off on this machine")
    return f"{row.model}: {row.precision} training steps are {ratio:.1f}x faster than fp32 here ({where})"


def measure_many(names: list[str] | None = None, **options: Any) -> Iterator[SpeedRow]:
    """:func:`measure_speed` for ``names`` (default: every registered model), in turn; every
    name is looked up before the first is measured."""
    from msdpn_bench.run_models import card

    names = names or msdpn_models.list_models()
    for name in names:
        card(name)
    for name in names:
        yield measure_speed(name, **options)


def speed_table(rows: list[SpeedRow]) -> str:
    """A Markdown table: samples/s of each figure and the shares of the matmul rate."""
    lines = ["| model | input | device | batch | precision | forward /s | train step /s | with loader /s "
             "| loader alone /s (workers) | matmul GMAC/s | share: forward, step, with loader |",
             "|---|---|---|---:|---|---:|---:|---:|---:|---:|---|"]
    for r in rows:
        shares = (r.share(r.forward_samples_per_s, 1), r.share(r.train_samples_per_s, 3),
                  r.share(r.loader_train_samples_per_s, 3))
        lines.append(f"| {r.model} | {r.input_method} | {r.device} | {r.batch} | {r.precision} "
                     f"| {r.forward_samples_per_s:.1f} | {r.train_samples_per_s:.1f} "
                     f"| {r.loader_train_samples_per_s:.1f} | {r.loader_samples_per_s:.1f} ({r.loader_workers}) "
                     f"| {r.matmul_macs_per_s / 1e9:.0f} | " + ", ".join(f"{s:.0%}" for s in shares) + " |")
    size = size_text(rows[0].input_size) if rows else ""
    verdicts = [v for v in map(precision_verdict, rows) if v]
    return ("\n".join(lines) + f"\n\nsamples per second at {size} (HxW); shares count the executed MACs, 3x for a "
            "step\n" + "".join(f"\n{v}\n" for v in verdicts))


def _batch_on_device(trainer: Trainer, batch: int) -> dict[str, torch.Tensor]:
    """The tensors of the first ``batch`` training samples, collated as the DataLoader collates
    them, on the trainer's device."""
    samples = default_collate([trainer.train_set[i] for i in range(batch)])
    return {key: v.to(trainer.ctx.device) for key, v in samples.items() if isinstance(v, torch.Tensor)}


def synchronize(device: torch.device) -> None:
    """Wait for ``device``'s queued work (a CUDA device; nothing to wait for on a CPU)."""
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def seconds_per_call(fn: Callable[[], Any], warmup: int, iters: int, device: torch.device) -> float:
    """Mean seconds of ``fn()`` over ``iters`` calls after ``warmup`` untimed ones."""
    for _ in range(warmup):
        fn()
    synchronize(device)
    start = time.perf_counter()
    for _ in range(iters):
        fn()
    synchronize(device)
    return (time.perf_counter() - start) / iters


def _seconds_per_epoch(loader: Any, step: Callable[[Any], Any], device: torch.device) -> float:
    """Mean seconds per batch of one epoch of ``loader``, each batch handed to ``step``."""
    synchronize(device)
    start, batches = time.perf_counter(), 0
    for batch in loader:
        step(batch)
        batches += 1
    synchronize(device)
    return (time.perf_counter() - start) / batches
