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
- the device's matmul rate in the precision the step autocasts to
  (:func:`msdpn_bench.estimate.matmul_rate`), and each figure's share of it: executed MACs per
  sample (:func:`msdpn_bench.profile.executed`) times samples/s, three times that for a step
  (the forward, the input gradients and the weight gradients), over the rate.

Each figure is the mean of ``iters`` timed calls after ``warmup`` untimed ones, with the device
synchronised around them (a step itself never waits for the device).
"""

from __future__ import annotations

import tempfile
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import msdpn_models
import torch
from torch.utils.data import default_collate

from msdpn_bench.models import model_inputs
from msdpn_bench.profile import default_input_method, executed, profile

#: Autocast dtype -> the name a row gives the precision.
PRECISIONS = {None: "fp32", torch.bfloat16: "bf16", torch.float16: "fp16"}


@dataclass(frozen=True)
class SpeedRow:
    """What :func:`measure_speed` measured for one model.

    Attributes:
        model, input_method, device, batch, input_size: what was measured, where; ``input_size``
            is ``(H, W)`` pixels.
        precision: ``"fp32"``, ``"bf16"`` or ``"fp16"``: what the forward and the step autocast to.
        macs: the paper's count of one forward pass per sample (:func:`~msdpn_bench.profile.profile`).
        executed_macs: the MACs one forward pass executes per sample (un-pooled zeros skipped).
        forward_samples_per_s: inference-mode forward passes.
        train_samples_per_s: training steps on a batch already on the device.
        loader_train_samples_per_s: training steps fed by the training DataLoader.
        loader_samples_per_s: the DataLoader alone, with ``loader_workers`` worker processes (0:
            the main process renders).
        matmul_macs_per_s: the device's square-matmul rate in ``precision``.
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

    def share(self, samples_per_s: float, passes: int) -> float:
        """The share of the matmul rate ``samples_per_s`` reaches at ``passes`` forward passes'
        work per sample (1: a forward, 3: a training step)."""
        return passes * self.executed_macs * samples_per_s / self.matmul_macs_per_s

    def as_json(self) -> dict[str, Any]:
        """Every attribute, with the three shares (``forward_share``, ``train_share``,
        ``loader_train_share``): the ``--speed --json`` record."""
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
    from msdpn_data.handle import DatasetHandle
    from msdpn_data.scratch import make_store

    from msdpn_bench.config import build_config
    from msdpn_bench.estimate import matmul_rate
    from msdpn_bench.train import Trainer

    method = input_method or default_input_method(name)
    h, w = input_size
    # first: a bad setting fails before any work; the --set items may change any of these
    cfg = build_config("paper", overrides=overrides, start={
        "model": name, "input_method": method, "data.size": (h, w), "optim.batch_size": batch,
        "weights": None, "device": device, f"model_args.{name}": args or {}})
    with tempfile.TemporaryDirectory(prefix="msdpn-speed-") as tmp:
        store = make_store(Path(tmp) / "speed.h5", frames=batch * iters, size=input_size, splits=("train",))
        trainer = Trainer(cfg, DatasetHandle(store), Path(tmp) / "run", progress=False, echo=False)
        try:
            dev = trainer.ctx.device
            batch_on_device = {key: v.to(dev) for key, v in _one_batch(trainer.train_set, batch).items()
                               if isinstance(v, torch.Tensor)}
            inputs, kwargs, _ = model_inputs(batch_on_device, method, dev, trainer.channels_last, trainer.sparse)

            def forward() -> None:
                with torch.inference_mode(), trainer.autocast():
                    trainer.net(*inputs, **kwargs)

            trainer.net.eval()
            forward_s = _seconds_per_call(forward, warmup, iters, dev)
            trainer.net.train()
            train_s = _seconds_per_call(lambda: trainer.train_step(batch_on_device), warmup, iters, dev)
            next(iter(trainer.loader()))  # starts the workers, which persist through the epochs below
            with_loader_s = _seconds_per_epoch(trainer.loader(), trainer.train_step, dev)
            loader_s = _seconds_per_epoch(trainer.loader(), lambda _batch: None, dev)
            workers, precision = trainer.loader().num_workers, PRECISIONS[trainer.amp_dtype]
        finally:
            trainer.close()
    rate = matmul_rate(str(dev), trainer.amp_dtype or torch.float32)
    return SpeedRow(name, method, str(dev), batch, (h, w), precision, profile(name, input_size, method, args).macs,
                    executed(name, input_size, method, args), batch / forward_s, batch / train_s,
                    batch / with_loader_s, batch / loader_s, workers, rate)


def measure_many(names: list[str] | None = None, **options: Any) -> Iterator[SpeedRow]:
    """:func:`measure_speed` for ``names`` (default: every registered model), in turn; every
    name is looked up before the first is measured."""
    from msdpn_bench.models import card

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
    size = f"{rows[0].input_size[0]}x{rows[0].input_size[1]}" if rows else ""
    return "\n".join(lines) + f"\n\nsamples per second at {size}; shares count the executed MACs, 3x for a step\n"


def _one_batch(dataset: Any, batch: int) -> dict[str, Any]:
    """The first ``batch`` samples of ``dataset``, collated as the DataLoader collates them."""
    return default_collate([dataset[i] for i in range(batch)])


def _synchronize(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def _seconds_per_call(fn: Callable[[], Any], warmup: int, iters: int, device: torch.device) -> float:
    """Mean seconds of ``fn()`` over ``iters`` calls after ``warmup`` untimed ones."""
    for _ in range(warmup):
        fn()
    _synchronize(device)
    start = time.perf_counter()
    for _ in range(iters):
        fn()
    _synchronize(device)
    return (time.perf_counter() - start) / iters


def _seconds_per_epoch(loader: Any, step: Callable[[Any], Any], device: torch.device) -> float:
    """Mean seconds per batch of one epoch of ``loader``, each batch handed to ``step``."""
    _synchronize(device)
    start, batches = time.perf_counter(), 0
    for batch in loader:
        step(batch)
        batches += 1
    _synchronize(device)
    return (time.perf_counter() - start) / batches
