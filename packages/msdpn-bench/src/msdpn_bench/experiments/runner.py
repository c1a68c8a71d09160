"""The loop every table and figure shares: a plan of runs and evaluations, then train or reuse,
profile, evaluate; with several seeds per row and at several training budgets if asked.

A :class:`Runner` is one dataset, one output folder and one run cache. Each run trains into
``<cache>/<model>-<input method>-<key>``, where ``key`` hashes the run's training settings and
the store's identity (:meth:`RunConfig.key`, :attr:`msdpn_data.handle.DatasetHandle.identity`):
a folder whose checkpoint is complete is reused as it is, a partial one is resumed, so every
command that shares a cache (``compare``, ``ablation``, ``sweep-dropout``, ``reproduce``) trains a
given run once, and evaluates it once per scan dropout (:meth:`Runner.evaluate` keeps each
result in the run's folder). An experiment (:mod:`msdpn_bench.experiments.registry`) only says
which runs and evaluations make its table or figure: a
:class:`~msdpn_bench.experiments.plan.Plan`, whose runs :meth:`Runner.plan_run` makes and which
:meth:`Runner.measure` carries out.

- **Seeds** (``seeds=N``): every row trains N times, seeds ``seed``, ``seed + 1``, ...; each seed
  draws its own sample order, the same for every row, so rows are compared seed by seed.
- **Budgets** (``budgets=(1, 4, 10)``): a budget multiplies the samples the configuration trains
  on (``max_train_frames`` x ``epochs``: the quick preset's 768). Each row trains once, to the
  largest budget, on every training frame (more frames first, then more epochs), keeping its
  weights at each budget's step; a point of the curve is that one run seen at that many
  samples, with that run's schedule, not a separate short run. Such a run stops after
  ``optim.steps`` and its cache key leaves out how far it trains, so a longer budget resumes it.
- **Budgets under ``optim.schedule = "wsd"``**: each budget's point is annealed, a short
  cooldown branched from the stable phase. A trial's stable phase (``optim.cooldown = 0``, its
  key without its length) trains to the last budget's cooldown start and keeps its whole state
  (weights, Adam, RNG, sampler position) where each budget's cooldown starts
  (:func:`~msdpn_bench.schedule.cooldown_start`); each budget's cooldown is a run of that
  budget's steps, in the folder its configuration keys, that starts from that state and ends
  with the weights of a wsd run trained straight to it. A longer budget resumes the stable
  phase, not a cooled copy. The cost: each budget's cooldown steps on top of the stable phase
  (with ``optim.cooldown = 0.2`` and budgets 1, 4, 10, 96 steps more than the 960 of one run).
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import math
import shutil
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from msdpn_core.atomic import atomic_write
from msdpn_core.errors import MsdpnError
from msdpn_data.handle import DatasetHandle
from msdpn_data.views import DropoutConfig

from msdpn_bench import __version__
from msdpn_bench.checkpoint import checkpoint_meta
from msdpn_bench.config import RunConfig
from msdpn_bench.distributed import pick_device
from msdpn_bench.estimate import BUDGET_ENV, budget_s, learn_from_run, run_estimate, timings_dir
from msdpn_bench.evaluate import EvalResult, evaluate
from msdpn_bench.experiments.plan import Cooldown, Evaluation, Measured, Plan, Point, Run, Trial
from msdpn_bench.metrics import check_extras
from msdpn_bench.model_cost import profile
from msdpn_bench.report.tables import LOSS_LABELS
from msdpn_bench.run_models import check_input_method
from msdpn_bench.run_views import render_spec
from msdpn_bench.schedule import cooldown_start
from msdpn_bench.train import kept_checkpoint, train

Echo = Callable[[str], None]


class Runner:
    """Runs on one dataset, into one run cache, for one output folder.

    Args:
        dataset: the dataset every run trains on, and is evaluated on unless ``test_dataset``.
        out: the folder for the experiment's files (created when the first is written).
        cache: where runs live (default ``<out>/runs``); share it between experiments to reuse.
        progress: progress bars while training and evaluating.
        echo: where the one-line progress reports go.
        device: where runs are evaluated (``"auto"``: CUDA when present); each run trains on
            its configuration's ``device``.
        seeds: how many seeds each row trains with (see the module docstring).
        budgets: the training budgets each row is evaluated at (see the module docstring).
        metrics: the metric groups every evaluation adds (``--metrics``:
            :data:`msdpn_bench.metrics.EXTRA_METRICS`).
        test_dataset: another store every run is evaluated on (its evaluation split), for
            training and test frames recorded apart (``compare --test-dataset``); ``None``:
            ``dataset``'s.
    """

    def __init__(self, dataset: DatasetHandle, out: str | Path, *, cache: str | Path | None = None,
                 progress: bool = True, echo: Echo = print, device: str = "auto", seeds: int = 1,
                 budgets: Sequence[float] = (), metrics: Sequence[str] = (),
                 test_dataset: DatasetHandle | None = None) -> None:
        if seeds < 1:
            raise MsdpnError(f"--seeds: expected 1 or more, got {seeds}")
        if any(not b > 0 for b in budgets):
            raise MsdpnError(f"--budgets: expected positive multiples of the preset's samples, got {list(budgets)}")
        if test_dataset is not None and test_dataset.depth_units != dataset.depth_units:
            raise MsdpnError(f"{test_dataset.path}: the test store's depth is in {test_dataset.depth_units}, the "
                             f"training store's ({dataset.path}) in {dataset.depth_units}: convert both alike")
        self.dataset = dataset
        self.eval_dataset = test_dataset or dataset
        self.out = Path(out)
        self.cache = Path(cache) if cache is not None else self.out / "runs"
        self.progress, self.echo, self.device = progress, echo, device
        self.seeds, self.budgets = seeds, tuple(sorted(set(budgets)))
        self.metrics = check_extras(tuple(dict.fromkeys(metrics)))
        self._started, self._cpu_started = time.perf_counter(), time.process_time()

    def plan_run(self, cfg: RunConfig, *, init_from: Path | None = None) -> Run:
        """The run of ``cfg`` (its loss resolved for its model), with this runner's seeds and
        budgets, starting from ``init_from``'s weights if given; refuses a model that is not
        registered or does not take the configured input method, and an evaluation split that
        serves no frame, before anything trains."""
        cfg = cfg.resolved()
        check_input_method(cfg.model, cfg.input_method)
        render_spec(cfg, train=True)  # refuses what no view could render (ref-d with lines) before training
        split, tested = cfg.data.eval_split, self.eval_dataset
        if not tested.served(split, cfg.data.include_flagged)[0]:
            raise MsdpnError(f"{tested.path}: {cfg.model} {cfg.input_method} would be evaluated on split "
                             f"{split!r}, which serves no frame (the store's splits: {tested.split_sizes}); "
                             "set data.eval_split")
        trained, steps = cfg, ()
        if self.budgets:
            unit = self.budget_samples(cfg)
            steps = tuple(max(1, math.floor(b * unit / cfg.optim.batch_size + 0.5)) for b in self.budgets)
            trained = cfg.replace(data=dataclasses.replace(cfg.data, max_train_frames=None),
                                  optim=dataclasses.replace(cfg.optim, steps=steps[-1]))
        start = None if init_from is None else _start_identity(init_from)
        identity = {**self.dataset.identity, **({"init_from": start} if start else {})}

        def trial(c: RunConfig, begin: Path | None = init_from, cooldowns: tuple[Cooldown, ...] = ()) -> Trial:
            return Trial(c, self.cache / f"{cfg.model}-{cfg.input_method}-{c.key(identity)}", begin, cooldowns)

        trials = []
        for i in range(self.seeds):
            seeded = trained.replace(seed=trained.seed + i)
            if steps and cfg.optim.schedule == "wsd":
                trials.append(self._stable_phase(seeded, steps, trial))
            else:
                trials.append(trial(seeded))
        return Run(cfg, tuple(trials), self.budgets, steps)

    @staticmethod
    def _stable_phase(cfg: RunConfig, steps: Sequence[int], trial: Callable[..., Trial]) -> Trial:
        """A ``"wsd"`` trial of ``cfg`` at the budgets' ``steps``: its stable phase, to the last
        cooldown's start, and a cooldown to each budget's step from its start."""
        def optim(**changes: Any) -> RunConfig:
            return cfg.replace(optim=dataclasses.replace(cfg.optim, **changes))

        stable = trial(optim(cooldown=0.0, steps=max(1, cooldown_start(cfg.optim, steps[-1]))))
        cooldowns = []
        for n in steps:
            branch = cooldown_start(cfg.optim, n)
            own = trial(optim(steps=n), None if branch else stable.init_from)
            cooldowns.append(Cooldown(own, branch, kept_checkpoint(stable.folder, branch) if branch else None))
        return dataclasses.replace(stable, cooldowns=tuple(cooldowns))

    def budget_samples(self, cfg: RunConfig) -> int:
        """Budget 1 of ``cfg``: the samples it trains on, ``optim.steps`` batches, or else
        ``max_train_frames`` (at most the frames the training split serves) times ``epochs``."""
        if cfg.optim.steps is not None:
            return cfg.optim.steps * cfg.optim.batch_size
        return self._train_frames(cfg) * cfg.optim.epochs

    def _train_frames(self, cfg: RunConfig) -> int:
        """The frames an epoch of ``cfg`` trains on: those its training split serves, at most
        ``data.max_train_frames``."""
        served = self.dataset.served(cfg.data.train_split, cfg.data.include_flagged)[0]
        return served if cfg.data.max_train_frames is None else min(served, cfg.data.max_train_frames)

    def train(self, run: Run, what: str) -> bool:
        """Make sure every trial of ``run`` is trained: reuse, resume, extend or train it. True
        when every trial was reused as it was."""
        reused = True
        for trial in run.trials:
            label = what if len(run.trials) == 1 else f"{what}, seed {trial.config.seed}"
            reused &= self._train(run, trial, label)
        return reused

    def _train(self, run: Run, trial: Trial, what: str) -> bool:
        if trial.cooldowns:
            return self._train_cooldowns(trial, what)
        final = run.budget_steps[-1] if run.budgets else None
        if final is not None and trial.checkpoint.is_file() and trial.trained_steps() >= final:
            missing = [n for n in run.budget_steps if not kept_checkpoint(trial.folder, n).is_file()]
            if missing:
                raise MsdpnError(f"{trial.folder}: trained to step {trial.trained_steps()}, but the weights at "
                                 f"step(s) {', '.join(map(str, missing))} were not kept; ask for budgets it "
                                 f"kept, or use another --cache")
        if run.is_trained(trial):
            self.echo(f"{what}: reusing {trial.folder}")
            return True
        if final is not None and trial.trained_steps():
            self.echo(f"{what}: extending {trial.folder} from step {trial.trained_steps()} to {final}")
        else:
            self.echo(f"{what}: training into {trial.folder}")
        self._fit(trial.config, trial, keep_at=run.budget_steps)
        return False

    def _train_cooldowns(self, trial: Trial, what: str) -> bool:
        """Train what ``trial``'s cooldowns still need: its stable phase to each of their branch
        steps (keeping its whole state there), then each cooldown from it. True when every
        cooldown was reused as it was."""
        todo = [c for c in trial.cooldowns if not c.trial.is_complete()]
        if not todo:
            self.echo(f"{what}: reusing the cooldowns of {trial.folder}")
            return True
        for branch in sorted({c.branch for c in todo if c.start and not c.trial.checkpoint.is_file()}):
            kept, done = kept_checkpoint(trial.folder, branch), trial.trained_steps()
            if kept.is_file():
                continue
            if done > branch:
                raise MsdpnError(f"{trial.folder}: its stable phase trained to step {done}, but its state at step "
                                 f"{branch} was not kept; ask for budgets it kept, or use another --cache")
            if done < branch:
                self.echo(f"{what}: {'extending' if done else 'training'} the stable phase {trial.folder}"
                          f"{f' from step {done}' if done else ''} to step {branch}")
                optim = dataclasses.replace(trial.config.optim, steps=branch)
                self._fit(trial.config.replace(optim=optim), trial)
            kept.parent.mkdir(exist_ok=True)
            with atomic_write(kept) as tmp:  # its whole state at the branch step: weights, Adam, RNG, position
                shutil.copyfile(trial.checkpoint, tmp)
        for c in todo:
            self.echo(f"{what}: cooling down from step {c.branch} to {c.steps} into {c.trial.folder}")
            self._fit(c.trial.config, c.trial, branch_from=c.start)
        return False

    def _fit(self, cfg: RunConfig, trial: Trial, *, keep_at: Sequence[int] = (),
             branch_from: Path | None = None) -> None:
        """Train ``cfg`` into ``trial``'s folder, resuming what it holds, else from ``branch_from``
        or ``trial``'s ``init_from``; its speed kept for the estimates."""
        begin = trial.init_from if not trial.checkpoint.is_file() and branch_from is None else None
        result = train(cfg, self.dataset, trial.folder, resume=True, init_from=begin, progress=self.progress,
                       keep_at=keep_at, branch_from=branch_from)
        learn_from_run(cfg, result.steps, result.seconds)

    def evaluate(self, run: Run | Trial, *, dropout: DropoutConfig | None = None,
                 checkpoint: Path | None = None, lines: int | None = None,
                 line_protocol: str | None = None) -> EvalResult:
        """A checkpoint of ``run`` (default: its :attr:`~Run.checkpoint`) on its evaluation split,
        with another scan dropout, or on ``lines`` N lines of the LiDAR, if given.

        The result is kept in ``<run>/evaluations/<key>.json``. The key hashes the checkpoint
        file (its size and modification time), the store's identity, the dropout, the lines
        and the metric groups (where given), the device type and msdpn-bench's version. So the
        experiments that share a run, and a rerun after an interruption, evaluate it once; a
        retrained or resumed run is evaluated afresh."""
        checkpoint = checkpoint or run.checkpoint
        key = self._evaluation_key(checkpoint, dropout, lines, line_protocol)
        path = run.folder / "evaluations" / f"{key}.json"
        with contextlib.suppress(FileNotFoundError, ValueError, KeyError, TypeError):
            return EvalResult.from_dict(json.loads(path.read_text()))  # unreadable: evaluate again
        result = evaluate(checkpoint, self.eval_dataset, dropout=dropout, device=self.device, progress=self.progress,
                          metrics=self.metrics, lines=lines, line_protocol=line_protocol)
        path.parent.mkdir(exist_ok=True)
        with atomic_write(path) as tmp:  # a killed or full-disk write leaves no half a file to read back
            tmp.write_text(result.to_json())
        return result

    def _evaluation_key(self, checkpoint: Path, dropout: DropoutConfig | None, lines: int | None,
                        line_protocol: str | None) -> str:
        stat = checkpoint.stat()
        what: dict[str, Any] = {
            "checkpoint": [checkpoint.name, stat.st_size, stat.st_mtime_ns], "dataset": self.eval_dataset.identity,
            "dropout": None if dropout is None else dataclasses.asdict(dropout),
            "device": pick_device(self.device).type, "version": __version__}
        # only where given: every evaluation kept before lines and metric groups keeps its key
        if lines is not None:
            what["lines"] = [lines, line_protocol]
        if self.metrics:
            what["metrics"] = list(self.metrics)
        return hashlib.sha256(json.dumps(what, sort_keys=True).encode()).hexdigest()[:16]

    def _points(self, e: Evaluation) -> tuple[Point, ...]:
        run, points = e.run, []
        for budget, steps in zip(run.budgets or (None,), run.budget_steps or (None,), strict=True):
            for trial in run.trials:
                checkpoint = run.checkpoint_of(trial, steps)
                meta = checkpoint_meta(checkpoint)
                result = self.evaluate(run.trial_at(trial, steps), dropout=e.dropout, checkpoint=checkpoint,
                                       lines=e.lines, line_protocol=e.line_protocol)
                points.append(Point(budget, trial.config.seed, int(meta["step"]), int(meta["samples"]),
                                    float(meta["train_seconds"]), result))
        return tuple(points)

    def measure(self, plan: Plan) -> list[Measured]:
        """Train or reuse each run of ``plan`` in turn and evaluate it as the plan asks (every seed
        at every budget), one line each to ``echo``; the results in the order of
        ``plan.evaluations``."""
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
                points = self._points(e)
                timing = {"train_s": train_s, "evaluate_s": round(time.perf_counter() - t1, 2), "cached": cached}
                results[k] = measured = Measured(e, points, size, timing)
                m = measured.result.overall
                label = what if e.name == name else e.name
                spread = f" ± {m.std('rmse'):.2g}" if m.seeds else ""
                self.echo(f"{label}: RMSE {m.rmse:.4g}{spread} {m.units}, REL {m.rel:.4f}, d1 {m.delta1:.2f}%")
        return [results[k] for k in range(len(plan.evaluations))]

    def plan_entries(self, plan: Plan) -> list[dict[str, Any]]:
        """What ``--dry-run`` shows of a plan: one entry per run (:meth:`plan_entry`)."""
        counts = {run.folder: sum(e.run.folder == run.folder for e in plan.evaluations) for _, run in plan.runs}
        return [self.plan_entry(run, name, counts[run.folder]) for name, run in plan.runs]

    def plan_entry(self, run: Run, name: str, evaluations: int = 1) -> dict[str, Any]:
        """What ``--dry-run`` shows of a run: the model, its arguments, input method, loss, epochs
        (or steps, with budgets), training frames, seeds, how often it is evaluated and on which
        split, whether it is cached, and how long it would take here (``estimate_from``: where
        the figures came from, :data:`msdpn_bench.estimate.SOURCES`)."""
        first = run.trials[0]
        cfg = first.config
        split = cfg.data.eval_split
        eval_frames, flagged = self.eval_dataset.served(split, cfg.data.include_flagged)
        frames = self._train_frames(cfg)
        cached = run.is_complete()
        steps_per_epoch = max(1, frames // cfg.optim.batch_size)
        if first.cooldowns:  # the stable phase, then each budget's cooldown
            cfg = cfg.replace(optim=dataclasses.replace(cfg.optim, steps=max(c.branch for c in first.cooldowns) + sum(
                c.steps - c.branch for c in first.cooldowns)))
        epochs = (cfg.optim.steps or 0) / steps_per_epoch if cfg.optim.steps else cfg.optim.epochs
        evals = evaluations * max(1, len(run.budgets))
        seconds, sources = (0.0, ()) if cached else run_estimate(
            dataclasses.replace(cfg, optim=dataclasses.replace(cfg.optim, epochs=max(1, round(epochs)))), frames,
            eval_frames, evals)
        seconds *= len(run.trials)
        return {"run": name, "model": run.model, "model_args": cfg.builder_args, "input_method": run.input_method,
                "loss": cfg.loss_kind, "loss_stages": cfg.loss.stages, "epochs": round(epochs, 2),
                "steps": cfg.optim.steps, "budgets": list(run.budgets), "seeds": [t.config.seed for t in run.trials],
                "batch_size": cfg.optim.batch_size, "frames": frames, "size": list(cfg.size),
                "weights": cfg.weights, "cached": cached, "evaluations": evaluations, "eval_split": split,
                "eval_frames": eval_frames, "flagged_left_out": flagged, "estimated_s": round(seconds, 1),
                "estimate_from": list(sources), "folder": str(run.folder)}

    def path(self, name: str) -> Path:
        """``<out>/<name>``, the output folder created if needed."""
        self.out.mkdir(parents=True, exist_ok=True)
        return self.out / name

    def write_log(self, name: str, runs: Sequence[dict[str, Any]], **extra: Any) -> Path:
        """``<out>/<name>``: the dataset, the runs (folders, timings, metrics) and the wall and
        CPU time since the runner began."""
        path = self.path(name)
        path.write_text(json.dumps(
            {"dataset": self.dataset.identity, "store": str(self.dataset.path),
             **({"test_dataset": self.eval_dataset.identity, "test_store": str(self.eval_dataset.path)}
                if self.eval_dataset is not self.dataset else {}), **extra,
             "wall_s": round(time.perf_counter() - self._started, 1),
             "cpu_s": round(time.process_time() - self._cpu_started, 1), "runs": list(runs)},
            indent=2, default=str) + "\n")
        return path


def _start_identity(checkpoint: Path) -> dict[str, Any]:
    """What a fine-tuned run's key records of the checkpoint it starts from: that run's own
    dataset and configuration, and how far it had trained (its header alone)."""
    meta = checkpoint_meta(checkpoint)
    return {"dataset": meta.get("dataset"), "config": meta.get("config"), "step": meta.get("step")}


#: What each source of an estimate means, for the plan's footer.
ESTIMATE_SOURCES = {
    "timed": "timed now on this machine, in small (kept in {dir} for the next plan)",
    "kept": "kept from an earlier plan or a run here",
    "scaled": "scaled from the reference run's by multiply-accumulates: timing it would pass "
              "${env} ({budget:g} s a process)",
}


def format_plan(entries: Sequence[dict[str, Any]]) -> str:
    """A ``--dry-run`` plan as a Markdown table, with the total estimated time and, in its
    footer, what each source of the estimates means."""
    lines = ["| run | model | input | loss | epochs | frames | cached | estimated |",
             "|---|---|---|---|---:|---:|---|---:|"]
    for e in entries:
        args = ", ".join(f"{k}={v}" for k, v in sorted(e["model_args"].items()))
        model = f"{e['model']} ({args})" if args else e["model"]
        source = f" ({', '.join(e['estimate_from'])})" if e["estimate_from"] else ""
        lines.append(f"| {e['run']} | {model} | {e['input_method']} | {LOSS_LABELS.get(e['loss'], e['loss'])} | {e['epochs']} | "
                     f"{e['frames']} | {'yes' if e['cached'] else 'no'} | {_duration(e['estimated_s'])}{source} |")
    total = sum(e["estimated_s"] for e in entries)
    used = [s for s in ESTIMATE_SOURCES if any(s in e["estimate_from"] for e in entries)]
    notes = [f"{s}: {ESTIMATE_SOURCES[s].format(dir=timings_dir(), env=BUDGET_ENV, budget=budget_s())}"
             for s in used]
    return ("\n".join(lines) + f"\n\n{len(entries)} runs, about {_duration(total)} on this machine (an estimate)\n"
            + "".join(f"- {n}\n" for n in notes))


def _duration(seconds: float) -> str:
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"
