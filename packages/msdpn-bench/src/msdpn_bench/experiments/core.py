"""The loop every table and figure shares: a plan of runs and evaluations, then train or reuse,
evaluate, profile.

A :class:`Runner` is one dataset, one output folder and one run cache. Each :class:`Run` trains
into ``<cache>/<model>-<input method>-<key>``, where ``key`` hashes the run's training settings
and the store's identity (:meth:`RunConfig.key`,
:attr:`msdpn_data.handle.DatasetHandle.identity`): a folder whose checkpoint is complete is
reused as it is, a partial one is resumed, so every command that shares a cache (``compare``,
``ablation``, ``sweep-dropout``, ``reproduce``) trains a given run once, and evaluates it once
per scan dropout (:meth:`Runner.evaluate` keeps each result in the run's folder). An experiment
(:mod:`msdpn_bench.experiments.registry`) only says which runs and evaluations make its table
or figure: a :class:`Plan`, which :meth:`Runner.measure` carries out.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from msdpn_core.atomic import atomic_write
from msdpn_data.handle import DatasetHandle
from msdpn_data.views import DropoutConfig

from msdpn_bench import __version__
from msdpn_bench.checkpoint import checkpoint_meta
from msdpn_bench.config import RunConfig
from msdpn_bench.distributed import pick_device
from msdpn_bench.evaluate import EvalResult, evaluate
from msdpn_bench.models import check_input_method
from msdpn_bench.profile import ModelProfile, profile
from msdpn_bench.train import LAST, train

Echo = Callable[[str], None]


@dataclass(frozen=True)
class Run:
    """One training run and the folder it lives in."""

    config: RunConfig
    folder: Path

    @property
    def model(self) -> str:
        return self.config.model

    @property
    def input_method(self) -> str:
        return self.config.input_method

    @property
    def checkpoint(self) -> Path:
        """The run's ``last.safetensors``."""
        return self.folder / LAST

    def is_complete(self) -> bool:
        """True when the folder holds a finished run's checkpoint."""
        return self.checkpoint.is_file() and bool(checkpoint_meta(self.checkpoint).get("complete"))


@dataclass(frozen=True)
class Evaluation:
    """One measurement a table or figure needs: ``run`` evaluated on its evaluation split, with
    the run's own scan dropout or ``dropout``; ``name`` is what its progress line says, and
    ``about`` whatever the experiment wants to know of it when it writes (a sweep's point)."""

    name: str
    run: Run
    dropout: DropoutConfig | None = None
    about: Any = None


@dataclass(frozen=True)
class Plan:
    """What an experiment needs: the runs, each with the name its progress line and the
    ``--dry-run`` plan show, and the evaluations of those runs, in the order they are wanted."""

    runs: list[tuple[str, Run]]
    evaluations: list[Evaluation]

    @classmethod
    def each_once(cls, named: Sequence[tuple[str, Run]]) -> Plan:
        """Every run evaluated once, as it was trained: a table's rows."""
        return cls(list(named), [Evaluation(name, run) for name, run in named])

    def __add__(self, other: Plan) -> Plan:
        return Plan(self.runs + other.runs, self.evaluations + other.evaluations)


@dataclass(frozen=True)
class Measured:
    """An evaluation after :meth:`Runner.measure`: its result, its run's size, what it took.

    Attributes:
        timing: ``train_s`` and ``evaluate_s`` (seconds) and ``cached`` (reused as it was).
    """

    evaluation: Evaluation
    result: EvalResult
    profile: ModelProfile
    timing: dict[str, Any] = field(default_factory=dict)

    @property
    def run(self) -> Run:
        return self.evaluation.run

    def log(self, **extra: Any) -> dict[str, Any]:
        """The run's entry in the experiment's ``*runs.json``."""
        return {"model": self.run.model, "input_method": self.run.input_method,
                "model_args": self.run.config.builder_args, "folder": str(self.run.folder),
                **self.timing, **extra, "metrics": self.result.overall.as_dict()}


class Runner:
    """Runs on one dataset, into one run cache, for one output folder.

    Args:
        dataset: the dataset every run trains and is evaluated on.
        out: the folder for the experiment's files (created when the first is written).
        cache: where runs live (default ``<out>/runs``); share it between experiments to reuse.
        progress: progress bars while training and evaluating.
        echo: where the one-line progress reports go.
        device: where runs are evaluated (``"auto"``: CUDA when present); each run trains on
            its configuration's ``device``.
    """

    def __init__(self, dataset: DatasetHandle, out: str | Path, *, cache: str | Path | None = None,
                 progress: bool = True, echo: Echo = print, device: str = "auto") -> None:
        self.dataset = dataset
        self.out = Path(out)
        self.cache = Path(cache) if cache is not None else self.out / "runs"
        self.progress, self.echo, self.device = progress, echo, device
        self._started, self._cpu_started = time.perf_counter(), time.process_time()

    def plan(self, cfg: RunConfig) -> Run:
        """The run of ``cfg`` (its loss resolved for its model); refuses a model that is not
        registered or does not take the configured input method."""
        cfg = cfg.resolved()
        check_input_method(cfg.model, cfg.input_method)
        return Run(cfg, self.cache / f"{cfg.model}-{cfg.input_method}-{cfg.key(self.dataset.identity)}")

    def train(self, run: Run, what: str) -> bool:
        """Make sure ``run`` is trained: reuse it, resume it or train it. True when reused."""
        if run.is_complete():
            self.echo(f"{what}: reusing {run.folder}")
            return True
        self.echo(f"{what}: training into {run.folder}")
        train(run.config, self.dataset, run.folder, resume=True, progress=self.progress)
        return False

    def evaluate(self, run: Run, *, dropout: DropoutConfig | None = None) -> EvalResult:
        """``run``'s checkpoint on its evaluation split (with another scan dropout, if given).

        The result is kept in ``<run>/evaluations/<key>.json``. The key hashes the checkpoint
        file (its size and modification time), the store's identity, the dropout, the device
        type and msdpn-bench's version. So the experiments that share a run, and a rerun after an
        interruption, evaluate it once; a retrained or resumed run is evaluated afresh."""
        path = run.folder / "evaluations" / f"{self._evaluation_key(run, dropout)}.json"
        with contextlib.suppress(FileNotFoundError, ValueError, KeyError, TypeError):
            return EvalResult.from_dict(json.loads(path.read_text()))  # unreadable: evaluate again
        result = evaluate(run.checkpoint, self.dataset, dropout=dropout, device=self.device, progress=self.progress)
        path.parent.mkdir(exist_ok=True)
        with atomic_write(path) as tmp:  # a killed or full-disk write leaves no half a file to read back
            tmp.write_text(result.to_json())
        return result

    def _evaluation_key(self, run: Run, dropout: DropoutConfig | None) -> str:
        stat = run.checkpoint.stat()
        what = {"checkpoint": [stat.st_size, stat.st_mtime_ns], "dataset": self.dataset.identity,
                "dropout": None if dropout is None else dataclasses.asdict(dropout),
                "device": pick_device(self.device).type, "version": __version__}
        return hashlib.sha256(json.dumps(what, sort_keys=True).encode()).hexdigest()[:16]

    def measure(self, plan: Plan) -> list[Measured]:
        """Train or reuse each run of ``plan`` in turn and evaluate it as the plan asks, one line
        each to ``echo``; the results in the order of ``plan.evaluations``."""
        results: dict[int, Measured] = {}
        for i, (name, run) in enumerate(plan.runs, 1):
            what = f"[{i}/{len(plan.runs)}] {name}"
            t0 = time.perf_counter()
            cached = self.train(run, what)
            train_s = round(time.perf_counter() - t0, 2)
            cfg = run.config
            size = profile(run.model, cfg.size, run.input_method, cfg.builder_args)
            for k, e in enumerate(plan.evaluations):
                if e.run.folder != run.folder or k in results:
                    continue
                t1 = time.perf_counter()
                result = self.evaluate(run, dropout=e.dropout)
                timing = {"train_s": train_s, "evaluate_s": round(time.perf_counter() - t1, 2), "cached": cached}
                results[k] = Measured(e, result, size, timing)
                m = result.overall
                label = what if e.name == name else e.name
                self.echo(f"{label}: RMSE {m.rmse:.4g} {m.units}, REL {m.rel:.4f}, d1 {m.delta1:.2f}%")
        return [results[k] for k in range(len(plan.evaluations))]

    def plan_entries(self, plan: Plan) -> list[dict[str, Any]]:
        """What ``--dry-run`` shows of a plan: one entry per run (:meth:`plan_entry`)."""
        counts = {run.folder: sum(e.run.folder == run.folder for e in plan.evaluations) for _, run in plan.runs}
        return [self.plan_entry(run, name, counts[run.folder]) for name, run in plan.runs]

    def plan_entry(self, run: Run, name: str, evaluations: int = 1) -> dict[str, Any]:
        """What ``--dry-run`` shows of a run: the model, its arguments, input method, loss, epochs,
        training frames, how often it is evaluated, whether it is cached, and how long it would
        take here."""
        from msdpn_bench.estimate import run_seconds

        cfg = run.config
        sizes = self.dataset.split_sizes
        frames = sizes.get(cfg.data.train_split, 0)
        if cfg.data.max_train_frames is not None:
            frames = min(frames, cfg.data.max_train_frames)
        cached = run.is_complete()
        eval_frames = sizes.get(cfg.data.eval_split, 0)
        seconds = run_seconds(cfg, 0 if cached else frames, eval_frames, evaluations)
        return {"run": name, "model": run.model, "model_args": cfg.builder_args, "input_method": run.input_method,
                "loss": cfg.loss_kind, "loss_stages": cfg.loss.stages, "epochs": cfg.optim.epochs,
                "batch_size": cfg.optim.batch_size, "frames": frames, "size": list(cfg.size),
                "weights": cfg.weights, "cached": cached, "evaluations": evaluations,
                "estimated_s": round(seconds, 1), "folder": str(run.folder)}

    def path(self, name: str) -> Path:
        """``<out>/<name>``, the output folder created if needed."""
        self.out.mkdir(parents=True, exist_ok=True)
        return self.out / name

    def write_log(self, name: str, runs: Sequence[dict[str, Any]], **extra: Any) -> Path:
        """``<out>/<name>``: the dataset, the runs (folders, timings, metrics) and the wall and
        CPU time since the runner began."""
        path = self.path(name)
        path.write_text(json.dumps(
            {"dataset": self.dataset.identity, "store": str(self.dataset.path), **extra,
             "wall_s": round(time.perf_counter() - self._started, 1),
             "cpu_s": round(time.process_time() - self._cpu_started, 1), "runs": list(runs)},
            indent=2, default=str) + "\n")
        return path


def format_plan(entries: Sequence[dict[str, Any]]) -> str:
    """A ``--dry-run`` plan as a Markdown table, with the total estimated time."""
    lines = ["| run | model | input | loss | epochs | frames | cached | estimated |",
             "|---|---|---|---|---:|---:|---|---:|"]
    for e in entries:
        args = ", ".join(f"{k}={v}" for k, v in sorted(e["model_args"].items()))
        model = f"{e['model']} ({args})" if args else e["model"]
        lines.append(f"| {e['run']} | {model} | {e['input_method']} | {e['loss']} | {e['epochs']} | "
                     f"{e['frames']} | {'yes' if e['cached'] else 'no'} | {_duration(e['estimated_s'])} |")
    total = sum(e["estimated_s"] for e in entries)
    return "\n".join(lines) + f"\n\n{len(entries)} runs, about {_duration(total)} on this machine (an estimate)\n"


def _duration(seconds: float) -> str:
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"
