"""How long a run will take on this machine, before it runs (``--dry-run``).

The estimate times the run itself, in small: a few training steps of the run's model at its
input size, batch and precision, fed by its own training loader, the checkpoint it writes after
each epoch, and a few evaluation batches, each on a small store written for the purpose
(:func:`msdpn_bench.speed.scratch_dataset`). A run then costs its steps, epochs and evaluation
batches times those figures (:func:`run_seconds`).

The figures are measured once per machine and kept in the msdpn cache folder
(``$MSDPN_CACHE/timings/``, default ``~/.cache/msdpn/timings/``), one small JSON file per
:func:`timing_key`: everything that changes them (the CPU or GPU model, torch's version and
threads, the model and its builder arguments, the input method, the size, the batch, the
precision, the loader's and the step's settings). A plan measures only what no plan measured
before; a second plan reads every figure back. Each figure says where it came from
(:class:`Figure`: timed now, kept from before, or scaled), and the plan's table says it beside
each estimate, so the dry run prints nothing else. A run that
trains replaces the seconds per step of its figure with its own average (:func:`learn_from_run`):
a few timed steps can catch the machine busy, and a figure caught so would otherwise stand for
good.

Measuring has a budget: a process spends at most ``$MSDPN_ESTIMATE_BUDGET`` seconds
(:data:`DEFAULT_BUDGET_S`) timing figures, so that the first dry run of the paper's runs on a CPU
(many seconds a step) stays minutes. A figure whose timing would not fit in what is left is
scaled instead from the reference run's (:func:`reference_config`, always measured: the quick
preset's MSDPN, seconds) by the executed multiply-accumulates of a batch, and is not cached: a
later plan with budget left measures it. ``MSDPN_ESTIMATE_BUDGET=0`` measures the reference alone.

What a small store at the input size leaves out: a dataset stored at another size is resampled
by the loader (a few percent of a CPU step), and a machine busier or idler than when the figures
were measured trains slower or faster. ``msdpn-bench profile --speed`` measures the parts.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import math
import os
import statistics
import time
from datetime import date
from pathlib import Path
from typing import Any, NamedTuple

import torch
from msdpn_core.errors import MsdpnError

from msdpn_bench.config import RunConfig
from msdpn_bench.distributed import pick_device

#: Training steps (evaluation batches) timed after the untimed first one, at most ...
TIMED = 3
#: ... and no more once this many seconds are timed: a step of the paper's runs on a CPU takes
#: many seconds, and one already tells its cost to a few percent.
BUDGET_S = 10.0
#: Bump when what a figure measures changes, so that figures cached before are measured again.
TIMING_VERSION = 1
#: Seconds a process may spend timing figures when ``$MSDPN_ESTIMATE_BUDGET`` does not say.
DEFAULT_BUDGET_S = 120.0
BUDGET_ENV = "MSDPN_ESTIMATE_BUDGET"
#: Steps a run must have trained in one go before its average replaces a measured figure.
RUN_STEPS = 20

#: Where a figure came from, as the plan's table says it: timed by this plan, kept in the cache
#: by an earlier plan or run, or scaled from the reference run's (past the budget).
SOURCES = ("timed", "kept", "scaled")

#: Seconds this process has spent timing figures.
_spent = 0.0


class Figure(NamedTuple):
    """A figure of a run on this machine and where it came from (one of :data:`SOURCES`)."""

    seconds: dict[str, float]
    source: str


def timings_dir() -> Path:
    """Where measured figures are cached: ``timings/`` in the msdpn cache folder."""
    from msdpn_data.catalog import cache_dir

    return cache_dir() / "timings"


def timing_key(cfg: RunConfig, kind: str) -> dict[str, Any]:
    """What figure ``kind`` (``"train"``: seconds per step and per checkpoint; ``"eval"``:
    seconds per evaluation batch) of ``cfg`` depends on, as a JSON-ready mapping."""
    from msdpn_bench.speed import PRECISIONS, cpu_name
    from msdpn_bench.train import amp_mode

    cfg = cfg.resolved()
    device = pick_device(cfg.device)
    precision = amp_mode(cfg.amp, device)[0]
    key: dict[str, Any] = {
        "kind": kind, "version": TIMING_VERSION, "cpu": cpu_name(), "torch": torch.__version__,
        "threads": torch.get_num_threads(), "device": device.type,
        "gpu": torch.cuda.get_device_name(device) if device.type == "cuda" else None,
        "model": cfg.model, "model_args": cfg.builder_args, "input_method": cfg.input_method,
        "size": list(cfg.size), "precision": PRECISIONS[precision],
        "channels_last": cfg.channels_last, "compile": cfg.compile,
    }
    if kind == "train":
        o = cfg.optim
        key |= {"batch": o.batch_size, "micro_batches": o.micro_batches, "loss": cfg.loss_kind,
                "loss_stages": cfg.loss.stages, "augment": cfg.data.augment, "workers": cfg.data.num_workers,
                "deterministic": cfg.deterministic}
    else:
        key |= {"batch": cfg.eval.batch_size}
    return key


def timing_file(key: dict[str, Any]) -> Path:
    """The cache file of ``key``: a digest of it, in :func:`timings_dir`."""
    digest = hashlib.sha256(json.dumps(key, sort_keys=True, default=str).encode()).hexdigest()[:16]
    return timings_dir() / f"{key['kind']}-{key['model']}-{digest}.json"


def timing(cfg: RunConfig, kind: str) -> dict[str, float]:
    """Figure ``kind`` of ``cfg`` on this machine, seconds (:func:`figure`)."""
    return figure(cfg, kind).seconds


def figure(cfg: RunConfig, kind: str) -> Figure:
    """Figure ``kind`` of ``cfg`` on this machine (:func:`timing_key`): read from the cache
    (``"kept"``), or measured now and cached (``"timed"``), or, past the budget, scaled from the
    reference run's (``"scaled"``, not cached). ``"train"``: ``{"step_s", "save_s"}``;
    ``"eval"``: ``{"batch_s"}``."""
    global _spent
    key = timing_key(cfg, kind)
    path = timing_file(key)
    saved = _read(path, key)
    if saved is not None:
        return Figure(saved, "kept")
    reference = reference_config(cfg)
    if timing_key(reference, kind) != key:
        guess = _scaled_from(timing(reference, kind), reference, cfg, kind)
        cost = 2 * (guess["step_s"] if kind == "train" else guess["batch_s"])  # the warm-up and one timed
        if _spent + cost > budget_s():
            return Figure(guess, "scaled")
    start = time.perf_counter()
    seconds = measure_train(cfg) if kind == "train" else measure_eval(cfg)
    _spent += time.perf_counter() - start
    _write(path, key, seconds, "timed steps")
    return Figure(seconds, "timed")


def learn_from_run(cfg: RunConfig, steps: int, seconds: float) -> None:
    """Replace the seconds per step of ``cfg``'s cached training figure by a real run's
    average, ``seconds`` over ``steps`` (at least :data:`RUN_STEPS`; fewer, or no figure
    cached, leave the cache as it is: the next plan that needs one times it)."""
    if steps < RUN_STEPS or seconds <= 0:
        return
    key = timing_key(cfg, "train")
    path = timing_file(key)
    saved = _read(path, key)
    if saved is not None:
        _write(path, key, {**saved, "step_s": seconds / steps}, f"a run of {steps} steps")


def _read(path: Path, key: dict[str, Any]) -> dict[str, float] | None:
    """The figure kept in ``path`` if it is ``key``'s, else None (also when unreadable)."""
    with contextlib.suppress(FileNotFoundError, ValueError, KeyError, TypeError):
        saved = json.loads(path.read_text())
        if saved["key"] == json.loads(json.dumps(key, default=str)):
            return {k: float(v) for k, v in saved["seconds"].items()}
    return None


def _write(path: Path, key: dict[str, Any], seconds: dict[str, float], source: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps({"key": key, "seconds": seconds, "measured": date.today().isoformat(),
                               "from": source}, indent=2, default=str) + "\n")
    os.replace(tmp, path)  # a plan beside this one reads the whole file or none


def budget_s() -> float:
    """Seconds a process may spend timing figures: ``$MSDPN_ESTIMATE_BUDGET`` or
    :data:`DEFAULT_BUDGET_S`."""
    text = os.environ.get(BUDGET_ENV, "").strip()
    if not text:
        return DEFAULT_BUDGET_S
    try:
        value = float(text)
    except ValueError:
        value = -1.0
    if not value >= 0:
        raise MsdpnError(f"{BUDGET_ENV}={text!r}: expected seconds, a number >= 0")
    return value


def reference_config(cfg: RunConfig) -> RunConfig:
    """The run every scaled figure is scaled from: the quick preset's MSDPN (1 stage) with
    proj-d at 72x96, batch 8, on ``cfg``'s device and precision (a few seconds to time on a CPU)."""
    from msdpn_bench.config import build_config

    return build_config("quick", start={"input_method": "proj-d", "device": cfg.device, "amp": cfg.amp,
                                        "channels_last": cfg.channels_last})


def _scaled_from(seconds: dict[str, float], reference: RunConfig, cfg: RunConfig, kind: str) -> dict[str, float]:
    """``reference``'s figure ``seconds`` scaled to ``cfg``: steps and batches by the executed
    multiply-accumulates of a batch (:func:`msdpn_bench.model_cost.executed`), the checkpoint's
    writing by the parameters."""
    from msdpn_bench.model_cost import executed, profile

    def work(c: RunConfig) -> float:
        batch = c.optim.batch_size if kind == "train" else c.eval.batch_size
        return executed(c.model, c.size, c.input_method, c.builder_args) * batch

    scaled = {k: v * work(cfg) / work(reference) for k, v in seconds.items() if k != "save_s"}
    if "save_s" in seconds:
        params = [profile(c.model, c.size, c.input_method, c.builder_args).params for c in (cfg, reference)]
        scaled["save_s"] = seconds["save_s"] * params[0] / params[1]
    return scaled


def measure_train(cfg: RunConfig) -> dict[str, float]:
    """``{"step_s", "save_s"}``: seconds per training step of ``cfg`` fed by its loader (the
    first, which warms up, untimed; then the median of up to :data:`TIMED`, within
    :data:`BUDGET_S`: what a long run sees, where the fastest would be the step least disturbed
    by other work), and seconds to write its checkpoint."""
    from msdpn_bench.speed import scratch_trainer

    with scratch_trainer(cfg.replace(weights=None), cfg.optim.batch_size * (1 + TIMED)) as trainer:
        device = trainer.ctx.device
        trainer.net.train()
        trainer.sampler.set_epoch(0)
        times = _timed(trainer.loader(), trainer.train_step, device)
        start = time.perf_counter()
        trainer.save()
        save_s = time.perf_counter() - start
    return {"step_s": statistics.median(times), "save_s": save_s}


def measure_eval(cfg: RunConfig) -> dict[str, float]:
    """``{"batch_s"}``: seconds per evaluation batch of ``cfg``'s model, rendered by its
    evaluation view (the first batch untimed; the median of the rest, as :func:`measure_train`)."""
    from torch.utils.data import DataLoader

    from msdpn_bench import run_views
    from msdpn_bench.evaluate import evaluate_model
    from msdpn_bench.run_models import build_model
    from msdpn_bench.speed import scratch_dataset

    size = cfg.eval.batch_size
    model, device = build_model(cfg), pick_device(cfg.device)
    with scratch_dataset(cfg.size, size * (1 + TIMED), split="test") as handle:
        # no crop: the scratch frames are the input size already
        view = run_views.view(cfg.replace(data=dataclasses.replace(cfg.data, crop=None)), handle, "test", train=False)
        batches = DataLoader(range(len(view)), batch_size=size)  # index batches: one evaluation each

        def evaluate(indices: torch.Tensor) -> None:
            subset = torch.utils.data.Subset(view, indices.tolist())
            evaluate_model(model, subset, cfg.input_method, units=handle.depth_units, batch_size=size, device=device)

        times = _timed(batches, evaluate, device)
    return {"batch_s": statistics.median(times)}


def run_seconds(cfg: RunConfig, train_frames: int, eval_frames: int, evaluations: int = 1) -> float:
    """Seconds to train ``cfg`` on ``train_frames`` frames and evaluate it ``evaluations`` times
    on ``eval_frames`` (:func:`run_estimate`)."""
    return run_estimate(cfg, train_frames, eval_frames, evaluations)[0]


def run_estimate(cfg: RunConfig, train_frames: int, eval_frames: int,
                 evaluations: int = 1) -> tuple[float, tuple[str, ...]]:
    """Seconds to train ``cfg`` on ``train_frames`` frames and evaluate it ``evaluations`` times
    on ``eval_frames``, on the device the run would use: its steps (``train_frames //
    optim.batch_size`` per epoch) and checkpoints (one per epoch) and its evaluation batches,
    at the figures :func:`figure` gives for them here; and where those came from (of
    :data:`SOURCES`, each once, in that order)."""
    seconds, sources = 0.0, set()
    steps = train_frames // cfg.optim.batch_size
    if steps:
        train = figure(cfg, "train")
        seconds += cfg.optim.epochs * (steps * train.seconds["step_s"] + train.seconds["save_s"])
        sources.add(train.source)
    batches = math.ceil(eval_frames / cfg.eval.batch_size) * evaluations
    if batches:
        evaluation = figure(cfg, "eval")
        seconds += batches * evaluation.seconds["batch_s"]
        sources.add(evaluation.source)
    return seconds, tuple(s for s in SOURCES if s in sources)


def _timed(items: Any, step: Any, device: torch.device) -> list[float]:
    """Seconds of each ``step(item)`` over ``items`` (fetching the item included), after the
    first; stops after :data:`TIMED` timed ones or once :data:`BUDGET_S` are timed."""
    from msdpn_bench.speed import synchronize

    times: list[float] = []
    start = time.perf_counter()
    for n, item in enumerate(items):
        step(item)
        synchronize(device)
        now = time.perf_counter()
        if n:
            times.append(now - start)
        start = now
        if len(times) >= TIMED or sum(times) >= BUDGET_S:
            break
    if not times:
        raise RuntimeError("estimate: nothing was timed (the scratch store gave one batch)")
    return times
